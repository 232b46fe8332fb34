"""Rigid-hair boundary-element swimmer: one linear solve per phase.

At each phase t the body-frame shape and its deformation velocity u_s are
prescribed (``geometry.body_state``).  The unknowns are the nodal tractions t
exerted on the fluid (paper Eq. (A10), T = -T_d) and the rigid-body velocity
ξ of the body frame.  With R the (2N × n_r) matrix of rigid modes and
M the consistent mass matrix (paper Eq. (A11)):

    G t - R ξ = u_s          no-slip at every node   (paper Eq. (A10))
    Rᵀ (M ⊗ I) t = 0         zero net force (and torque) on the swimmer

Rigid modes by kinematics:

* ``paper``: ξ = (U,), translation in x only; the y-motion is prescribed.
* ``free`` (finite domain): ξ = (U, V, Ω) about the flagellum's centroid
  (the mean of its nodes), in the body frame's axes.  Unequal hair rows
  (``SwimmerParams.H_top`` ≠ ``H_bottom``) make the swimmer turn: Ω ≠ 0.
  The cycle mean of V still vanishes when the hair roots sit symmetrically
  about X = L/2 (they do, ``geometry.hair_root_positions``): reflecting
  x → L - x and reversing time t → -t maps the wave A sin(ωt - kx) onto
  itself at t' = (kL + π)/ω - t, and Stokes flow is reversible, so
  V(t) = -V(L + 1/2 - t) [T] (U and Ω are even under it).
  The swimmer's path is a circle of radius U/Ω (cycle means).
* ``free`` (periodic domain): ξ = (U, V); a torque per period has no meaning
  for an infinite sheet.

The mean dissipated power is P = ∫ f·u ds = tᵀ (M ⊗ I) u over the whole body,
which Stokes flow makes positive.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .errors import NearContactError, SolverError
from .geometry import body_state, build_topology, element_endpoints, find_crossing, mass_matrix
from .kernels import make_kernel
from .params import SwimmerParams
from .quadrature import single_layer_matrix

# Unknowns (2 N_nodes + rigid modes) from which ``RigidBEM(reuse="auto")``
# solves its phases on the reuse path (``RigidBEM`` docstring); below it, the
# exact LU path.  From ``scripts/bench_scaling.py``'s crossover table: the
# reuse path was 2.3x slower than the LU path at 387 unknowns and 0.61x it at 771.
REUSE_MIN_UNKNOWNS = 750
# Earlier phases the reuse path looks back to for a translate: 2 covers hairs
# spaced two phases' travel apart (Nm = 16 at 32 phases and 64 elements per λ).
REUSE_LOOKBACK = 2


VELOCITY_FRAME = "body"  # the frame of every (U, V) a solver returns (docs: BRIEF "Frames")


def body_to_lab(U, V, theta):
    """Body-frame (U, V) [λ/T] of a body at angle θ [rad] to the lab's x axis
    in the lab frame: (U cos θ − V sin θ, U sin θ + V cos θ) (scalars or arrays)."""
    c, s = np.cos(theta), np.sin(theta)
    return U * c - V * s, U * s + V * c


def lab_to_body(U_lab, V_lab, theta):
    """The inverse of ``body_to_lab``: (U_lab cos θ + V_lab sin θ, −U_lab sin θ + V_lab cos θ)."""
    c, s = np.cos(theta), np.sin(theta)
    return U_lab * c + V_lab * s, -U_lab * s + V_lab * c


@dataclass
class PhaseResult:
    """The solution at one phase.

    U, V: rigid velocity [λ/T] in the BODY frame (``frame``: U along the
    body's axis, the direction the wave runs; V toward the upper row), of
    the flagellum's centroid; Omega: angular velocity [rad/T] (the same in
    either frame).  Every solver reports its velocities in this frame; one
    that works in the lab frame (the walls, ``channel.ChannelBEM``) turns
    them once, at its edge.
    traction: (N, 2) force per length exerted on the fluid [μ λ/T / λ].
    pos: (N, 2) node positions [λ]; vel: (N, 2) node velocities in the lab
    frame [λ/T].  power: ∫ f·u ds [μ λ²/T²].
    """

    t: float
    U: float
    V: float
    Omega: float
    power: float
    traction: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    frame: str = VELOCITY_FRAME


@dataclass
class CycleResult:
    """Cycle averages over ``phases`` equally spaced phases (the trapezoid rule
    on a periodic function, spectrally accurate in the number of phases).
    U, V [λ/T] are in the body frame (``frame``, as ``PhaseResult``)."""

    params: SwimmerParams
    U: float
    V: float
    Omega: float
    power: float
    U_t: np.ndarray
    V_t: np.ndarray
    Omega_t: np.ndarray
    power_t: np.ndarray
    wall_time_s: float
    counters: dict = field(default_factory=dict)
    frame: str = VELOCITY_FRAME

    @classmethod
    def from_phases(cls, params, U_t, V_t, Omega_t, power_t, wall_time_s, counters):
        """Cycle averages as the means of per-phase values (all rungs)."""
        U_t, V_t, Omega_t, power_t = (np.asarray(a, dtype=float) for a in (U_t, V_t, Omega_t, power_t))
        return cls(params=params, U=float(U_t.mean()), V=float(V_t.mean()), Omega=float(Omega_t.mean()),
                   power=float(power_t.mean()), U_t=U_t, V_t=V_t, Omega_t=Omega_t, power_t=power_t,
                   wall_time_s=wall_time_s, counters=counters)


_BLAS = None
SMALL_SYSTEM = 2000  # unknowns below which one BLAS thread factorises faster than several


def blas_threads(n: int):
    """Context that runs LAPACK on one thread for systems of fewer than
    ``SMALL_SYSTEM`` unknowns, where thread start-up and spinning cost more
    than they save (threadpoolctl; ~0.05 ms per use)."""
    global _BLAS
    import contextlib

    if n >= SMALL_SYSTEM:
        return contextlib.nullcontext()
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def lu_factorise(S: np.ndarray, t: float, params) -> tuple:
    """LU factors of the phase system ``S`` on as many BLAS threads as its size
    merits (``blas_threads``); a failed factorisation raises ``SolverError``
    with the time ``t`` [T] and the swimmer's parameters.  ``S`` is
    overwritten: the factors are those of Sᵀ, whose memory is S's read in
    Fortran order, so LAPACK works in place instead of on a transposed copy
    (1.76 against 2.67 ms at 389 unknowns, one core); solve with
    ``lu_solve_factors``."""
    try:
        with blas_threads(S.shape[0]):
            return sla.lu_factor(np.ascontiguousarray(S).T, overwrite_a=True, check_finite=True)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"LU factorisation failed at t={t}: {exc}", t=t, params=params) from exc


def lu_solve_factors(lu: tuple, rhs: np.ndarray) -> np.ndarray:
    """S⁻¹ rhs from ``lu_factorise``'s factors (of Sᵀ: LAPACK's trans=1)."""
    return sla.lu_solve(lu, rhs, trans=1, check_finite=False)


def phase_times(phases: int, progress: bool = False, desc: str = "phases"):
    """The cycle's equally spaced phases t_k = k/phases [T], with a progress
    bar when asked (shared by every rung's ``cycle``)."""
    ts = np.arange(phases) / phases
    if not progress:
        return ts
    from tqdm import tqdm

    return tqdm(ts, desc=desc, leave=False)


def rigid_modes(pos: np.ndarray, mode: str, periodic: bool, center: np.ndarray):
    """(2N × n_r) matrix of rigid-body velocity modes at node positions."""
    n = pos.shape[0]
    cols = []
    ex = np.zeros((n, 2))
    ex[:, 0] = 1.0
    cols.append(ex.ravel())
    if mode == "free":
        ey = np.zeros((n, 2))
        ey[:, 1] = 1.0
        cols.append(ey.ravel())
        if not periodic:
            rot = np.stack([-(pos[:, 1] - center[1]), pos[:, 0] - center[0]], axis=1)
            cols.append(rot.ravel())
    return np.stack(cols, axis=1)


class RigidBEM:
    """Stokeslet boundary-element solver for a flagellum with rigid hairs.

    Counters (scipy-style): ``nassemble`` matrix assemblies, ``nlu`` LU
    factorisations, ``nsolve`` triangular solves (LU path) or right-hand
    sides solved (reuse path); on the reuse path also ``linear``'s
    (``linsolve.ReusedLU``) ``niter`` FGMRES iterations and ``nlevel``
    low-rank updates, and ``nreuse_assemble`` assemblies that copied most
    of the previous phase's matrix.

    Two ways to solve a phase (``solve_phase``):

    * the LU path: assemble G (``quadrature``), LU-factorise the saddle-point
      system, solve;
    * the reuse path (``reuse=True``, or "auto" from ``REUSE_MIN_UNKNOWNS``
      unknowns): the phases of a cycle are solved in turn, each from the one
      before.  The travelling wave makes a phase's body-frame shape the
      previous one translated along x, except at the ends, so G copies the
      previous phase's entries and integrates only the rows and columns at
      the ends (``assembly_reuse``); and the system is solved by FGMRES
      preconditioned by an earlier LU updated by the same rows and columns
      (``linsolve.ReusedLU``, relabelled low-rank levels), to a relative
      residual of ``linsolve.RTOL``.  A phase that no earlier one maps onto
      (a scene without the symmetry, a periodic cell, a phase asked out of
      order) is assembled in full and LU-factorised afresh.  The answers equal the LU path's within
      the bound in ``linsolve`` (``tests/physics/test_linsolve.py``).
    """

    supports_walls = False  # domain="channel" is ``channel.ChannelBEM``

    def __init__(self, params: SwimmerParams, *, backend: str | None = None, cache_phases: bool = True,
                 cache_bytes: float = 512e6, reuse="auto", linear=None):
        params.check_hair_resolution()
        if params.domain == "channel" and not self.supports_walls:
            raise ValueError("RigidBEM has no walls: domain='channel' is flagenv.physics.channel.ChannelBEM "
                             "(make_solver picks it)")
        self.params = params
        self.backend = backend
        # A rigid gait has the same shape at the same phase of every cycle, so
        # the LU factors of the phase's system can be kept and a repeated
        # cycle costs triangular solves only (scene-driven caching).
        self.cache_phases = cache_phases
        self.cache_bytes = cache_bytes
        self._phase_cache: dict = {}
        self.topo = build_topology(params)
        self.kernel = make_kernel(self.topo.period)
        self.periodic = self.topo.period is not None
        self.nassemble = 0
        self.nlu = 0
        self.nsolve = 0
        self.nreuse_assemble = 0
        self.quad_stats = {}
        if reuse not in ("auto", True, False):
            raise ValueError(f"reuse={reuse!r} is not one of ('auto', True, False)")
        self.reuse = reuse
        self.linear = linear  # the reuse path's linsolve.ReusedLU (default one made on first use)
        self._reuse_state = None
        self._solution_cache: dict = {}

    @property
    def n_unknowns(self) -> int:
        """2 N_nodes tractions + the rigid modes (the system's size)."""
        nr = 1 if self.params.mode != "free" else (2 if self.periodic else 3)
        return 2 * self.topo.n_nodes + nr

    @property
    def reuse_active(self) -> bool:
        """Whether ``solve_phase`` takes the reuse path (class docstring).
        Never for a solver with walls (its own system, ``channel.ChannelBEM``)."""
        if self.supports_walls:
            return False
        if self.reuse == "auto":
            return self.n_unknowns >= REUSE_MIN_UNKNOWNS
        return bool(self.reuse)

    # -- building blocks -------------------------------------------------
    def single_layer(self, pos: np.ndarray, *, reuse=None) -> np.ndarray:
        """Dense G (2N × 2N) at node positions ``pos`` (``reuse``: see
        ``quadrature.single_layer_matrix``)."""
        topo = self.topo
        a, b = element_endpoints(topo, pos)
        G, self.quad_stats = single_layer_matrix(
            pos, np.arange(topo.n_nodes), a, b, topo.elems, topo.n_nodes, self.kernel,
            backend=self.backend, context=f"{self.params}", log_length=self.params.log_length, reuse=reuse,
        )
        self.nassemble += 1
        return G

    def center(self, pos: np.ndarray) -> np.ndarray:
        return pos[self.topo.flag_nodes].mean(axis=0)

    def system(self, pos: np.ndarray):
        """The saddle-point matrix [[G, -R], [Rᵀ M, 0]] and its pieces."""
        G = self.single_layer(pos)
        R = rigid_modes(pos, self.params.mode, self.periodic, self.center(pos))
        Mb = mass_matrix(self.topo, pos)
        n2 = G.shape[0]
        nr = R.shape[1]
        # (M ⊗ I) acting on interleaved vectors
        MR = np.empty_like(R)
        MR[0::2] = Mb @ R[0::2]
        MR[1::2] = Mb @ R[1::2]
        S = np.zeros((n2 + nr, n2 + nr))
        S[:n2, :n2] = G
        S[:n2, n2:] = -R
        S[n2:, :n2] = MR.T
        return S, R, Mb

    def _factorise(self, t: float, pos: np.ndarray):
        S, R, Mb = self.system(pos)
        lu = lu_factorise(S, t, self.params)
        self.nlu += 1
        return lu, R, Mb

    def solve_state(self, t: float, pos: np.ndarray, vel_shape: np.ndarray, *, factors=None) -> PhaseResult:
        """Solve at given node positions and shape velocities (body frame).
        ``factors`` = (lu, R, Mb) from an earlier factorisation of the same
        geometry skips the assembly and the LU."""
        lu, R, Mb = factors if factors is not None else self._factorise(t, pos)
        n2 = 2 * pos.shape[0]
        rhs = np.zeros(n2 + R.shape[1])
        rhs[:n2] = vel_shape.ravel()
        z = lu_solve_factors(lu, rhs)
        self.nsolve += 1
        return self._phase_result(t, pos, vel_shape, z, R, Mb)

    def _phase_result(self, t, pos, vel_shape, z, R, Mb) -> PhaseResult:
        """The phase's result from the solution z = (tractions, ξ)."""
        n2 = 2 * pos.shape[0]
        if not np.all(np.isfinite(z)):
            raise SolverError(f"non-finite solution at t={t} for {self.params}", t=t, params=self.params)
        trac = z[:n2].reshape(-1, 2)
        xi = z[n2:]
        vel_lab = vel_shape + (R @ xi).reshape(-1, 2)
        power = float(trac[:, 0] @ (Mb @ vel_lab[:, 0]) + trac[:, 1] @ (Mb @ vel_lab[:, 1]))
        if not power > 0.0:
            # Stokes flow dissipates; a non-positive value means the discrete
            # problem is under-resolved, so no number is returned.
            raise SolverError(
                f"non-positive dissipated power {power:.3g} at t={t:.4g} for {self.params}: the mesh is too coarse "
                "for this geometry (raise n_per_wavelength / n_per_hair)",
                t=t, params=self.params, power=power,
            )
        U = float(xi[0])
        V = float(xi[1]) if xi.size > 1 else 0.0
        Om = float(xi[2]) if xi.size > 2 else 0.0
        return PhaseResult(t=t, U=U, V=V, Omega=Om, power=power, traction=trac, pos=pos, vel=vel_lab)

    # -- public interface ------------------------------------------------
    def solve_phase(self, t: float) -> PhaseResult:
        """Solve at phase t [T] (rigid hairs, prescribed kinematics)."""
        pos, vel = body_state(self.params, self.topo, t)
        key = round(float(t) % 1.0, 12)
        if self.reuse_active:
            return self._solve_phase_reuse(t, key, pos, vel)
        cached = self._phase_cache.get(key) if self.cache_phases else None
        if cached is not None:
            return self.solve_state(t, pos, vel, factors=cached)
        self._check_crossing(t, pos)
        factors = self._factorise(t, pos)
        if self.cache_phases and (len(self._phase_cache) + 1) * factors[0][0].nbytes <= self.cache_bytes:
            self._phase_cache[key] = factors
        return self.solve_state(t, pos, vel, factors=factors)

    def _check_crossing(self, t, pos):
        if self.params.has_hairs:
            hit = find_crossing(self.topo, pos)
            if hit is not None:
                raise NearContactError(
                    f"elements {hit[0]} and {hit[1]} intersect at t={t:.4g}: rigid mastigonemes cross each other "
                    f"or the flagellum ({self.params.heights_text()}, Nm={self.params.Nm}, A={self.params.A}); "
                    "lower H, Nm or A"
                )

    def _solve_phase_reuse(self, t: float, key: float, pos: np.ndarray, vel: np.ndarray) -> PhaseResult:
        """The reuse path (class docstring): G from the previous phase's,
        the system by ``linsolve.ReusedLU`` with a relabelled low-rank level."""
        from .assembly_reuse import ShiftReuse
        from .linsolve import ReusedLU

        cached = self._solution_cache.get(key) if self.cache_phases else None
        if cached is not None:
            self.nsolve += 1
            return self._phase_result(t, pos, vel, *cached)
        self._check_crossing(t, pos)
        n = self.topo.n_nodes
        n2 = 2 * n
        N = self.n_unknowns
        st = self._reuse_state
        if st is None:
            if self.linear is None:
                self.linear = ReusedLU()
            st = self._reuse_state = {"planner": ShiftReuse(self.topo), "bufs": [None] * (REUSE_LOOKBACK + 1),
                                      "history": []}
        # the phases solved last, newest last: (t, pos, buffer index, factorization)
        history = st["history"]
        i_new = min(set(range(REUSE_LOOKBACK + 1)) - {h[2] for h in history})
        if st["bufs"][i_new] is None:
            st["bufs"][i_new] = np.empty((N, N))
        S = st["bufs"][i_new]
        plan, src = None, None
        for h in reversed(history):  # the earlier phase of which most maps onto this one
            dt = (float(t) - h[0]) % 1.0  # [T]; the wave travels λ/T along x (paper Eq. (1))
            cand = st["planner"].plan(h[1], pos, [[dt, 0.0], [dt - 1.0, 0.0]])
            if cand is not None and (plan is None or cand.n_mapped > plan.n_mapped):
                plan, src = cand, h
        if plan is not None:
            S_old = st["bufs"][src[2]]
            self.single_layer(pos, reuse=(S_old[:n2, :n2], plan.node_src, plan.col_src, plan.dirty_elems,
                                          S[:n2, :n2]))
            self.nreuse_assemble += 1
        else:
            S[:n2, :n2] = self.single_layer(pos)
        R = rigid_modes(pos, self.params.mode, self.periodic, self.center(pos))
        Mb = mass_matrix(self.topo, pos)
        nr = R.shape[1]
        MR = np.empty_like(R)
        MR[0::2] = Mb @ R[0::2]
        MR[1::2] = Mb @ R[1::2]
        S[:n2, n2:] = -R
        S[n2:, :n2] = MR.T
        S[n2:, n2:] = 0.0
        kw = {}
        if plan is not None:
            relabel = np.full(N, -1, dtype=np.int64)
            m = plan.node_src >= 0
            ids = np.nonzero(m)[0]
            relabel[2 * ids] = 2 * plan.node_src[m]
            relabel[2 * ids + 1] = 2 * plan.node_src[m] + 1
            rigid = np.arange(n2, N)
            relabel[rigid] = rigid  # the rigid modes' rows and columns change with the centroid: marked changed
            dirty = np.nonzero(plan.col_src < 0)[0]
            kw = {"relabel": relabel, "like": src[3], "changed_rows": rigid,
                  "changed_cols": np.concatenate([2 * dirty, 2 * dirty + 1, rigid])}
        else:
            # no earlier phase maps onto this one (a phase step that is not a
            # whole number of elements and hair spacings, a periodic cell, the
            # first phase): a fresh LU, as on the LU path -- the plain stale
            # preconditioner was measured slower than that at 1/8 and 1/12 T steps
            self.linear.reset()
        nf = self.linear.nfactor
        fac = self.linear.factorize(S, context=f"reuse-path solve at t={t} for {self.params}", t=t,
                                    params=self.params, keep=True, **kw)
        rhs = np.zeros(N)
        rhs[:n2] = vel.ravel()
        z = fac.solve(rhs)
        self.nlu += self.linear.nfactor - nf
        self.nsolve += 1
        history.append((float(t), pos, i_new, fac))
        del history[:-REUSE_LOOKBACK]
        if self.cache_phases:
            self._solution_cache[key] = (z, R, Mb)
        return self._phase_result(t, pos, vel, z, R, Mb)

    def counters(self) -> dict:
        """The work counters (class docstring) as a dict."""
        out = {"nassemble": self.nassemble, "nlu": self.nlu, "nsolve": self.nsolve}
        if self.linear is not None:
            out.update(nreuse_assemble=self.nreuse_assemble, niter=self.linear.niter, nlevel=self.linear.nlevel,
                       nfallback=self.linear.nfallback)
        return out

    def cycle(self, progress: bool = False) -> CycleResult:
        """Cycle-averaged U, V, Ω and power over ``params.phases`` phases."""
        p = self.params
        t0 = time.perf_counter()
        res = [self.solve_phase(float(t)) for t in phase_times(p.phases, progress)]
        return CycleResult.from_phases(
            p, [r.U for r in res], [r.V for r in res], [r.Omega for r in res], [r.power for r in res],
            time.perf_counter() - t0, self.counters(),
        )

    def field_velocity(self, phase: PhaseResult, points: np.ndarray) -> np.ndarray:
        """Fluid velocity [λ/T] at field points (M, 2) [λ], lab frame at rest
        at infinity, from the phase's tractions: u(x) = ∫ G f ds."""
        points = np.atleast_2d(np.asarray(points, dtype=float))
        if not np.all(np.isfinite(points)):
            raise ValueError("points must be finite")
        a, b = element_endpoints(self.topo, phase.pos)
        Gf, _ = single_layer_matrix(
            points, -np.ones(points.shape[0], dtype=int), a, b, self.topo.elems, self.topo.n_nodes, self.kernel,
            backend=self.backend, context="field point", log_length=self.params.log_length,
        )
        return (Gf @ phase.traction.ravel()).reshape(-1, 2)
