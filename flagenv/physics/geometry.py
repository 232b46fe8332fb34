"""Mesh of line elements over the flagellum and its mastigonemes, and the
prescribed (rigid-hair) kinematics.

All beams form one graph of straight two-node elements.  A mastigoneme root is
the flagellum node at the hair's material coordinate: the upper and the lower
hair share it (paper Fig. 2, hairs on both sides, s from -H to H).

Kinematics (paper Eq. (1) and the text after Eq. (1)):

    flagellum:     x = X,   y = A sin(ωt - kX),           ω = 2π/T, k = 2π/λ
    tangent angle: θ = arctan(∂y/∂X)
    mastigoneme:   x = X_j - s sin θ,   y = y(X_j) + s cos θ,   s ∈ [-H_bottom, H_top]

The upper row (s > 0, side 0) and the lower row (s < 0, side 1) may have
different heights (``SwimmerParams.H_top`` / ``H_bottom``; equal by default,
s ∈ [-H, H] as in the paper).  Each row gets the same number of elements,
n_per_hair, tip-graded over its own height.  A row of height 0 has no hairs:
its entries of ``Topology.hair_nodes`` all repeat the root's id (a hair
collapsed onto its root, with no node and no element of its own).

These positions are in the body frame.  The rigid-body motion of the frame
(U, V, Ω) is found by the solver.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import SwimmerParams

OMEGA = 2.0 * math.pi  # ω [1/T]
K_WAVE = 2.0 * math.pi  # k [1/λ]


@dataclass(frozen=True)
class Topology:
    """Connectivity of the node graph; independent of time.

    Attributes:
        X: (n_flag,) material coordinate of each flagellum node [λ].
        flag_nodes: (n_flag,) node ids of the flagellum, in order of X.
        hair_roots: (n_hairs,) flagellum node id of each hair root.
        hair_nodes: (n_hairs, 2, n_per_hair+1) node ids along each hair,
            side 0 = upper (s > 0), side 1 = lower (s < 0); index 0 is the root.
        hair_s: (n_per_hair+1,) distance from the root of each hair node [λ]
            (graded towards the tip, see ``hair_node_distances``), for a
            swimmer with equal rows (height H).  With unequal rows it is the
            taller row's (H = max of the rows): use ``row_s``.
        elems: (M, 2) node ids of every element.
        elem_shift: (M, 2) offset [λ] added to the second node's position
            (non-zero only for the element that wraps round a periodic cell).
        period: the periodic cell length [λ], or None in free space.
        n_nodes: total node count.
        hair_s_rows: (2, n_per_hair+1) the distances of each row (side 0
            upper, side 1 lower) when the rows differ; None when both rows
            are ``hair_s``.
    """

    X: np.ndarray
    flag_nodes: np.ndarray
    hair_roots: np.ndarray
    hair_X: np.ndarray
    hair_nodes: np.ndarray
    hair_s: np.ndarray
    elems: np.ndarray
    elem_shift: np.ndarray
    period: float | None
    n_nodes: int
    hair_s_rows: np.ndarray | None = None

    @property
    def n_flag(self) -> int:
        return int(self.flag_nodes.size)

    def row_s(self, side: int) -> np.ndarray:
        """(n_per_hair+1,) distances [λ] from the root along the hairs of row
        ``side`` (0 upper, 1 lower); all zero for an absent row."""
        return self.hair_s if self.hair_s_rows is None else self.hair_s_rows[side]

    def row_present(self, side: int) -> bool:
        """Whether row ``side`` (0 upper, 1 lower) has hairs (height > 0)."""
        return bool(self.hair_nodes.shape[0]) and bool(self.row_s(side)[-1] > 0.0)

    @property
    def is_hair(self) -> np.ndarray:
        mask = np.zeros(self.n_nodes, dtype=bool)
        mask[self.n_flag:] = True
        return mask


def hair_root_positions(p: SwimmerParams) -> np.ndarray:
    """Material coordinates X_j [λ] of the mastigoneme roots, spaced ΔS = λ/Nm
    and centred on the flagellum (at (j + 1/2) ΔS when Nm·L is whole)."""
    n = p.n_hairs
    if n == 0:
        return np.zeros(0)
    ds = 1.0 / p.Nm
    x0 = 0.5 * (p.L - (n - 1) * ds)
    return x0 + ds * np.arange(n)


def hair_node_distances(H: float, n: int) -> np.ndarray:
    """Distances [λ] of the n+1 nodes along a hair from its root, graded
    towards the free tip: s_i = H sin(π i / 2n).

    The traction on a thin plate has an inverse-square-root singularity at a
    free edge; uniform linear elements then converge like h^(1/2) (measured:
    U changes by 1e-3 λ/T per halving at n/λ = 128).  With this grading the
    reference scene's U converges at observed order ~2 (scripts/validation.py).
    """
    return H * np.sin(0.5 * np.pi * np.arange(n + 1) / n)


def build_topology(p: SwimmerParams) -> Topology:
    """Build the node graph for ``p``.

    The flagellum is cut at the hair roots, and each piece is divided into
    ceil(length · n_per_wavelength) equal elements, so that every root is a
    node and the mesh is nearly uniform.
    """
    periodic = p.domain == "periodic"
    roots_X = hair_root_positions(p)
    breaks = np.concatenate([[0.0], roots_X, [p.L]])
    pieces = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        n = max(1, math.ceil((b - a) * p.n_per_wavelength - 1e-9))
        pieces.append(np.linspace(a, b, n + 1)[:-1])
    X = np.concatenate(pieces)
    if not periodic:
        X = np.append(X, p.L)
    n_flag = X.size
    flag_nodes = np.arange(n_flag)
    elems = [np.stack([flag_nodes[:-1], flag_nodes[1:]], axis=1)]
    shifts = [np.zeros((n_flag - 1, 2))]
    if periodic:
        elems.append(np.array([[n_flag - 1, 0]]))
        shifts.append(np.array([[p.L, 0.0]]))

    n_hairs = roots_X.size
    nh = p.n_per_hair
    hair_roots = np.array([int(np.argmin(np.abs(X - xr))) for xr in roots_X], dtype=int)
    if n_hairs:
        assert np.allclose(X[hair_roots], roots_X, atol=1e-12)
    hair_nodes = np.zeros((n_hairs, 2, nh + 1), dtype=int)
    heights = p.row_heights  # (upper, lower) [λ]; equal unless the rows differ
    next_id = n_flag
    for j in range(n_hairs):
        for side in range(2):
            hair_nodes[j, side, 0] = hair_roots[j]
            if heights[side] == 0.0:  # no hairs on this side: collapsed onto the root
                hair_nodes[j, side, 1:] = hair_roots[j]
                continue
            hair_nodes[j, side, 1:] = np.arange(next_id, next_id + nh)
            next_id += nh
            ids = hair_nodes[j, side]
            elems.append(np.stack([ids[:-1], ids[1:]], axis=1))
            shifts.append(np.zeros((nh, 2)))
    return Topology(
        X=X,
        flag_nodes=flag_nodes,
        hair_roots=hair_roots,
        hair_X=roots_X,
        hair_nodes=hair_nodes,
        hair_s=hair_node_distances(p.H, nh),
        elems=np.concatenate(elems, axis=0).astype(int),
        elem_shift=np.concatenate(shifts, axis=0),
        period=float(p.L) if periodic else None,
        n_nodes=next_id,
        hair_s_rows=None if p.rows_symmetric else np.stack([hair_node_distances(h, nh) for h in heights]),
    )


def wave(p: SwimmerParams, X: np.ndarray, t: float):
    """The prescribed travelling wave, paper Eq. (1), and its derivatives.

    Returns (y, dy/dt, dy/dX, d²y/dXdt, d²y/dX²) at material points X and time t.
    """
    phase = OMEGA * t - K_WAVE * X
    s, c = np.sin(phase), np.cos(phase)
    y = p.A * s
    y_t = p.A * OMEGA * c  # [λ/T]
    y_X = -p.A * K_WAVE * c
    y_Xt = p.A * K_WAVE * OMEGA * s
    y_XX = -p.A * K_WAVE**2 * s
    return y, y_t, y_X, y_Xt, y_XX


def root_frames(p: SwimmerParams, topo: Topology, t: float):
    """Position [λ], tangent angle θ [rad] and angular rate dθ/dt [rad/T] of
    the flagellum at each mastigoneme root (body frame).  A clamped hair
    leaves its root along the normal, at angle θ + 90°."""
    Xr = topo.hair_X
    y, y_t, y_X, y_Xt, _ = wave(p, Xr, t)
    theta = np.arctan(y_X)
    theta_t = y_Xt / (1.0 + y_X**2)
    pos = np.stack([Xr, y], axis=1)
    vel = np.stack([np.zeros_like(Xr), y_t], axis=1)
    return pos, vel, theta, theta_t


def body_state(p: SwimmerParams, topo: Topology, t: float):
    """Node positions and shape velocities in the body frame at time t, with
    rigid mastigonemes clamped perpendicular to the local tangent.

    Returns:
        pos: (n_nodes, 2) [λ]
        vel: (n_nodes, 2) [λ/T], the deformation velocity (rigid-body part
            excluded).
    """
    pos = np.zeros((topo.n_nodes, 2))
    vel = np.zeros((topo.n_nodes, 2))
    y, y_t, *_ = wave(p, topo.X, t)
    pos[topo.flag_nodes, 0] = topo.X
    pos[topo.flag_nodes, 1] = y
    vel[topo.flag_nodes, 1] = y_t
    if topo.hair_nodes.size:
        rpos, rvel, theta, theta_t = root_frames(p, topo, t)
        normal = np.stack([-np.sin(theta), np.cos(theta)], axis=1)  # (n_hairs, 2)
        dnormal = -theta_t[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        for side, sign in ((0, 1.0), (1, -1.0)):
            if not topo.row_present(side):  # a row of height 0 has no nodes
                continue
            ids = topo.hair_nodes[:, side, 1:]  # (n_hairs, nh)
            s = sign * topo.row_s(side)[1:]  # (nh,)
            pos[ids] = rpos[:, None, :] + s[None, :, None] * normal[:, None, :]
            vel[ids] = rvel[:, None, :] + s[None, :, None] * dnormal[:, None, :]
    return pos, vel


def element_endpoints(topo: Topology, pos: np.ndarray):
    """(M, 2) start and end coordinates of every element (periodic wrap applied)."""
    a = pos[topo.elems[:, 0]]
    b = pos[topo.elems[:, 1]] + topo.elem_shift
    return a, b


def mass_matrix(topo: Topology, pos: np.ndarray):
    """Consistent mass matrix M_ab = ∫ N_a N_b ds of the linear traction
    interpolation (paper Eq. (A11)), as a scipy sparse (n_nodes × n_nodes)."""
    import scipy.sparse as sp

    a, b = element_endpoints(topo, pos)
    le = np.linalg.norm(b - a, axis=1)
    i, j = topo.elems[:, 0], topo.elems[:, 1]
    rows = np.concatenate([i, j, i, j])
    cols = np.concatenate([i, j, j, i])
    vals = np.concatenate([le / 3, le / 3, le / 6, le / 6])
    return sp.csr_matrix((vals, (rows, cols)), shape=(topo.n_nodes, topo.n_nodes))


class MassOperator:
    """The consistent mass matrix of ``mass_matrix`` as an operator: M @ x
    for x (n_nodes,) or (n_nodes, k), from the element lengths, without
    building the sparse matrix (the FSI applies M a few times per step)."""

    def __init__(self, topo: Topology, pos: np.ndarray):
        a, b = element_endpoints(topo, pos)
        self.le = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])  # [λ]
        self.i, self.j = topo.elems[:, 0], topo.elems[:, 1]
        self.n = topo.n_nodes

    def __matmul__(self, x):
        x = np.asarray(x, dtype=float)
        if x.ndim == 2:
            return np.stack([self @ x[:, c] for c in range(x.shape[1])], axis=1) if x.shape[1] else x.copy()
        xi, xj = x[self.i], x[self.j]
        w3, w6 = self.le / 3.0, self.le / 6.0
        return (np.bincount(self.i, w3 * xi + w6 * xj, self.n)
                + np.bincount(self.j, w6 * xi + w3 * xj, self.n))


def find_crossing(topo: Topology, pos: np.ndarray, backend: str | None = None):
    """First pair of elements that share no node but intersect, or None.

    Rigid hairs tilted by the wave can sweep through their neighbours when
    they are tall and dense (large H*·Nm·kA); such a shape is not a body.
    """
    a, b = element_endpoints(topo, pos)
    e = topo.elems
    if backend is None:
        from .quadrature import BACKEND as backend
    if backend == "numba":
        from ._assembly_numba import first_crossing_numba

        i, j = first_crossing_numba(a, b, e.astype(np.int64), -1.0 if topo.period is None else topo.period)
        return None if i < 0 else (int(i), int(j))
    M = e.shape[0]
    i, j = np.triu_indices(M, k=1)
    share = (e[i, 0] == e[j, 0]) | (e[i, 0] == e[j, 1]) | (e[i, 1] == e[j, 0]) | (e[i, 1] == e[j, 1])
    i, j = i[~share], j[~share]
    if topo.period is not None:
        # compare against the nearest periodic image of element j
        mid_i = 0.5 * (a[i, 0] + b[i, 0])
        mid_j = 0.5 * (a[j, 0] + b[j, 0])
        sh = topo.period * np.round((mid_i - mid_j) / topo.period)
    else:
        sh = 0.0
    p, r = a[i], b[i] - a[i]
    q = a[j] + np.stack([sh + 0 * a[j, 0], 0 * a[j, 1]], axis=1)
    s = b[j] - a[j]
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / den
        u = (qp[:, 0] * r[:, 1] - qp[:, 1] * r[:, 0]) / den
    par = np.abs(den) <= 1e-9 * np.linalg.norm(r, axis=1) * np.linalg.norm(s, axis=1)
    hit = ~par & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    if not hit.any():
        return None
    k = int(np.argmax(hit))
    return int(i[k]), int(j[k])
