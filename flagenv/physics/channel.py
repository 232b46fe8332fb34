"""The swimmer between no-slip walls: a periodic channel of boundary elements.

Geometry (lab frame, walls at rest).  Two straight walls y = ±W/2 [λ] run
along x, the channel axis.  The swimmer's body frame (``geometry.body_state``)
is turned by θ [rad] and put with its reference point (X = L/2, y = 0) at
(0, y₀):

    x_lab = R(θ) (x_body - (L/2, 0)) + (0, y₀),   u_lab = R(θ) u_shape + U_lab e_x + V_lab e_y + Ω e_z × (x_lab - c)

with c the flagellum's centroid (as in ``bem.RigidBEM``).  The solve's rigid
modes run along the lab axes (U_lab, V_lab above); the results report the
package's one frame, the body frame (U, V) = R(−θ)(U_lab, V_lab), with the
lab components beside them as ``U_lab``, ``V_lab`` (``bem.PhaseResult``).

Method.  The fluid is the single layer of the swimmer and of the walls with
the periodic Stokeslet of period ℓ_cell (``kernels.PeriodicKernel``): a cell of
length ℓ_cell [λ] of an infinite row of channel cells.  The walls are closed by
the periodicity (no segment ends, nothing leaks round them), and are meshed
once per scene, graded from fine under the swimmer to coarse half a cell away.
A localized disturbance in a channel decays like exp(-4.21 |x|/W) (the first
Papkovich-Fadle eigenvalue, Re κ = 4.2124/W), except for the Poiseuille mode,
which the far-field condition below takes out of the periodic cell; so the
cell's images of the swimmer change the answer by ~exp(-4.21 (ℓ_cell - x
extent)/W), measured in ``tests/physics/test_channel.py``.

Unknowns and equations (all lengths λ, μ = 1; f the force per length exerted
on the fluid, ``M`` the consistent mass matrix of the linear interpolation):

    swimmer nodes:  G_ss f_s + G_sw f_w - R ξ + u₀ e_x + g(y) Δ = u_shape
    wall nodes:     G_ws f_s + G_ww f_w + u₀ e_x + Σ_k c_k n_k   = 0
    swimmer:        Rᵀ M f_s = 0                       (force- and torque-free; paper mode: the axial force)
    all:            ∫ f_x ds (swimmer + walls) = 0     (with u₀: the kernel's constant drops out)
    each wall k:    ∫_k f_y ds = 0                     (with c_k: the wall's pressure null mode)
    far field:      Q = 0 (closed)  or  R_out Q + Δ = 0 (open, length ℓ_ch)

where Δ = G ℓ_cell is the mean pressure drop over the cell [μ/T] and
g(y) = (W²/4 - y²)/(2 ℓ_cell) e_x the Poiseuille profile carrying it
(``u_G = (G/2)(W²/4 - y²)``, a mean gradient -G of pressure).

* The constant in the periodic kernel's K_xx multiplies the net x-force of all
  densities.  That net force is zero in the exact solution (the fluid outside
  the walls stays at rest), and it is imposed, with the multiplier u₀ (a
  uniform velocity, ≈ 0 at convergence), so the answer does not depend on that
  constant, exactly (``kernel_constant`` tests it), and the degenerate scale of
  the unbordered system (ℓ_cell = πW, where a uniform wall traction makes no
  wall velocity) is gone.
* A uniform normal traction on one wall makes no flow (a pressure jump across
  it): each wall's mean normal traction is fixed at zero with a multiplier c_k
  (≈ 0).  The fluid's pressure level is not physical, so only the sum of the
  walls' normal forces is (= - the swimmer's, by the cell's force balance).
* The flux [λ²/T per unit depth] through the channel follows from the
  reciprocal theorem with Poiseuille flow (derived in ``docs/walls.md``):

      Q = (1/ℓ_cell) ∫_swimmer ½ (W²/4 - y²) f_x ds + G W³/12

  (wall tractions do not enter: the weight vanishes on the walls).

Far-field conditions (``far_field``):

* ``closed`` (default): no net flux, Q = 0; the swimmer holds a pressure
  difference Δ between the channel's two ends.  This is the limit of a long
  channel between reservoirs, and the condition of Faxén's cylinder series.
* ``open``: a channel of length ℓ_ch [λ] between two reservoirs at equal
  pressure: the pressure the swimmer builds drives its flux Q back through the
  rest of the channel, a Poiseuille resistance R_out = 12 μ (ℓ_ch - ℓ_cell)/W³,
  so R_out Q + Δ = 0.  ℓ_ch = ℓ_cell is the bare periodic cell (Δ = 0, a ring
  channel); ℓ_ch → ∞ is ``closed``.  The net force on the walls is -Δ W, zero
  for the ring.
* ``periodic``: the bare periodic cell, Δ = 0 (also for a single wall, and for
  the infinite sheet of period λ between walls).

Cost.  The wall block (G_ww with its multipliers) is factorised once per scene.
Per phase, ``method="direct"`` assembles G_sw and G_ws and forms the Schur
complement S = A_ss - C_sw B⁻¹ C_ws; ``method="proxy"`` writes everything the
walls and the periodic images add to the free-space kernel as one smooth
kernel over the box the swimmer sweeps during the beat, tabulated once per
scene at Chebyshev points and interpolated per phase: a rank-2P update of the
free-space matrix.  ``method="auto"`` takes the proxy where its measured
interpolation error is below ``PROXY_TOL`` and the direct method otherwise.
With flexible hairs (the FSI's operator, ``single_layer``) the proxy's box is
the one the hairs can reach and its tolerance ``FLEXIBLE_PROXY_TOL``; near a
wall, where no grid of ``PROXY_MAX`` points per direction meets it, "auto"
takes the proxy at ``FLEXIBLE_NEAR_TOL`` on a grid of up to
``FLEXIBLE_NEAR_MAX`` (``proxy_tier`` "near"), and the direct method where
that misses too; a call
with a node outside the box takes the direct method (``FLEXIBLE_METHOD``),
which for the flexible operator is free space + a low-rank table of the
periodic images + the walls' term C_sw B⁻¹ C_ws with B⁻¹ formed once
(``ChannelBEM._exact_body``, the same operator as ``ChannelWalls.schur`` to
round-off).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .bem import (CycleResult, PhaseResult, RigidBEM, blas_threads, lab_to_body, lu_factorise, lu_solve_factors,
                  phase_times)
from .errors import NearContactError, SolverError
from .geometry import body_state, element_endpoints, find_crossing, mass_matrix
from .kernels import FreeSpaceKernel, PeriodicKernel, free_space
from .params import SwimmerParams
from .quadrature import gauss01, single_layer_matrix

FAR_FIELDS = ("closed", "open", "periodic")
METHODS = ("auto", "direct", "proxy")
CELL_PAD_W = 3.0  # default cell: the swimmer's x extent + CELL_PAD_W · W (images at exp(-4.21·3) ≈ 3e-6)
WALL_N_PER_WAVELENGTH = 16  # wall elements per λ under the swimmer
WALL_RATIO = 1.3  # growth of the wall elements away from the swimmer
WALL_CORE_PAD_W = 0.5  # uniform fine wall mesh this far (· W) beyond the swimmer's shadow
WALL_GAP_FRACTION = 0.5  # wall elements under the swimmer no longer than this fraction of the gap
PROXY_TOL = 1e-7  # max relative interpolation error of the proxy kernel (checked per scene)
PROXY_MAX = 32  # Chebyshev points per direction, at most (set-up ~ (2·PROXY_MAX²)² memory)
CLEARANCE_PHASES = 64  # phases of the beat sampled for the clearance checks
MAX_WALL_NODES = 4000  # a wall mesh finer than this (a near-touching swimmer) is refused
# The method of the FSI's fluid operator between walls (``ChannelBEM(flexible=True)`` with method="auto"):
# "direct" (the exact Schur complement per step), "auto" (the proxy where it meets FLEXIBLE_PROXY_TOL over
# the box the hairs can reach, else direct) or "proxy".  Read when the operator is built (set it before
# building a FlexibleFSI); docs/walls.md, "Flexible hairs between walls at any pose", measures both.
FLEXIBLE_METHOD = "auto"
# the proxy's tolerance for flexible hairs: tight enough that the FSI's answer is the direct one's to round-off
# (measured at the regression record's channel scene: per-step U within 1e-14 λ/T, power within 2e-13 μλ²/T²,
# against 3e-10 and 7e-9 at PROXY_TOL; docs/walls.md)
FLEXIBLE_PROXY_TOL = 1e-11
# near a wall (the walls' images within ~0.5 λ of the box: a gap below ~0.3 λ at the environments' swimmer)
# the walls' correction kernel cannot be tabulated to FLEXIBLE_PROXY_TOL on a grid of PROXY_MAX points per
# direction (nor, at 0.23 λ, of 48: its interpolation error levels off at a few 1e-11); there method="auto"
# takes the proxy at this looser tolerance on a grid of up to FLEXIBLE_NEAR_MAX points per direction before the
# exact path.  Measured against the exact operator at near-wall poses: U, V, Ω of every step of a beat within
# ~1e-11 λ/T, rad/T (docs/walls.md, ``scripts/channel_fsi.py --near``)
FLEXIBLE_NEAR_TOL = 1e-10
FLEXIBLE_NEAR_MAX = 40
# the exact flexible operator's table of the periodic images (``ChannelBEM._exact_body``): smooth, so tabulated to
# round-off (relative to its largest entry, at random check pairs)
IMAGE_TOL = 1e-13
FLEXIBLE_STRETCH = 1.05  # the proxy's box holds every point within this many H of a hair root (stretched hairs)
_INV_4PI = 1.0 / (4.0 * math.pi)


# -- wall mesh ------------------------------------------------------------
def graded_wall_nodes(period: float, x_lo: float, x_hi: float, h_min: float, h_max: float,
                      ratio: float = WALL_RATIO) -> np.ndarray:
    """Node abscissae [λ] of a periodic wall of length ``period``: uniform
    (≤ h_min) over [x_lo, x_hi], then growing by ``ratio`` per element up to
    h_max on both sides until they meet half a period away.  Returns the
    increasing nodes in [x_lo - d, x_lo - d + period), d = (period - (x_hi - x_lo))/2
    (the last element closes the period)."""
    core = x_hi - x_lo
    if not (0 < core <= period):
        raise ValueError(f"wall core [{x_lo}, {x_hi}] does not fit the period {period}")
    n_core = max(1, math.ceil(core / h_min - 1e-9))
    xs_core = np.linspace(x_lo, x_hi, n_core + 1)
    reach = 0.5 * (period - core)
    steps = []
    h = core / n_core
    total = 0.0
    while total < reach - 1e-12:
        h = min(h_max, h * ratio)
        steps.append(h)
        total += h
    if steps:
        steps = np.array(steps) * (reach / total)  # scale so the two sides meet exactly
        right = x_hi + np.cumsum(steps)
        left = x_lo - np.cumsum(steps)
        # the far point x_hi + reach = x_lo - reach (mod period) is one node
        nodes = np.concatenate([left[::-1], xs_core, right[:-1]])
    else:
        nodes = xs_core[:-1] if core >= period - 1e-12 else xs_core
    return nodes


@dataclass(frozen=True)
class Walls:
    """Straight periodic walls: lines y = ys[k] [λ], each meshed with the same
    nodes x [λ] over one period.  Node ids are local (0 .. n_nodes-1), wall k's
    nodes are k·n_x .. (k+1)·n_x - 1."""

    ys: tuple
    x: np.ndarray
    period: float

    @property
    def n_x(self) -> int:
        return int(self.x.size)

    @property
    def n_nodes(self) -> int:
        return self.n_x * len(self.ys)

    def positions(self) -> np.ndarray:
        return np.concatenate([np.stack([self.x, np.full(self.n_x, y)], axis=1) for y in self.ys])

    def elements(self):
        """(elems, shift): each wall a closed periodic chain; the element from
        the last node back to the first carries the shift (period, 0)."""
        n = self.n_x
        e, s = [], []
        for k in range(len(self.ys)):
            ids = k * n + np.arange(n)
            e.append(np.stack([ids, np.roll(ids, -1)], axis=1))
            sh = np.zeros((n, 2))
            sh[-1, 0] = self.period
            s.append(sh)
        return np.concatenate(e), np.concatenate(s)

    def endpoints(self):
        pos = self.positions()
        e, s = self.elements()
        return pos[e[:, 0]], pos[e[:, 1]] + s, e

    def mass_matrix(self):
        import scipy.sparse as sp

        a, b, e = self.endpoints()
        le = np.linalg.norm(b - a, axis=1)
        i, j = e[:, 0], e[:, 1]
        rows = np.concatenate([i, j, i, j])
        cols = np.concatenate([i, j, j, i])
        vals = np.concatenate([le / 3, le / 3, le / 6, le / 6])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.n_nodes, self.n_nodes))


def _interleave_mass(M, v_x=None, v_y=None):
    """(M ⊗ I) applied to the interleaved nodal field (v_x, v_y)."""
    n = M.shape[0]
    out = np.zeros(2 * n)
    if v_x is not None:
        out[0::2] = M @ v_x
    if v_y is not None:
        out[1::2] = M @ v_y
    return out


def _node_weights(a, b, elems, n_nodes):
    le = np.linalg.norm(b - a, axis=1)
    return 0.5 * (np.bincount(elems[:, 0], le, n_nodes) + np.bincount(elems[:, 1], le, n_nodes))


def _shift_xx(G, w_cols, c):
    """Add the constant c/(4π) to the kernel's K_xx: G_xx[i, j] += c/(4π) ∫N_j ds."""
    if c:
        G[0::2, 0::2] += (c * _INV_4PI) * w_cols[None, :]


# -- placing the swimmer ------------------------------------------------------
def to_lab(params: SwimmerParams, pos_b: np.ndarray, vel_b: np.ndarray, y0: float, theta: float):
    """Body frame to lab frame: turn by θ about the reference point (L/2, 0),
    put it at (0, y₀).  The infinite sheet (periodic domain) is only lifted."""
    if params.domain == "periodic":
        pos = pos_b.copy()
        pos[:, 1] += y0
        return pos, vel_b.copy()
    c, s = math.cos(theta), math.sin(theta)
    Rm = np.array([[c, -s], [s, c]])
    pos = (pos_b - np.array([0.5 * params.L, 0.0])) @ Rm.T
    pos[:, 1] += y0
    return pos, vel_b @ Rm.T


def beat_positions(params: SwimmerParams, topo, y0: float, theta: float, nodes=None) -> np.ndarray:
    """Every node's (or ``nodes``') lab position at CLEARANCE_PHASES phases
    of the beat and at the solver's own phases, stacked (n, 2) [λ]."""
    ts = np.unique(np.concatenate([np.arange(CLEARANCE_PHASES) / CLEARANCE_PHASES,
                                   np.arange(params.phases) / params.phases]))
    sel = slice(None) if nodes is None else nodes
    return np.concatenate([to_lab(params, *body_state(params, topo, float(t)), y0, theta)[0][sel] for t in ts])


def clearance(env: np.ndarray, walls_y, y0: float, theta: float) -> float:
    """The smallest gap [λ] between the swimmer's positions ``env`` (whole
    beat, hairs included) and the walls; ValueError if the channel is not
    wider than the swimmer or a wall is crossed."""
    y_lo, y_hi = env[:, 1].min(), env[:, 1].max()
    ext = y_hi - y_lo
    if len(walls_y) == 2 and walls_y[1] - walls_y[0] <= ext:
        raise ValueError(
            f"W={walls_y[1] - walls_y[0]:g} is not wider than the swimmer: its lateral extent over the "
            f"beat is {ext:.4g} λ (theta={theta:g}, hairs included)")
    gaps = []
    for yw in walls_y:
        below, above = yw <= y_lo, yw >= y_hi
        if not (below or above):
            raise ValueError(
                f"the swimmer crosses the wall y={yw:g} during the beat (it spans y in [{y_lo:.4g}, {y_hi:.4g}] λ; "
                f"y0={y0:g}, theta={theta:g}, hairs included)")
        gaps.append(y_lo - yw if below else yw - y_hi)
    gap = float(min(gaps))
    if gap <= 0.0:
        raise ValueError(f"the swimmer touches a wall during the beat (gap {gap:.3g} λ)")
    return gap


def check_fit(params: SwimmerParams) -> float:
    """For domain="channel": the swimmer fits between the walls over the
    whole beat (ValueError otherwise); returns the smallest gap [λ]."""
    from .geometry import build_topology

    if params.domain != "channel":
        raise ValueError(f"domain={params.domain!r} has no walls")
    env = beat_positions(params, build_topology(params), params.y0, params.theta)
    return clearance(env, (-0.5 * params.W, 0.5 * params.W), params.y0, params.theta)


# -- Chebyshev proxy ------------------------------------------------------
def _cheb_points(lo: float, hi: float, n: int) -> np.ndarray:
    """n Chebyshev points of the first kind on [lo, hi]."""
    k = np.arange(n)
    return 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.cos(np.pi * (2 * k + 1) / (2 * n))


def _lagrange_matrix(nodes: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(len(x), len(nodes)) values of the Lagrange basis on ``nodes`` at x
    (barycentric formula, Chebyshev first-kind weights)."""
    n = nodes.size
    k = np.arange(n)
    w = (-1.0) ** k * np.sin(np.pi * (2 * k + 1) / (2 * n))
    d = x[:, None] - nodes[None, :]
    exact = np.abs(d) < 1e-14
    d[exact] = 1.0
    t = w[None, :] / d
    L = t / t.sum(axis=1, keepdims=True)
    rows = np.nonzero(exact.any(axis=1))[0]
    if rows.size:
        L[rows] = exact[rows].astype(float)
    return L


def _check_points(box, seed: int, n: int = 24):
    """n random target and n random source points [λ] in box (x0, x1, y0, y1),
    where a table's interpolant is checked against the kernel."""
    rng = np.random.default_rng(seed)
    pts = [np.stack([rng.uniform(box[0], box[1], n), rng.uniform(box[2], box[3], n)], axis=1) for _ in range(2)]
    return pts[0], pts[1]


class ChannelWalls:
    """The walls of one scene: their mesh, the periodic kernel of period
    ``walls.period`` and the factorised wall block

        B = [[G_ww, e_x, N], [1_xᵀ M_w, 0, 0], [Nᵀ M_w, 0, 0]]

    (wall no-slip with the multipliers u₀ and c_k; the net x-force row, whose
    body part a caller adds; each wall's mean normal traction).  Any body (a
    swimmer, a towed cylinder) is coupled to it by ``schur``."""

    def __init__(self, walls: Walls, *, kernel_constant: float = 0.0, backend: str | None = None,
                 context: str = "channel", net_force_row: bool = True):
        self.walls = walls
        # net_force_row=False drops u0 and the zero-net-force row (testing
        # only: then the kernel's constant matters, and ℓ = πW is degenerate)
        self.net_force_row = net_force_row
        self.kernel = PeriodicKernel(walls.period)
        self.kernel_constant = float(kernel_constant)
        self.backend = backend
        self.context = context
        pos_w = walls.positions()
        a, b, e = walls.endpoints()
        nw = walls.n_nodes
        self.w_weights = _node_weights(a, b, e, nw)
        G_ww = self.kernel_blocks(pos_w, np.arange(nw), a, b, e, nw, self.w_weights)
        Mw = walls.mass_matrix()
        nk = len(walls.ys)
        nb = 2 * nw + 1 + nk
        B = np.zeros((nb, nb))
        B[:2 * nw, :2 * nw] = G_ww
        B[0:2 * nw:2, 2 * nw] = 1.0  # u0 e_x on every wall node
        B[2 * nw, :2 * nw] = _interleave_mass(Mw, v_x=np.ones(nw))  # ∫ f_x over the walls (+ body, in C_ws)
        for k in range(nk):
            mask = np.zeros(nw)
            mask[k * walls.n_x:(k + 1) * walls.n_x] = 1.0
            B[1:2 * nw:2, 2 * nw + 1 + k] = mask  # c_k e_y on wall k
            B[2 * nw + 1 + k, :2 * nw] = _interleave_mass(Mw, v_y=mask)
        if not net_force_row:
            B[:, 2 * nw] = 0.0
            B[2 * nw, :] = 0.0
            B[2 * nw, 2 * nw] = 1.0  # u0 = 0
        with blas_threads(nb):
            self.B_lu = sla.lu_factor(B, check_finite=True)
        self.B = B
        self.Mw = Mw
        self.pos_w = pos_w
        self.w_ab = (a, b, e)

    @property
    def size(self) -> int:
        return self.B.shape[0]

    @property
    def B_inv(self) -> np.ndarray:
        """B⁻¹, formed on first use (the exact flexible operator multiplies by
        it every step: two products instead of a solve and a product)."""
        if getattr(self, "_B_inv", None) is None:
            with blas_threads(self.size):
                self._B_inv = sla.lu_solve(self.B_lu, np.eye(self.size), check_finite=False)
        return self._B_inv

    def kernel_blocks(self, targets, target_ids, a, b, elems, n_nodes, w_cols):
        """Single-layer matrix of the periodic kernel (+ kernel_constant in K_xx)."""
        G, _ = single_layer_matrix(targets, target_ids, a, b, elems, n_nodes, self.kernel,
                                   backend=self.backend, context=self.context)
        _shift_xx(G, w_cols, self.kernel_constant)
        return G

    def kernel_couplings(self, pos, topo):
        """The periodic kernel's blocks between body and walls: G_sw (body
        rows × wall tractions) and G_ws (wall rows × body tractions)."""
        a_s, b_s = element_endpoints(topo, pos)
        a_w, b_w, e_w = self.w_ab
        G_sw = self.kernel_blocks(pos, -np.ones(pos.shape[0], dtype=int), a_w, b_w, e_w, self.walls.n_nodes,
                                  self.w_weights)
        w_s = _node_weights(a_s, b_s, topo.elems, topo.n_nodes)
        G_ws = self.kernel_blocks(self.pos_w, -np.ones(self.walls.n_nodes, dtype=int), a_s, b_s, topo.elems,
                                  topo.n_nodes, w_s)
        return G_sw, G_ws

    def coupling(self, pos, topo, Ms):
        """C_sw (body rows × wall unknowns) and C_ws (wall rows × body tractions)."""
        ns = pos.shape[0]
        nw = self.walls.n_nodes
        G_sw, G_ws = self.kernel_couplings(pos, topo)
        nb = self.size
        C_sw = np.zeros((2 * ns, nb))
        C_sw[:, :2 * nw] = G_sw
        C_ws = np.zeros((nb, 2 * ns))
        C_ws[:2 * nw] = G_ws
        if self.net_force_row:
            C_sw[0::2, 2 * nw] = 1.0  # u0 e_x on the body
            C_ws[2 * nw] = _interleave_mass(Ms, v_x=np.ones(ns))
        return C_sw, C_ws

    def schur(self, pos, topo, Ms):
        """The body's single layer with the walls eliminated (direct method):
        S = G_bb - C_sw B⁻¹ C_ws (2N × 2N), and X = B⁻¹ C_ws for the wall
        unknowns z_w = -X f."""
        a_s, b_s = element_endpoints(topo, pos)
        w_s = _node_weights(a_s, b_s, topo.elems, topo.n_nodes)
        G_bb = self.kernel_blocks(pos, np.arange(topo.n_nodes), a_s, b_s, topo.elems, topo.n_nodes, w_s)
        C_sw, C_ws = self.coupling(pos, topo, Ms)
        X = sla.lu_solve(self.B_lu, C_ws, check_finite=False)
        return G_bb - C_sw @ X, X

    def wall_term(self, pos, topo, Ms):
        """C_sw B⁻¹ C_ws (2N × 2N), the walls' part of ``schur`` (S = G_bb -
        this), by the blocks that are not zero: with G_sw, G_ws the kernel
        blocks, e the u₀ column (1 on the x rows) and m the net-force row,
        C_sw = [G_sw, e, 0] and C_ws = [G_ws; m; 0], so only the first
        2n_w + 1 rows and columns of B⁻¹ enter (no padded copies, no solve)."""
        ns = pos.shape[0]
        nw = self.walls.n_nodes
        G_sw, G_ws = self.kernel_couplings(pos, topo)
        n = 2 * nw + 1 if self.net_force_row else 2 * nw
        Bi = self.B_inv[:n, :n]
        T = G_sw @ Bi[:2 * nw]  # (2N × n)
        if self.net_force_row:
            T[0::2] += Bi[2 * nw][None, :]  # e: u0 on the body's x rows
            out = T[:, :2 * nw] @ G_ws
            out += np.outer(T[:, 2 * nw], _interleave_mass(Ms, v_x=np.ones(ns)))
            return out
        return T @ G_ws

    def wall_unknowns(self, X, f):
        """(wall tractions (n_wall_nodes, 2), u0, c_k) from z_w = -X f."""
        z = -(X @ np.ravel(f))
        nw = self.walls.n_nodes
        return z[:2 * nw].reshape(-1, 2), float(z[2 * nw]), z[2 * nw + 1:]

    def poiseuille_wall_traction(self, dp: float) -> np.ndarray:
        """(n_walls, 2) force per length [μ/T] that each wall exerts on the
        fluid in the Poiseuille part u_G = (G/2)(W²/4 - y²) e_x, G = dp/ℓ_cell
        (module docstring): its wall shear μ G W/2, against the flow on both
        walls, so x = -μ G W/2 on each (μ = 1); y = 0 (its pressure -G x acts
        on the two walls equally and oppositely, a pressure level).  Only a
        channel of two walls carries a Poiseuille part."""
        nk = len(self.walls.ys)
        out = np.zeros((nk, 2))
        if dp:
            if nk != 2:
                raise ValueError(f"dp={dp!r}: a Poiseuille part needs two walls, not {nk}")
            W = self.walls.ys[1] - self.walls.ys[0]
            out[:, 0] = -0.5 * (dp / self.walls.period) * W
        return out

    def wall_forces(self, f_w, dp: float = 0.0):
        """(n_walls, 2) force [μλ/T] each wall exerts on the fluid over the
        cell: ∫ f ds of its density plus the Poiseuille part's wall shear
        (``poiseuille_wall_traction`` · ℓ_cell: x = -dp·W/2 on each wall)."""
        nx = self.walls.n_x
        dens = np.array([[np.sum(self.Mw[k * nx:(k + 1) * nx] @ f_w[:, c]) for c in range(2)]
                         for k in range(len(self.walls.ys))])
        return dens + self.walls.period * self.poiseuille_wall_traction(dp)

    def field(self, points, pos, topo, f_s, f_w, u0):
        """Velocity [λ/T] at field points from the body's and the walls'
        densities and u0 (the caller adds any Poiseuille part)."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        a_s, b_s = element_endpoints(topo, pos)
        n = points.shape[0]
        Gs, _ = single_layer_matrix(points, -np.ones(n, dtype=int), a_s, b_s, topo.elems, topo.n_nodes,
                                    self.kernel, backend=self.backend, context="field point")
        _shift_xx(Gs, _node_weights(a_s, b_s, topo.elems, topo.n_nodes), self.kernel_constant)
        a_w, b_w, e_w = self.w_ab
        Gw, _ = single_layer_matrix(points, -np.ones(n, dtype=int), a_w, b_w, e_w, self.walls.n_nodes,
                                    self.kernel, backend=self.backend, context="field point")
        _shift_xx(Gw, self.w_weights, self.kernel_constant)
        u = (Gs @ np.ravel(f_s) + Gw @ np.ravel(f_w)).reshape(-1, 2)
        u[:, 0] += u0
        return u

    def image_kernel(self, tgt: np.ndarray, src: np.ndarray) -> np.ndarray:
        """What the periodic images add to the free-space Stokeslet (and
        the kernel's constant), (2T × 2S) interleaved, 1/(4πμ) included:
        the periodic kernel minus -ln r δ + r r / r², smooth for
        |x - x'| < ℓ_cell (its value at r = 0 is the limit)."""
        nt, nsrc = tgt.shape[0], src.shape[0]
        dx = self.kernel.wrap(tgt[:, None, 0] - src[None, :, 0])
        dy = tgt[:, None, 1] - src[None, :, 1]
        r2 = dx * dx + dy * dy
        small = r2 < 1e-24
        dxs, dys = np.where(small, 1.0, dx), np.where(small, 1.0, dy)
        kp = self.kernel.evaluate(dxs, dys)
        kf = free_space(dxs, dys)
        lk = -math.log(self.kernel.k)  # the periodic kernel minus free space at r = 0
        reg = [np.where(small, v0, pk - fk) for pk, fk, v0 in zip(kp, kf, (lk, 0.0, lk))]
        reg[0] = reg[0] + self.kernel_constant
        K = np.empty((2 * nt, 2 * nsrc))
        K[0::2, 0::2], K[0::2, 1::2], K[1::2, 0::2], K[1::2, 1::2] = reg[0], reg[1], reg[1], reg[2]
        K *= _INV_4PI
        return K

    def correction_kernel(self, tgt: np.ndarray, src: np.ndarray) -> np.ndarray:
        """K_c(x, x') [velocity per unit point force, 1/(4πμ) included] for
        targets × sources, (2T × 2S) interleaved: everything the periodic
        images, the walls and the multipliers add to the free-space Stokeslet
        -ln r δ + r r / r² (ln with length λ)."""
        K = self.image_kernel(tgt, src)
        nsrc = src.shape[0]
        nt = tgt.shape[0]
        # the walls' response: wall velocities of the point forces, then the
        # densities and multipliers, and their field at the targets
        dxw = self.kernel.wrap(self.pos_w[:, None, 0] - src[None, :, 0])
        dyw = self.pos_w[:, None, 1] - src[None, :, 1]
        kxx, kxy, kyy = self.kernel.evaluate(dxw, dyw)
        kxx = kxx + self.kernel_constant
        nw = self.walls.n_nodes
        rhs = np.zeros((self.size, 2 * nsrc))
        rhs[0:2 * nw:2, 0::2], rhs[0:2 * nw:2, 1::2] = kxx * _INV_4PI, kxy * _INV_4PI
        rhs[1:2 * nw:2, 0::2], rhs[1:2 * nw:2, 1::2] = kxy * _INV_4PI, kyy * _INV_4PI
        if self.net_force_row:
            rhs[2 * nw, 0::2] = 1.0  # the point force's x-component in the net-force row
        Z = -sla.lu_solve(self.B_lu, rhs, check_finite=False)
        a_w, b_w, e_w = self.w_ab
        G_tw = self.kernel_blocks(tgt, -np.ones(nt, dtype=int), a_w, b_w, e_w, nw, self.w_weights)
        K += G_tw @ Z[:2 * nw]
        K[0::2] += Z[2 * nw][None, :]  # u0 e_x
        return K


@dataclass
class ChannelPhaseResult(PhaseResult):
    """A phase between walls.  Besides ``PhaseResult`` (U, V [λ/T] in the
    body frame, along and across the body's axis; Ω [rad/T]):

    U_lab, V_lab: the same velocity [λ/T] in the lab frame, along and across
        the channel (U_lab = U cos θ − V sin θ, V_lab = U sin θ + V cos θ).
    Q: flux through the channel [λ²/T per unit depth].
    dp: pressure drop over the cell, p(x - ℓ_cell/2) - p(x + ℓ_cell/2) [μ/T]
        (the pressure the swimmer holds; 0 for ``periodic``).
    u0: the multiplier of the zero-net-force row [λ/T] (a consistency
        residual: → 0 under refinement).
    wall_force: (n_walls, 2) force each wall exerts on the fluid over the
        cell [μλ/T]: its density's ∫ f ds plus the Poiseuille part's wall
        shear, -dp·W/2 along x on each wall (``ChannelWalls.wall_forces``).
        x: the walls' friction on the fluid; the cell's x-balance (walls,
        swimmer, and the pressure drop dp across its ends, dp·W) makes the
        net -dp·W - F_x, F_x the swimmer's x-force on the fluid (0 when
        force-free): -dp·W closed or open, 0 for the ring.  y: the
        densities only, each held at zero by its wall's multiplier c_k (a
        uniform normal traction makes no flow; the walls' physical normal
        forces sum to minus the swimmer's y-force, module docstring).
    """

    Q: float = 0.0
    dp: float = 0.0
    u0: float = 0.0
    wall_force: np.ndarray | None = None
    wall_traction: np.ndarray | None = None
    U_lab: float = 0.0
    V_lab: float = 0.0


class ChannelBEM(RigidBEM):
    """Rigid-hair swimmer between straight no-slip walls (module docstring).

    Args:
        params: the swimmer.  ``domain`` "channel" (or "finite": a finite
            swimmer) puts it in a channel of width W; "periodic" is the
            infinite sheet of period L, between walls ``walls_y`` with the
            cell = the sheet's period.
        W: channel width [λ] (walls at y = ±W/2); default ``params.W``.
        y0: lateral offset of the swimmer's reference point [λ].
        theta: angle of the body axis to the channel axis [rad].
        walls_y: explicit wall lines (e.g. one wall), instead of W.
        far_field: "closed" (default), "open" (length ``channel_length``) or
            "periodic".
        channel_length: ℓ_ch [λ] between the reservoirs (open ends).
        cell_length: ℓ_cell [λ], the period of the computation; default the
            swimmer's x extent + CELL_PAD_W·W.
        wall_n_per_wavelength, wall_ratio: the wall mesh (module constants).
        method: "auto", "direct" or "proxy" (module docstring).
        proxy_tol: the proxy's largest relative interpolation error;
            default PROXY_TOL, or FLEXIBLE_PROXY_TOL with flexible hairs.
        kernel_constant: a constant added to the kernel's K_xx (testing only:
            the answer must not depend on it).
        net_force_row: False drops u₀ and the zero-net-force row (testing
            only, ``ChannelWalls``).
        flexible: the hairs bend (the FSI uses ``single_layer``, in the
            body frame, at any pose (y₀, θ) that fits): the clearance is
            checked with every hair's reach H round its root, and every
            call checks that no node has left the channel.  With
            method="auto" the operator's method is ``FLEXIBLE_METHOD``.

    Counters: those of RigidBEM, and ``nschur`` Schur complements formed.
    """

    supports_walls = True

    def __init__(self, params: SwimmerParams, *, W: float | None = None, y0: float | None = None,
                 theta: float | None = None, walls_y=None, far_field: str | None = None,
                 channel_length: float | None = None, cell_length: float | None = None,
                 wall_n_per_wavelength: int = WALL_N_PER_WAVELENGTH, wall_ratio: float = WALL_RATIO,
                 method: str = "auto", kernel_constant: float = 0.0, backend: str | None = None,
                 cache_phases: bool = True, cache_bytes: float = 512e6, proxy_tol: float | None = None,
                 net_force_row: bool = True, flexible: bool = False):
        super().__init__(params, backend=backend, cache_phases=cache_phases, cache_bytes=cache_bytes)
        self.sheet = params.domain == "periodic"
        W = getattr(params, "W", None) if W is None else W
        y0 = getattr(params, "y0", 0.0) if y0 is None else y0
        theta = getattr(params, "theta", 0.0) if theta is None else theta
        if channel_length is None:
            channel_length = getattr(params, "channel_length", None)
        if far_field is None:
            far_field = "open" if channel_length is not None else "closed"
        if far_field not in FAR_FIELDS:
            raise ValueError(f"far_field={far_field!r} is not one of {FAR_FIELDS}")
        if method not in METHODS:
            raise ValueError(f"method={method!r} is not one of {METHODS}")
        self.y0, self.theta = float(y0), float(theta)
        self.flexible = bool(flexible)
        if self.sheet and self.theta != 0.0:
            raise ValueError("an infinite sheet lies along the walls: theta must be 0")
        if walls_y is None:
            if W is None or not (W > 0 and math.isfinite(W)):
                raise ValueError(f"W={W!r}: the channel width must be a positive finite number of λ")
            walls_y = (-0.5 * W, 0.5 * W)
        walls_y = tuple(sorted(float(y) for y in walls_y))
        if not walls_y:
            raise ValueError("walls_y: give at least one wall")
        self.walls_y = walls_y
        self.is_channel = len(walls_y) == 2
        self.W = walls_y[1] - walls_y[0] if self.is_channel else None
        self.y_c = 0.5 * (walls_y[0] + walls_y[1]) if self.is_channel else None
        if not self.is_channel and far_field != "periodic":
            far_field = "periodic"  # no channel, no flux condition: pressure periodic along the wall
        self.far_field = far_field
        self.method_requested = method
        self.kernel_constant = float(kernel_constant)
        self.proxy_tol = (FLEXIBLE_PROXY_TOL if self.flexible else PROXY_TOL) if proxy_tol is None else float(proxy_tol)
        self._near_tier = self.flexible and proxy_tol is None  # may fall back to FLEXIBLE_NEAR_TOL (_choose_method)
        self.proxy_tier = "tight"  # "near" where the proxy is at FLEXIBLE_NEAR_TOL

        # the beat's envelope in the lab frame (clearance, wall mesh, proxy box)
        env = self._sweep_positions()
        self.envelope = (env[:, 0].min(), env[:, 0].max(), env[:, 1].min(), env[:, 1].max())
        self._check_clearance(env)

        x_lo, x_hi, y_lo, y_hi = self.envelope
        if self.sheet:
            cell = float(params.L)
        elif cell_length is None:
            pad = CELL_PAD_W * (self.W if self.is_channel else max(abs(y - 0.5 * (y_lo + y_hi)) for y in walls_y))
            cell = (x_hi - x_lo) + pad
        else:
            cell = float(cell_length)
        if not self.sheet and cell < (x_hi - x_lo) + 2.0 * self._gap_min:
            raise ValueError(f"cell_length={cell!r} must exceed the swimmer's x extent {x_hi - x_lo:.3g} λ "
                             "by more than twice its gap to the walls")
        self.cell_length = cell
        if far_field == "open":
            if channel_length is None:
                raise ValueError("far_field='open' needs channel_length (the channel's length between reservoirs)")
            if not channel_length >= cell - 1e-12:
                raise ValueError(f"channel_length={channel_length!r} must be at least the computational cell "
                                 f"({cell:.4g} λ)")
            self.R_out = 12.0 * (channel_length - cell) / self.W**3
        else:
            self.R_out = None
        self.channel_length = channel_length
        self.periodic = self.sheet  # no rotation mode for the infinite sheet
        self.n_rigid = 1 if params.mode == "paper" else (2 if self.sheet else 3)
        self.has_G = self.is_channel and far_field in ("closed", "open")

        # wall mesh, once per scene
        h_min = min(1.0 / wall_n_per_wavelength, WALL_GAP_FRACTION * self._gap_min)
        if self.sheet:
            n = max(4, math.ceil(cell / h_min - 1e-9))
            xw = np.arange(n) * (cell / n)
        else:
            span = (self.W if self.is_channel else 2 * max(abs(y - y_lo) for y in walls_y))
            core_pad = WALL_CORE_PAD_W * span
            x_m = 0.5 * (x_lo + x_hi)
            lo = max(x_lo - core_pad, x_m - 0.45 * cell)
            hi = min(x_hi + core_pad, x_m + 0.45 * cell)
            h_max = max(h_min, 0.25 * span)
            xw = graded_wall_nodes(cell, lo, hi, h_min, h_max, wall_ratio)
        if xw.size * len(walls_y) > MAX_WALL_NODES:
            raise ValueError(
                f"the swimmer comes within {self._gap_min:.3g} λ of a wall: the wall mesh would need "
                f"{xw.size * len(walls_y)} nodes (> {MAX_WALL_NODES}); keep the gap above ~0.01 λ")
        self.walls = Walls(ys=walls_y, x=xw, period=cell)
        self.scene = ChannelWalls(self.walls, kernel_constant=self.kernel_constant, backend=backend,
                                  context=f"channel {params}", net_force_row=net_force_row)
        self.kernel = self.scene.kernel
        self.nlu += 1
        self.nschur = 0
        self.nproxy = 0  # single_layer calls by the proxy
        self.nproxy_outside = 0  # single_layer calls that left the proxy's box (direct instead)
        self._wall_above = tuple(yw >= self.envelope[3] for yw in walls_y)
        self._image = None  # the images' table of the exact flexible operator (``_image_table``), on first use
        self.image_shape = None
        self.method = self._choose_method(method)

    # -- scene set-up ----------------------------------------------------
    def to_lab(self, pos_b: np.ndarray, vel_b: np.ndarray):
        """Body-frame node positions and shape velocities to the lab frame."""
        return to_lab(self.params, pos_b, vel_b, self.y0, self.theta)

    def lab_state(self, t: float):
        pos_b, vel_b = body_state(self.params, self.topo, t)
        return self.to_lab(pos_b, vel_b)

    def _sweep_positions(self) -> np.ndarray:
        env = beat_positions(self.params, self.topo, self.y0, self.theta)
        if self.flexible and self.params.has_hairs:
            # a bending hair stays within H of its root: pad the flagellum's sweep
            flag = beat_positions(self.params, self.topo, self.y0, self.theta, nodes=self.topo.flag_nodes)
            H = self.params.H
            env = np.concatenate([env] + [flag + d for d in ((H, 0), (-H, 0), (0, H), (0, -H))])
        return env

    def _check_clearance(self, env: np.ndarray) -> None:
        self._gap_min = clearance(env, self.walls_y, self.y0, self.theta)

    # -- the swimmer's block ---------------------------------------------
    def _rigid_modes(self, pos):
        n = pos.shape[0]
        cols = []
        if self.params.mode == "paper":
            d = np.zeros((n, 2))
            d[:, 0], d[:, 1] = math.cos(self.theta), math.sin(self.theta)
            cols.append(d.ravel())
        else:
            for k in range(2):
                d = np.zeros((n, 2))
                d[:, k] = 1.0
                cols.append(d.ravel())
            if not self.sheet:
                c = self.center(pos)
                cols.append(np.stack([-(pos[:, 1] - c[1]), pos[:, 0] - c[0]], axis=1).ravel())
        return np.stack(cols, axis=1)

    def _flux_weights(self, pos, Ms=None):
        """q with Q = q·f_s + (W³/12) G (module docstring): the moments
        ∫ ½ (W²/4 - y²) N_j ds, exact for the linear elements (3-point Gauss)."""
        a, b = element_endpoints(self.topo, pos)
        xg, wg = gauss01(3)
        y = a[:, None, 1] + xg[None, :] * (b - a)[:, None, 1] - self.y_c
        w = 0.5 * (0.25 * self.W**2 - y * y) * np.linalg.norm(b - a, axis=1)[:, None]
        n = self.topo.n_nodes
        mom = np.bincount(self.topo.elems[:, 0], w @ (wg * (1 - xg)), n) + np.bincount(
            self.topo.elems[:, 1], w @ (wg * xg), n)
        q = np.zeros(2 * n)
        q[0::2] = mom / self.cell_length
        return q

    def _swimmer_parts(self, pos):
        """Per-phase pieces shared by both methods: (R, Ms, A_ss without the
        swimmer-swimmer kernel block, sizes)."""
        ns = pos.shape[0]
        R = self._rigid_modes(pos)
        Ms = mass_matrix(self.topo, pos)
        nr = R.shape[1]
        ng = 1 if self.has_G else 0
        n_s = 2 * ns + nr + ng
        A = np.zeros((n_s, n_s))
        A[:2 * ns, 2 * ns:2 * ns + nr] = -R
        MR = np.empty_like(R)
        MR[0::2] = Ms @ R[0::2]
        MR[1::2] = Ms @ R[1::2]
        A[2 * ns:2 * ns + nr, :2 * ns] = MR.T
        q = None
        if self.has_G:
            iG = 2 * ns + nr
            yy = pos[:, 1] - self.y_c
            A[0:2 * ns:2, iG] = 0.5 * (0.25 * self.W**2 - yy * yy) / self.cell_length  # u_G per unit Δ = Gℓ
            q = self._flux_weights(pos, Ms)
            qG = self.W**3 / (12.0 * self.cell_length)  # ∂Q/∂Δ
            if self.far_field == "closed":
                A[iG, :2 * ns], A[iG, iG] = q, qG
            else:  # R_out Q + Δ = 0, scaled
                scale = 1.0 / (self.R_out * qG + 1.0)
                A[iG, :2 * ns], A[iG, iG] = scale * self.R_out * q, scale * (self.R_out * qG + 1.0)
        return R, Ms, A, q

    def _system_direct(self, pos):
        R, Ms, A, q = self._swimmer_parts(pos)
        ns = pos.shape[0]
        S, X = self.scene.schur(pos, self.topo, Ms)
        self.nassemble += 1
        A[:2 * ns, :2 * ns] = S
        self.nschur += 1
        return A, R, Ms, q, X

    # -- proxy -----------------------------------------------------------
    def _choose_method(self, method: str) -> str:
        if self.flexible and method == "auto":
            method = FLEXIBLE_METHOD
        if method == "direct" or self.sheet:
            return "direct"
        if self.proxy_tier == "near":  # a new choice starts from FLEXIBLE_PROXY_TOL again
            self.proxy_tol, self.proxy_tier = FLEXIBLE_PROXY_TOL, "tight"
        ok, err = self._build_proxy()
        if not ok and self._near_tier and method == "auto":
            # near a wall: the proxy at the looser tier on a larger grid, before the exact path
            ok, err = self._build_proxy(FLEXIBLE_NEAR_TOL, FLEXIBLE_NEAR_MAX)
            if ok:
                self.proxy_tol, self.proxy_tier = FLEXIBLE_NEAR_TOL, "near"
        self.proxy_error = err
        if method == "proxy":
            if not ok:
                raise ValueError(f"the proxy kernel misses its tolerance ({err:.2g} > {self.proxy_tol:g}) with "
                                 f"{PROXY_MAX} points per direction: use method='direct'")
            return "proxy"
        return "proxy" if ok else "direct"

    def _build_proxy(self, tol: float | None = None, n_max: int = PROXY_MAX):
        """Tabulate K_c on a Chebyshev grid over the beat's box; grow the grid
        (at most ``n_max`` points per direction) until the interpolant meets
        ``tol`` (default ``proxy_tol``) at random check pairs."""
        tol = self.proxy_tol if tol is None else float(tol)
        # the envelope holds the points within H of a root; a stretched hair reaches a little further
        box = self._flexible_box()
        self.proxy_box = box
        chk_t, chk_s = _check_points(box, 12)
        K_chk = self.scene.correction_kernel(chk_t, chk_s)
        scale = np.abs(K_chk).max()
        # Chebyshev interpolation of a function whose nearest singularity lies
        # δ from an interval of half-length a converges like ρ^-n with
        # ρ = δ/a + sqrt(1 + (δ/a)²); the walls' images of the box lie δ = 2·gap away.
        gap = self._gap_min
        if self.flexible:  # the box is padded beyond the envelope: measure its own gap
            gap = min(box[2] - yw if yw <= box[2] else (yw - box[3] if yw >= box[3] else -1.0) for yw in self.walls_y)
            if not gap > 0.0:
                return False, np.inf  # the box reaches a wall: no proxy
        delta = 2.0 * max(gap, 1e-9)

        def n_for(half):
            rho = delta / half + math.sqrt(1.0 + (delta / half) ** 2)
            return math.ceil(math.log(1.0 / tol) / math.log(rho)) + 2

        nx0 = max(4, n_for(0.5 * (box[1] - box[0])))
        ny0 = max(3, n_for(0.5 * (box[3] - box[2])))
        err = np.inf
        for grow in (1.0, 1.3, 1.7):
            nx, ny = min(n_max, math.ceil(grow * nx0)), min(n_max, math.ceil(grow * ny0))
            if nx0 > n_max:
                break  # too close to a wall for the proxy
            px, py = _cheb_points(box[0], box[1], nx), _cheb_points(box[2], box[3], ny)
            grid = np.stack(np.meshgrid(px, py, indexing="ij"), axis=-1).reshape(-1, 2)
            K = self.scene.correction_kernel(grid, grid)
            # K_c is smooth, so its table is numerically low-rank: keep the
            # singular triplets above tol/10 (checked with the rest below)
            u, sig, vt = np.linalg.svd(K)
            r = max(1, int(np.sum(sig > 0.1 * tol * sig[0])))
            Uk = u[:, :r] * sig[:r]
            Vk = vt[:r].T
            Lt = self._interp(px, py, chk_t)
            Ls = self._interp(px, py, chk_s)
            approx = (_expand(Lt) @ Uk) @ (_expand(Ls) @ Vk).T
            err = float(np.abs(approx - K_chk).max() / scale)
            if err <= tol:
                self._proxy = (px, py, Uk, Vk)
                # per component, side by side (P × 2r), contiguous (``_proxy_factors``)
                self._proxy_cols = (np.ascontiguousarray(np.hstack([Uk[0::2], Uk[1::2]])),
                                    np.ascontiguousarray(np.hstack([Vk[0::2], Vk[1::2]])))
                self.proxy_shape = (nx, ny, r)
                return True, err
            if nx == n_max and ny == n_max:
                break
        return False, err

    @staticmethod
    def _interp(px, py, pts):
        """(len(pts), nx·ny) tensor Lagrange basis at points."""
        Lx = _lagrange_matrix(px, pts[:, 0])
        Ly = _lagrange_matrix(py, pts[:, 1])
        return (Lx[:, :, None] * Ly[:, None, :]).reshape(pts.shape[0], -1)

    def _system_proxy(self, pos):
        R, Ms, A, q = self._swimmer_parts(pos)
        ns = pos.shape[0]
        A[:2 * ns, :2 * ns] = self._proxy_matrix(pos)
        self.nschur += 1
        return A, R, Ms, q, None

    def _proxy_matrix(self, pos):
        """The swimmer's single layer with the walls and the images by the
        proxy: the free-space matrix plus the rank-r interpolated correction
        (2N × 2N), lab frame."""
        G_free = self._free_matrix(pos)
        left, right = self._proxy_factors(pos)
        G_free += left @ right.T
        return G_free

    def _free_matrix(self, pos):
        """The free-space single layer (2N × 2N) at node positions ``pos``
        (any frame: the kernel -ln r δ + r r/r² is invariant under turns and
        shifts)."""
        topo = self.topo
        a_s, b_s = element_endpoints(topo, pos)
        G_free, self.quad_stats = single_layer_matrix(
            pos, np.arange(topo.n_nodes), a_s, b_s, topo.elems, topo.n_nodes, _FREE, backend=self.backend,
            context=f"{self.params}", log_length=1.0)
        self.nassemble += 1
        return G_free

    def _proxy_factors(self, pos, table=None):
        """(left, right), each (2N × r): the proxy's correction to the
        free-space single layer is left rightᵀ (lab frame, nodes at ``pos``).

        With the table K_c ≈ U_k V_kᵀ on the grid (interleaved components)
        and the tensor Lagrange basis L, left = (L(targets) ⊗ I) U_k and
        right = (∫ L(y(s)) N_j(s) ds ⊗ I) V_k.  Both components are one
        product with the contiguous (P × 2r) factor [U_x | U_y] (the rows of
        U_k per component side by side), whose (N × 2r) result read as
        (2N × r) is the interleaved factor.  ``table``: another such table
        (px, py, U_k, V_k, [U_x | U_y], [V_x | V_y]) (``_image_table``)."""
        ns = pos.shape[0]
        topo = self.topo
        a_s, b_s = element_endpoints(topo, pos)
        px, py, Uk, Vk = self._proxy if table is None else table[:4]
        r = Uk.shape[1]
        U2, V2 = self._proxy_cols if table is None else table[4:]
        Lt = self._interp(px, py, pos)  # targets: the nodes
        # sources: ∫ L_b(y(s)) N_j(s) ds over the elements (4-point Gauss), one sparse
        # (nodes × Gauss points) map of the weights le·w_q·(1 - x_q) and le·w_q·x_q
        xg, wg = gauss01(4)
        ne, nq = a_s.shape[0], xg.size
        le = np.linalg.norm(b_s - a_s, axis=1)
        pts = a_s[:, None, :] + xg[None, :, None] * (b_s - a_s)[:, None, :]
        Lg = self._interp(px, py, pts.reshape(-1, 2))
        Ls = _gauss_scatter(topo.elems, le, wg * (1 - xg), wg * xg, topo.n_nodes) @ Lg
        left = (Lt @ U2).reshape(2 * ns, r)
        right = (Ls @ V2).reshape(2 * ns, r)
        return left, right

    # -- solve -------------------------------------------------------------
    def system(self, pos):
        # one BLAS thread for these small products, as for the LU (bem.blas_threads)
        with blas_threads(2 * pos.shape[0]):
            if self.method == "proxy":
                return self._system_proxy(pos)
            return self._system_direct(pos)

    def _factorise(self, t, pos):
        A, R, Ms, q, X = self.system(pos)
        lu = lu_factorise(A, t, self.params)
        self.nlu += 1
        return lu, R, Ms, q, X

    def wall_unknowns(self, pos, f_s, X=None):
        """Wall tractions (n_wall_nodes, 2) and the multipliers (u0, c_k) of
        a solved phase: z_w = -B⁻¹ C_ws f_s."""
        if X is None:
            _, C_ws = self.scene.coupling(pos, self.topo, mass_matrix(self.topo, pos))
            X = sla.lu_solve(self.scene.B_lu, C_ws, check_finite=False)
        return self.scene.wall_unknowns(X, f_s)

    def single_layer(self, pos_body: np.ndarray) -> np.ndarray:
        """The fluid operator with the walls (and the far-field unknown Δ)
        eliminated, in the BODY frame, (2N × 2N): u_body = S f_body at the
        nodes.  A drop-in for ``RigidBEM.single_layer`` (the FSI's G), exact
        (direct Schur complement, any node positions: flexible hairs need no
        box).  With Δ eliminated: closed, Δ = -q·f/q_G; open,
        Δ = -R_out q·f/(R_out q_G + 1); so S_eff = S - c g qᵀ."""
        pos, _ = self.to_lab(pos_body, np.zeros_like(pos_body))
        ns = pos.shape[0]
        if self.flexible:
            self._check_inside(pos)
        turn = self.theta != 0.0 and not self.sheet
        with blas_threads(2 * ns):
            S = None
            body = False  # S already in the body frame
            if self.method == "proxy":
                x0, x1, y0, y1 = self.proxy_box
                if (pos[:, 0].min() >= x0 and pos[:, 0].max() <= x1 and pos[:, 1].min() >= y0
                        and pos[:, 1].max() <= y1):
                    # free space is the same in either frame: assemble it in the body frame and turn
                    # only the rank-r factors of the correction (not the 2N × 2N matrix)
                    left, right = self._proxy_factors(pos)
                    if turn:
                        S = self._free_matrix(pos_body)
                        S += _turn_rows(left, self.theta) @ _turn_rows(right, self.theta).T
                        body = True
                    else:
                        S = self._free_matrix(pos)
                        S += left @ right.T
                    self.nproxy += 1
                else:  # a node outside the proxy's box: this call takes the exact Schur complement
                    self.nproxy_outside += 1
            if S is None and self.flexible:
                S = self._exact_body(pos_body, pos, turn)
                body = turn
            if S is None:
                S, _ = self.scene.schur(pos, self.topo, mass_matrix(self.topo, pos))
            if self.has_G:
                yy = pos[:, 1] - self.y_c
                g = np.zeros(2 * ns)
                g[0::2] = 0.5 * (0.25 * self.W**2 - yy * yy) / self.cell_length
                qG = self.W**3 / (12.0 * self.cell_length)
                c = 1.0 / qG if self.far_field == "closed" else self.R_out / (self.R_out * qG + 1.0)
                q = self._flux_weights(pos)
                if body:
                    g, q = _turn_rows(g, self.theta), _turn_rows(q, self.theta)
                S -= c * np.outer(g, q)
        self.nassemble += 1
        if turn and not body:
            S = _rotate_to_body(S, self.theta)
        return S

    def _exact_body(self, pos_body, pos, turn):
        """The exact Schur complement of the flexible operator, in the body
        frame when ``turn`` (else the lab frame), arranged for speed:

            S = G_free + K_img - C_sw B⁻¹ C_ws

        G_free the free-space single layer, K_img what the periodic images add, as a
        low-rank table over the box the hairs can reach (``_image_table``:
        smooth, its nearest singularity a cell away, so a small table meets
        IMAGE_TOL; the periodic assembly of G_bb where it does not), and
        C_sw B⁻¹ C_ws with B⁻¹ formed once per scene.  The same operator as
        ``ChannelWalls.schur`` to round-off (tests/physics/test_channel_fsi.py)."""
        topo = self.topo
        Ms = mass_matrix(topo, pos)
        table = self._image_table()
        if table is not None:
            x0, x1, y0, y1 = self._flexible_box()
            if not (pos[:, 0].min() >= x0 and pos[:, 0].max() <= x1 and pos[:, 1].min() >= y0
                    and pos[:, 1].max() <= y1):
                table = None  # a node outside the table's box
        self.nschur += 1
        if table is None:  # the periodic assembly of the swimmer's own block
            a_s, b_s = element_endpoints(topo, pos)
            w_s = _node_weights(a_s, b_s, topo.elems, topo.n_nodes)
            S = self.scene.kernel_blocks(pos, np.arange(topo.n_nodes), a_s, b_s, topo.elems, topo.n_nodes, w_s)
            S -= self.scene.wall_term(pos, topo, Ms)
            return _rotate_to_body(S, self.theta) if turn else S
        # all in the lab frame, turned once: the free-space assembly at the body-frame positions
        # differs from the turned lab-frame one by ~1e-9 relative (its quadrature), the direct method's
        # numbers are the lab frame's
        left, right = self._proxy_factors(pos, table)
        S = self._free_matrix(pos)
        S += left @ right.T
        S -= self.scene.wall_term(pos, topo, Ms)
        return _rotate_to_body(S, self.theta) if turn else S

    def _image_table(self):
        """The low-rank Chebyshev table of ``ChannelWalls.image_kernel`` over
        the padded box the hairs can reach, (px, py, U_k, V_k, [U_x | U_y],
        [V_x | V_y]) as ``_proxy_factors`` takes it; None where it misses
        IMAGE_TOL at its check points (built once, on first use)."""
        if self._image is not None:
            return self._image or None
        box = self._flexible_box()
        chk_t, chk_s = _check_points(box, 13)
        K_chk = self.scene.image_kernel(chk_t, chk_s)
        scale = np.abs(K_chk).max()
        # the images' nearest singularity: a source's image a cell away, at least ℓ_cell - (x extent) off
        delta = self.cell_length - (box[1] - box[0])
        self._image = False
        if not delta > 0.0:
            return None

        def n_for(half):
            rho = delta / half + math.sqrt(1.0 + (delta / half) ** 2)
            return math.ceil(math.log(1.0 / IMAGE_TOL) / math.log(rho)) + 3

        nx, ny = max(4, n_for(0.5 * (box[1] - box[0]))), max(4, n_for(0.5 * (box[3] - box[2])))
        if nx > PROXY_MAX or ny > PROXY_MAX:
            return None
        px, py = _cheb_points(box[0], box[1], nx), _cheb_points(box[2], box[3], ny)
        grid = np.stack(np.meshgrid(px, py, indexing="ij"), axis=-1).reshape(-1, 2)
        u, sig, vt = np.linalg.svd(self.scene.image_kernel(grid, grid))
        r = max(1, int(np.sum(sig > 0.1 * IMAGE_TOL * sig[0])))
        Uk, Vk = u[:, :r] * sig[:r], vt[:r].T
        approx = (_expand(self._interp(px, py, chk_t)) @ Uk) @ (_expand(self._interp(px, py, chk_s)) @ Vk).T
        self.image_error = float(np.abs(approx - K_chk).max() / scale)
        if self.image_error > IMAGE_TOL:
            return None
        self._image = (px, py, Uk, Vk, np.ascontiguousarray(np.hstack([Uk[0::2], Uk[1::2]])),
                       np.ascontiguousarray(np.hstack([Vk[0::2], Vk[1::2]])))
        self.image_shape = (nx, ny, r)
        return self._image

    def _flexible_box(self):
        """The lab-frame box [λ] (x0, x1, y0, y1) the swimmer's nodes can reach:
        the envelope, padded for stretched hairs (``_build_proxy``'s box)."""
        x_lo, x_hi, y_lo, y_hi = self.envelope
        pad = 1e-3 * max(x_hi - x_lo, 1e-3)
        if self.flexible and self.params.has_hairs:
            pad += (FLEXIBLE_STRETCH - 1.0) * self.params.H
        return (x_lo - pad, x_hi + pad, y_lo - pad, y_hi + pad)

    def _check_inside(self, pos):
        """Every node [λ, lab frame] on the swimmer's side of every wall, off
        it (flexible hairs move; the clearance was checked for hairs within H
        of their roots): NearContactError otherwise."""
        y_lo, y_hi = pos[:, 1].min(), pos[:, 1].max()
        for yw, above in zip(self.walls_y, self._wall_above):
            gap = yw - y_hi if above else y_lo - yw
            if not gap > 0.0:
                raise NearContactError(
                    f"a node of the swimmer reaches the wall y={yw:g} (gap {gap:.3g} λ; y0={self.y0:g}, "
                    f"theta={self.theta:g}): the hairs bend or stretch beyond the clearance")

    def set_method(self, method: str) -> None:
        """Switch the operator to method "direct", "proxy" or "auto"
        (module docstring); "proxy" raises ValueError where it misses its
        tolerance.  The phase cache of the rigid solver is cleared."""
        if method not in METHODS:
            raise ValueError(f"method={method!r} is not one of {METHODS}")
        self._phase_cache.clear()
        self.method_requested = method
        self.method = self._choose_method(method)

    def field_velocity(self, phase, points):
        """Fluid velocity [λ/T] at field points (M, 2) [λ] in the lab frame
        (walls at rest), Poiseuille part included."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if not np.all(np.isfinite(points)):
            raise ValueError("points must be finite")
        fw, u0, _ = self.wall_unknowns(phase.pos, phase.traction)
        u = self.scene.field(points, phase.pos, self.topo, phase.traction, fw, u0)
        if self.has_G:
            yy = points[:, 1] - self.y_c
            u[:, 0] += phase.dp * 0.5 * (0.25 * self.W**2 - yy * yy) / self.cell_length
        return u

    def solve_state(self, t, pos, vel_shape, *, factors=None, walls: bool = True) -> ChannelPhaseResult:
        lu, R, Ms, q, X = factors if factors is not None else self._factorise(t, pos)
        ns = pos.shape[0]
        n2 = 2 * ns
        rhs = np.zeros(lu[0].shape[0])
        rhs[:n2] = vel_shape.ravel()
        z = lu_solve_factors(lu, rhs)
        self.nsolve += 1
        if not np.all(np.isfinite(z)):
            raise SolverError(f"non-finite solution at t={t} for {self.params}", t=t, params=self.params)
        trac = z[:n2].reshape(-1, 2)
        nr = R.shape[1]
        xi = z[n2:n2 + nr]
        vel_lab = vel_shape + (R @ xi).reshape(-1, 2)
        power = float(trac[:, 0] @ (Ms @ vel_lab[:, 0]) + trac[:, 1] @ (Ms @ vel_lab[:, 1]))
        if not power > 0.0:
            raise SolverError(
                f"non-positive dissipated power {power:.3g} at t={t:.4g} for {self.params} between walls "
                f"{self.walls_y}: the mesh is too coarse for this geometry", t=t, params=self.params, power=power)
        # the rigid modes are along the lab axes (ξ = U_lab, V_lab, Ω of the
        # centroid); the result is in the package's body frame, turned here once
        if self.params.mode == "paper":
            U_lab, V_lab, Om = float(xi[0]) * math.cos(self.theta), float(xi[0]) * math.sin(self.theta), 0.0
        else:
            U_lab, V_lab = float(xi[0]), float(xi[1])
            Om = float(xi[2]) if nr > 2 else 0.0
        U, V = (float(v) for v in lab_to_body(U_lab, V_lab, self.theta))
        if self.params.mode == "paper":
            V = 0.0  # the paper mode moves along the body axis only (exactly; round-off removed)
        dp = float(z[n2 + nr]) if self.has_G else 0.0
        Q = float(q @ z[:n2] + self.W**3 / (12.0 * self.cell_length) * dp) if q is not None else (
            float(self._flux_weights(pos, Ms) @ z[:n2]) if self.is_channel else float("nan"))
        res = ChannelPhaseResult(t=t, U=U, V=V, Omega=Om, power=power, traction=trac, pos=pos, vel=vel_lab,
                                 Q=Q, dp=dp, U_lab=U_lab, V_lab=V_lab)
        if walls:
            fw, u0, _ = self.wall_unknowns(pos, trac, X)
            res.wall_traction = fw
            res.wall_force = self.scene.wall_forces(fw, dp)
            res.u0 = u0
        return res

    def solve_phase(self, t: float) -> ChannelPhaseResult:
        pos, vel = self.lab_state(t)
        key = round(float(t) % 1.0, 12)
        cached = self._phase_cache.get(key) if self.cache_phases else None
        if cached is not None:
            return self.solve_state(t, pos, vel, factors=cached, walls=cached[4] is not None)
        if self.params.has_hairs:
            hit = find_crossing(self.topo, pos)
            if hit is not None:
                raise NearContactError(
                    f"elements {hit[0]} and {hit[1]} intersect at t={t:.4g}: rigid mastigonemes cross each other "
                    f"or the flagellum ({self.params.heights_text()}, Nm={self.params.Nm}, A={self.params.A}); lower H, Nm or A")
        factors = self._factorise(t, pos)
        nbytes = factors[0][0].nbytes + (factors[4].nbytes if factors[4] is not None else 0)
        if self.cache_phases and (len(self._phase_cache) + 1) * nbytes <= self.cache_bytes:
            self._phase_cache[key] = factors
        return self.solve_state(t, pos, vel, factors=factors, walls=factors[4] is not None)

    def cycle(self, progress: bool = False) -> CycleResult:
        p = self.params
        t0 = time.perf_counter()
        res = [self.solve_phase(float(t)) for t in phase_times(p.phases, progress)]
        out = CycleResult.from_phases(
            p, [r.U for r in res], [r.V for r in res], [r.Omega for r in res], [r.power for r in res],
            time.perf_counter() - t0,
            {"nassemble": self.nassemble, "nlu": self.nlu, "nsolve": self.nsolve, "nschur": self.nschur},
        )
        out.U_lab = float(np.mean([r.U_lab for r in res]))  # [λ/T], lab frame (along the channel)
        out.V_lab = float(np.mean([r.V_lab for r in res]))  # [λ/T], lab frame (across the channel)
        out.far_field = self.far_field
        out.Q = float(np.mean([r.Q for r in res]))  # [λ²/T]
        out.dp = float(np.mean([r.dp for r in res]))  # [μ/T]
        out.Q_t = np.array([r.Q for r in res])
        out.dp_t = np.array([r.dp for r in res])
        out.method = self.method
        out.cell_length = self.cell_length
        out.n_wall_nodes = self.walls.n_nodes
        return out


def _rotate_to_body(S: np.ndarray, theta: float) -> np.ndarray:
    """Rᵀ S R for the block-diagonal rotation R (u_lab = R(θ) u_body per
    node, interleaved (x, y) components): a lab-frame operator in the body
    frame."""
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty_like(S)
    # columns: f_lab = R f_body
    out[:, 0::2] = c * S[:, 0::2] + s * S[:, 1::2]
    out[:, 1::2] = c * S[:, 1::2] - s * S[:, 0::2]
    # rows: u_body = Rᵀ u_lab
    ux, uy = out[0::2].copy(), out[1::2].copy()
    out[0::2] = c * ux + s * uy
    out[1::2] = c * uy - s * ux
    return out


def _turn_rows(X: np.ndarray, theta: float) -> np.ndarray:
    """Rᵀ X for the block-diagonal rotation R(θ) (interleaved (x, y) rows of
    a vector or of the columns of a matrix): lab-frame components to the
    body frame."""
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty_like(X)
    out[0::2] = c * X[0::2] + s * X[1::2]
    out[1::2] = c * X[1::2] - s * X[0::2]
    return out


def _gauss_scatter(elems, le, w_a, w_b, n_nodes):
    """The sparse (n_nodes × n_elems·n_q) map that integrates values at each
    element's Gauss points against the two hat functions: row elems[e, 0]
    gets le[e]·w_a[q] at (e, q), row elems[e, 1] gets le[e]·w_b[q]."""
    import scipy.sparse as sp

    m, nq = elems.shape[0], w_a.size
    cols = np.arange(m * nq).reshape(m, nq)
    rows = np.concatenate([np.repeat(elems[:, 0], nq), np.repeat(elems[:, 1], nq)])
    vals = np.concatenate([(le[:, None] * w_a[None, :]).ravel(), (le[:, None] * w_b[None, :]).ravel()])
    return sp.csr_matrix((vals, (rows, np.concatenate([cols.ravel(), cols.ravel()]))), shape=(n_nodes, m * nq))


def _expand(L: np.ndarray) -> np.ndarray:
    """Scalar interpolation (n × P) to interleaved two-component (2n × 2P)."""
    n, P = L.shape
    E = np.zeros((2 * n, 2 * P))
    E[0::2, 0::2] = L
    E[1::2, 1::2] = L
    return E


_FREE = FreeSpaceKernel()
