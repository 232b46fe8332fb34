"""The time integrator of the FSI: the state, the predictor, BDF2 on the
hairs' root-frame shape, the time grid and step halving (``fsi``'s module
docstring, "Velocity", "Fluid geometry", "State and time").

Units: times [T], lengths [λ], velocities [λ/T] in the body frame
(``bem.VELOCITY_FRAME``), power [μλ²/T²].

``FSIStepper`` owns the state (``fsi_state.FSIState``: hair dofs, time and
the shapes of the last two steps) and moves it: ``step`` (one step, halved
up to ``max_substep_depth`` times when Newton fails), ``advance`` (a span on
the global grid t_k = k/steps_per_cycle), ``run_beat``.  Each step
discretises the no-slip velocity of the hair nodes (paper Eq. (A13): u =
A Δd/Δt is backward Euler on absolute positions; here BDF2 on the
root-frame shape, ``velocity_operator``), builds the step's equations on
the predicted fluid geometry (``fsi_problem.StepSystem``) and hands them to
the Newton solver (``fsi_newton``).  A step that fails past its halvings
checks the positivity of the discrete drag at the fluid geometry it tried
(``check_drag``, ``fsi_drag``): where it is lost, the failure is a
``DiscreteDragError`` (the mesh), not the Newton solve's.

Counters: ``nsteps``, ``nsubsteps`` (halvings), ``nbdf2`` (steps by BDF2),
``nquadratic_start`` (steps whose Newton iteration started from the
quadratic extrapolation), ``ncontact_refused`` (predictions refused because
they would pass through contact).
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from .bem import blas_threads
from ._fsi_numba import hair_velocity
from .errors import ConvergenceError, NearContactError, SolverError
from .fsi_drag import drag_error, drag_positivity
from .fsi_problem import FM_MAX, FM_MIN, FSIProblem, PredictorContact, check_number
from .fsi_state import FSIState
from .geometry import body_state
from .periodic import BeatRecord

FLUID_GEOMETRIES = ("predictor", "implicit")
INTEGRATORS = ("bdf2", "euler", "euler-absolute")
BDF2_MAX_RATIO = 10.0  # a step longer than this times the previous one is taken by backward Euler
CONTACT_EXTRA_DEPTH = 4  # further step halvings allowed when only the predictor meets contact
PREDICTOR_MIN_GAP = 0.05  # [δ] a predicted fluid geometry may not bring a contact pair closer


@dataclass
class NodeRate:
    """The hair-velocity operator B of a step (``velocity_operator``): per
    hair node the 2×2 block (c/Δt) I + Ω S, S = [[0, −1], [1, 0]], acting on
    interleaved (x, y) increments.  c_dt [1/T], Omega (n_hn,) [rad/T]."""

    c_dt: float
    Omega: np.ndarray

    def __matmul__(self, v):
        """B v for v (2 n_hn,) or (2 n_hn, k), or a stack (..., n_hn·2 rows
        grouped as in v)."""
        v = np.asarray(v)
        x, y = v[0::2], v[1::2]
        om = self.Omega.reshape((-1,) + (1,) * (v.ndim - 1))
        out = np.empty_like(v)
        out[0::2] = self.c_dt * x - om * y
        out[1::2] = om * x + self.c_dt * y
        return out


@dataclass
class StepResult:
    """One time step (BDF2 or backward Euler): the state at t [T] (dt [T]:
    the step)."""

    t: float
    U: float
    V: float
    Omega: float
    power: float
    newton_iterations: int
    traction: np.ndarray
    pos: np.ndarray
    dt: float = float("nan")


@dataclass
class AdvanceResult:
    """The record of ``FlexibleFSI.advance``: per step, its end time t [T],
    length dt [T], and the values at its end: U, V [λ/T], Ω [rad/T], power
    [μλ²/T²], Newton iterations; node positions per step if asked."""

    t: np.ndarray
    dt: np.ndarray
    U_t: np.ndarray
    V_t: np.ndarray
    Omega_t: np.ndarray
    power_t: np.ndarray
    newton_iterations: np.ndarray
    snapshots: np.ndarray | None = None

    def _mean(self, x):
        return float(x @ self.dt / self.dt.sum()) if self.dt.size else float("nan")

    @property
    def span(self) -> float:
        return float(self.dt.sum())

    @property
    def U(self) -> float:
        """Time-weighted mean U over the span [λ/T] (the rectangle rule with
        the end-of-step values: spectrally accurate for a periodic gait over
        whole beats, O(Δt) over a transient)."""
        return self._mean(self.U_t)

    @property
    def V(self) -> float:
        return self._mean(self.V_t)

    @property
    def Omega(self) -> float:
        return self._mean(self.Omega_t)

    @property
    def power(self) -> float:
        return self._mean(self.power_t)

    @property
    def distance(self) -> float:
        """∫ U dt over the span [λ] (body-frame x, rectangle rule)."""
        return float(self.U_t @ self.dt)


class FSIStepper:
    """The state of the FSI and its time stepping (module docstring).

    Args: the problem (``fsi_problem.FSIProblem``), the Newton solver
    (``fsi_newton.NewtonSolver``), and ``FlexibleFSI``'s options of the
    same names (checked by the caller).
    """

    # Steps land on the global grid t_k = k Δt = k/S (k integer), except the
    # last step of a span that ends between grid points, which is shortened;
    # the next span then starts with the rest of that grid interval.  So
    # splitting a span at grid points (e.g. two half beats) gives the same
    # steps, bit for bit, as one call over the whole span.
    GRID_TOL = 1e-6  # [Δt] a time within this of a grid point is on it

    def __init__(self, problem: FSIProblem, newton, steps_per_cycle: int, *, integrator: str = "bdf2",
                 fluid_geometry: str = "predictor", implicit_max_iter: int = 20, extrapolate: bool = True,
                 quadratic_start: bool = True, max_substep_depth: int = 3):
        if fluid_geometry not in FLUID_GEOMETRIES:
            raise ValueError(f"fluid_geometry={fluid_geometry!r} is not one of {FLUID_GEOMETRIES}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator={integrator!r} is not one of {INTEGRATORS}")
        self.problem = problem
        self.newton = newton
        self.steps_per_cycle = steps_per_cycle
        self.dt = 1.0 / steps_per_cycle  # [T]
        self.integrator = integrator
        self.fluid_geometry = fluid_geometry
        self.implicit_max_iter = implicit_max_iter
        self.extrapolate = extrapolate
        self.quadratic_start = quadratic_start
        self.max_substep_depth = max_substep_depth
        self._gap_pos, self._gap = None, None  # the last converged step's node positions, and their min_gap
        self._last_geometry = None  # (t [T], fluid geometry) of the last Newton solve tried (``check_drag``)
        self._rel_memo = None  # (pos, theta, t, root-frame shape) of the current state (``root_relative``)
        self._blas_held = False  # inside ``blas_scope``
        self.ncontact_refused = 0
        self.nsteps = 0
        self.nsubsteps = 0
        self.nquadratic_start = 0
        self.nbdf2 = 0
        self.reset()

    @property
    def status(self) -> dict:
        """The work counters."""
        return {"nsteps": self.nsteps, "nsubsteps": self.nsubsteps, "nbdf2": self.nbdf2,
                "nquadratic_start": self.nquadratic_start, "ncontact_refused": self.ncontact_refused}

    @property
    def min_gap(self) -> float:
        """The smallest contact-pair gap [λ] at the last converged step (inf
        without contact or before the first step); computed when asked."""
        contact = self.problem.contact
        if contact is None or self._gap_pos is None:
            return float("inf")
        if self._gap is None:
            self._gap = contact.min_distance(self._gap_pos)
        return self._gap

    # -- state -------------------------------------------------------------
    def reset(self, t: float = 0.0):
        """Straight (rigid-shaped) hairs at time t [T]."""
        p = self.problem
        self.t = float(t)
        self.pos, _ = body_state(p.params, p.topo, self.t)
        self.theta = p.rigid_angles(self.t)
        self._prev = None  # the previous step's hair shape in the root frames
        self._prev_dt = self.dt
        self._prev2 = None  # ... and the one before (the Newton start's quadratic extrapolation)
        self._prev2_dt = None
        self._nsince = 0  # steps since the reset (the first step is a jump from straight hairs)

    def get_state(self) -> FSIState:
        """A copy of the current state (``fsi_state.FSIState``)."""
        p = self.problem
        prev_rel, prev_ang = (None, None) if self._prev is None else (self._prev[0].copy(), self._prev[1].copy())
        p2_rel, p2_ang = (None, None) if self._prev2 is None else (self._prev2[0].copy(), self._prev2[1].copy())
        return FSIState(params=p.params, Fm=p.Fm, t=self.t, pos=self.pos.copy(), theta=self.theta.copy(),
                        prev_rel=prev_rel, prev_ang=prev_ang, prev_dt=self._prev_dt, nsince=self._nsince,
                        Fm_bottom=p.Fm_bottom, prev2_rel=p2_rel, prev2_ang=p2_ang, prev2_dt=self._prev2_dt)

    def set_state(self, state: FSIState):
        """Continue from ``state`` (copied in; ``FlexibleFSI.set_state``)."""
        p = self.problem
        if not isinstance(state, FSIState):
            raise ValueError(f"state must be an FSIState, got {type(state).__name__}")
        if state.params != p.params:
            raise ValueError(
                f"state is for {state.params}, this solver is for {p.params}; change H with with_height()"
            )
        nh = p.params.n_per_hair
        shape = (p.topo.hair_nodes.shape[0], 2, nh)
        if state.pos.shape != self.pos.shape or state.theta.shape != (p.n_hn,):
            raise ValueError(f"state arrays have shapes {state.pos.shape}, {state.theta.shape}; expected {self.pos.shape}, {(p.n_hn,)}")
        if (state.prev_rel is None) != (state.prev_ang is None):
            raise ValueError("state.prev_rel and state.prev_ang must both be set or both be None")
        if state.prev_rel is not None and (state.prev_rel.shape != shape + (2,) or state.prev_ang.shape != shape):
            raise ValueError("state.prev_rel / prev_ang have the wrong shape")
        # (the shape two steps back is absent from states pickled before it was kept: then None)
        p2_rel, p2_ang, p2_dt = (getattr(state, k, None) for k in ("prev2_rel", "prev2_ang", "prev2_dt"))
        if (p2_rel is None) != (p2_ang is None) or (p2_rel is None) != (p2_dt is None):
            raise ValueError("state.prev2_rel, prev2_ang and prev2_dt must all be set or all be None")
        if p2_rel is not None and (p2_rel.shape != shape + (2,) or p2_ang.shape != shape):
            raise ValueError("state.prev2_rel / prev2_ang have the wrong shape")
        arrays = [state.pos, state.theta] + ([] if state.prev_rel is None else [state.prev_rel, state.prev_ang])
        arrays += [] if p2_rel is None else [p2_rel, p2_ang]
        if (not all(np.all(np.isfinite(a)) for a in arrays) or not (math.isfinite(state.t) and state.prev_dt > 0)
                or not (p2_dt is None or p2_dt > 0)):
            raise ValueError("state holds non-finite numbers")
        Fm_bottom = getattr(state, "Fm_bottom", None)  # (absent from states pickled before per-row Fm)
        if (state.Fm, Fm_bottom) != (p.Fm, p.Fm_bottom):
            p.set_rigidity(check_number("Fm", state.Fm, FM_MIN, FM_MAX), Fm_bottom)
        self.t = float(state.t)
        self.pos = np.array(state.pos, dtype=float)
        self.theta = np.array(state.theta, dtype=float)
        self._prev = None if state.prev_rel is None else (np.array(state.prev_rel, dtype=float), np.array(state.prev_ang, dtype=float))
        self._prev_dt = float(state.prev_dt)
        self._prev2 = None if p2_rel is None else (np.array(p2_rel, dtype=float), np.array(p2_ang, dtype=float))
        self._prev2_dt = None if p2_dt is None else float(p2_dt)
        self._nsince = int(state.nsince)

    def root_relative(self, pos, theta, t):
        """Hair nodes in their root's frame: (rel (n_hairs, 2, nh, 2) [λ],
        angle relative to the root tangent (n_hairs, 2, nh) [rad]).  The
        current state's is asked for three times a step (predictor, velocity,
        history): it is kept for the arrays it was computed from (held, so
        their ids cannot be reused; the stepper replaces self.pos and
        self.theta, never writes into them)."""
        memo = self._rel_memo
        if memo is not None and memo[0] is pos and memo[1] is theta and memo[2] == t:
            return memo[3]
        # ``fsi_state.root_relative``, with the root frames the problem keeps for t
        r, _, th, _ = self.problem.prescribed(t)[1]
        hn = self.problem.topo.hair_nodes[:, :, 1:]
        d = pos[hn] - r[:, None, None, :]
        c, s = np.cos(th)[:, None, None], np.sin(th)[:, None, None]
        rel = np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)
        out = (rel, theta.reshape(hn.shape) - th[:, None, None])
        if pos is self.pos and theta is self.theta:
            self._rel_memo = (pos, theta, t, out)
        return out

    # -- the predictor ---------------------------------------------------------
    def admissible_prediction(self, pos_pred) -> bool:
        """A predicted configuration is used only if the straight path to it
        from the current one meets no contact and it keeps every contact gap
        above PREDICTOR_MIN_GAP δ (the fluid geometry is built there)."""
        c = self.problem.contact
        if c.first_contact(self.pos, pos_pred - self.pos) <= 1.0:
            return False
        return c.gap_at_least(pos_pred, PREDICTOR_MIN_GAP * c.delta)

    def predict(self, t_new, extrapolate=True, start=False):
        """Predicted configuration at t_new: the flagellum exactly (it is
        prescribed); each hair's shape in its root's frame extrapolated
        linearly from the last two steps (a rigid carry on the first step),
        then placed on the root frame at t_new.  Exact for rigid hairs;
        O(Δt²) in the hair's own deformation otherwise.  This is the fluid
        geometry of the step.

        With ``start``, returns also the Newton iteration's starting guess
        (None where it would equal the prediction): the shape extrapolated
        quadratically from the last three steps (Lagrange in time, variable
        steps), O(Δt³), once three shapes after the start are known and the
        steps' ratios are at most BDF2_MAX_RATIO.  It is only where Newton
        starts: the step's equations, hence its answer to ``newton_tol``, do
        not depend on it (its first update was 4–10 times smaller than from
        the linear prediction on the environments' swimmer)."""
        topo = self.problem.topo
        pos_new = np.array(self.pos)
        (flag_new, _), (r1, _, th1, _) = self.problem.prescribed(t_new)
        pos_new[topo.flag_nodes] = flag_new[topo.flag_nodes]
        rel, ang = self.root_relative(self.pos, self.theta, self.t)
        rel_q = None
        if extrapolate and self._prev is not None and self.extrapolate and self._nsince >= 2:
            rel_p, ang_p = self._prev
            h, h1 = t_new - self.t, self._prev_dt
            if start and self._prev2 is not None and self._nsince >= 3:
                h2 = self._prev2_dt
                if h <= BDF2_MAX_RATIO * h1 and h1 <= BDF2_MAX_RATIO * h2:
                    # Lagrange weights of the shapes at −h1 − h2, −h1, 0, evaluated at h
                    l0 = h * (h + h1) / (h2 * (h1 + h2))
                    l1 = -h * (h + h1 + h2) / (h1 * h2)
                    l2 = 1.0 - l0 - l1
                    rel_q = (l2 * rel + l1 * rel_p + l0 * self._prev2[0], l2 * ang + l1 * ang_p + l0 * self._prev2[1])
            w = h / h1
            rel, ang = rel + w * (rel - rel_p), ang + w * (ang - ang_p)
        hn = topo.hair_nodes[:, :, 1:]
        c, s = np.cos(th1)[:, None, None], np.sin(th1)[:, None, None]

        def place(rel, ang):
            out = np.array(pos_new)
            out[hn, 0] = r1[:, None, None, 0] + c * rel[..., 0] - s * rel[..., 1]
            out[hn, 1] = r1[:, None, None, 1] + s * rel[..., 0] + c * rel[..., 1]
            return out, (ang + th1[:, None, None]).reshape(-1)

        pred = place(rel, ang)
        if not start:
            return pred
        return pred, (None if rel_q is None else place(*rel_q))

    # -- BDF2 ------------------------------------------------------------------
    def bdf2_ratio(self, dt):
        """ω = Δt/Δt_prev if this step may use BDF2 (the previous step is a
        genuine one: from the second step after straight hairs or a restored
        state without history on, and ω ≤ BDF2_MAX_RATIO), else None."""
        if (self.integrator != "bdf2" or self._prev is None or self._nsince < 2
                or not dt <= BDF2_MAX_RATIO * self._prev_dt):
            return None
        return dt / self._prev_dt

    def velocity_operator(self, t_new, dt, pos0):
        """The no-slip velocity of the step as an affine function of the
        hair-node increments Δx = x_{n+1} − x_n (``fsi`` module docstring,
        "Time step"): u = u0 + P_h B Δx.  Returns (u0 (2N,) [λ/T], B (a
        ``NodeRate``: 2×2 blocks per hair node [1/T]), scheme).

        Root-frame schemes ("bdf2", "euler"): the flagellum moves with its
        prescribed velocity (exact); a hair node x = r + Q(θ_r) ρ (root
        position r, root tangent angle θ_r, root-frame shape ρ) moves with
        u = ṙ + Ω S (x − r) + Q ρ̇, Ω = dθ_r/dt, S the 90° rotation, and only
        the shape rate ρ̇ is differenced: BDF2 ρ̇ ≈ [c (ρ_{n+1} − ρ_n) −
        ω²/(1+ω) (ρ_n − ρ_{n−1})]/Δt with c = (1+2ω)/(1+ω), ω = Δt/Δt_prev
        (variable-step BDF2), or backward Euler (ρ_{n+1} − ρ_n)/Δt.  Rigid
        hairs (ρ̇ = 0) then move exactly as in ``RigidBEM``.
        "euler-absolute": backward Euler on every node's body-frame
        position, u = (X_{n+1} − X_n)/Δt (paper Eq. (A13), U = A Δd/Δt)."""
        p = self.problem
        topo = p.topo
        nf = topo.n_flag
        if self.integrator == "euler-absolute":
            u0 = ((pos0 - self.pos) / dt).ravel()
            u0[p.hpos_idx] = 0.0
            return u0, NodeRate(1.0 / dt, np.zeros(p.n_hn)), "euler"
        w = self.bdf2_ratio(dt)
        c = 1.0 if w is None else (1.0 + 2.0 * w) / (1.0 + w)
        (_, vel), (r1, rdot, th1, om) = p.prescribed(t_new)
        u = np.zeros((topo.n_nodes, 2))
        u[topo.flag_nodes] = vel[topo.flag_nodes]
        hn = topo.hair_nodes[:, :, 1:]  # (n_hairs, 2, nh)
        rel_n, _ = self.root_relative(self.pos, self.theta, self.t)  # ρ_n
        # u at Δx = 0: ṙ + Ω S (x_n − r_{n+1}) + Q (c ρ_{n+1} + drho)/Δt with Q ρ_{n+1} = x_{n+1} − r and
        # drho = −c ρ_n − ω²/(1 + ω) (ρ_n − ρ_{n−1}) the terms of ρ̇ Δt not proportional to ρ_{n+1};
        # B: per hair node (c/Δt) I + Ω S, S = [[0, −1], [1, 0]] (compiled: ``_fsi_numba.hair_velocity``)
        Omn = np.empty(p.n_hn)
        hair_velocity(self.pos, hn, r1, rdot, np.cos(th1), np.sin(th1), om, rel_n,
                      rel_n if w is None else self._prev[0], 0.0 if w is None else w * w / (1.0 + w), c, dt, u, Omn, nf)
        B = NodeRate(c / dt, Omn)
        return u.ravel(), B, ("euler" if w is None else "bdf2")

    # -- time grid ---------------------------------------------------------------
    def grid_index(self, t: float) -> int:
        """Index k of the last grid point t_k <= t (within GRID_TOL)."""
        return int(math.floor(t * self.steps_per_cycle + self.GRID_TOL))

    def snap(self, t: float) -> float:
        """t, or the grid point k/S it lies within GRID_TOL Δt of."""
        k = round(t * self.steps_per_cycle)
        return k / self.steps_per_cycle if abs(t * self.steps_per_cycle - k) < self.GRID_TOL else float(t)

    def next_time(self, t_end: float | None = None) -> float:
        """The end of the next step from self.t: the next grid point, or
        t_end if that comes first (or within GRID_TOL Δt after it)."""
        t_next = (self.grid_index(self.t) + 1) / self.steps_per_cycle
        if t_end is not None and t_next >= t_end - self.GRID_TOL * self.dt:
            return t_end
        return t_next

    # -- stepping ------------------------------------------------------------------
    @contextlib.contextmanager
    def blas_scope(self):
        """The dense solves on one BLAS thread (``bem.blas_threads``) for a
        run of steps: the limit is set once for the run instead of once per
        step (threadpoolctl, ~10 µs a use)."""
        if self._blas_held:
            yield
            return
        with blas_threads(2 * self.problem.topo.n_nodes + self.problem.ndof):
            self._blas_held = True
            try:
                yield
            finally:
                self._blas_held = False

    def step(self, t_new: float | None = None) -> StepResult:
        """Advance by one time step to the next grid point, or to ``t_new``
        [T] (``FlexibleFSI.step``); a failed step leaves the state as it
        was."""
        t_new = self.next_time() if t_new is None else float(t_new)
        if not (math.isfinite(t_new) and t_new > self.t):
            raise ValueError(f"step: t_new={t_new!r} must be finite and after t={self.t!r}")
        t_start = self.t
        saved = self.get_state()
        try:
            if self._blas_held:  # inside advance / run_beat, which limit the threads once
                r = self.step_adaptive(t_new, 0)
            else:
                with blas_threads(2 * self.problem.topo.n_nodes + self.problem.ndof):
                    r = self.step_adaptive(t_new, 0)
        except Exception:
            self.set_state(saved)  # a failed step leaves the state where it was
            raise
        r.dt = t_new - t_start
        return r

    def advance(self, span: float, *, keep_snapshots: bool = False) -> AdvanceResult:
        """Advance the current state by ``span`` [T] of beat time on the
        time grid (``FlexibleFSI.advance``)."""
        span = check_number("span", span, 0.0, 1e7)
        t_end = self.snap(self.t + span)
        rec, snaps = [], []
        with self.blas_scope():
            while self.t < t_end - self.GRID_TOL * self.dt:
                r = self.step(self.next_time(t_end))
                rec.append((r.t, r.dt, r.U, r.V, r.Omega, r.power, r.newton_iterations))
                if keep_snapshots:
                    snaps.append(self.pos.copy())
        self.t = t_end if rec else self.t
        a = np.array(rec, dtype=float).reshape(-1, 7)
        return AdvanceResult(
            t=a[:, 0], dt=a[:, 1], U_t=a[:, 2], V_t=a[:, 3], Omega_t=a[:, 4], power_t=a[:, 5],
            newton_iterations=a[:, 6].astype(int),
            snapshots=np.array(snaps) if keep_snapshots else None,
        )

    def step_adaptive(self, t_new, depth):
        """The step to t_new, or two half steps (recursively, up to
        ``max_substep_depth`` halvings; CONTACT_EXTRA_DEPTH more when only
        the predictor meets contact)."""
        try:
            return self.take_step(t_new)
        except PredictorContact as exc:
            if depth >= self.max_substep_depth + CONTACT_EXTRA_DEPTH:
                raise NearContactError(f"{exc} (after {depth} step halvings)") from exc
        except ConvergenceError as exc:
            if depth >= self.max_substep_depth:
                self.check_drag(exc)  # past the halvings: a DiscreteDragError where the mesh is the cause
                raise
        self.nsubsteps += 1
        t_mid = self.t + 0.5 * (t_new - self.t)
        r1 = self.step_adaptive(t_mid, depth + 1)
        r2 = self.step_adaptive(t_new, depth + 1)
        r2.newton_iterations += r1.newton_iterations
        return r2

    def check_drag(self, exc):
        """After a step failed past its halvings with ``exc``: the
        positivity of the discrete drag (``fsi_drag``) at the fluid
        geometry of the last Newton solve tried.  Not positive: raises a
        ``DiscreteDragError`` (from ``exc``); positive: returns (the
        failure is Newton's, ``exc`` goes on)."""
        if self._last_geometry is None:
            return
        t, pos_geo = self._last_geometry
        try:
            d = drag_positivity(self.problem, pos_geo, t)
        except (NearContactError, SolverError, np.linalg.LinAlgError, ValueError):
            return  # no verdict on this geometry: ``exc`` goes on unmasked
        if not d.positive:
            why = str(exc).split(" (")[0].replace(f" at t={t:.6g} T", "")
            raise drag_error(self.problem, t, why, d) from exc

    def take_step(self, t_new) -> StepResult:
        """One step to t_new: prediction, Newton solve (repeated on the
        converged geometry with ``fluid_geometry="implicit"``), the checks
        of the result, and the history update."""
        p = self.problem
        dt = t_new - self.t
        if self.quadratic_start and self.fluid_geometry == "predictor":
            (pos_pred, theta_pred), start = self.predict(t_new, start=True)
        else:
            (pos_pred, theta_pred), start = self.predict(t_new), None
        if p.contact is not None and not self.admissible_prediction(pos_pred):
            # the predicted shape cannot be reached without contact, or comes
            # closer than PREDICTOR_MIN_GAP δ: carry the last shape rigidly on
            # the root frames instead, or halve the step
            self.ncontact_refused += 1
            pos_pred, theta_pred = self.predict(t_new, extrapolate=False)
            start = None
            if not self.admissible_prediction(pos_pred):
                raise PredictorContact(
                    f"FSI step to t={t_new:.6g} T: the predicted configuration passes through contact",
                    t=t_new, Fm=p.Fm, params=p.params)
        pos_geo = pos_pred
        self._last_geometry = (t_new, pos_geo)  # (for ``check_drag`` after a failure)
        pos, theta = pos_pred, theta_pred
        if start is not None and (p.contact is None
                                  or p.contact.first_contact(pos_pred, start[0] - pos_pred) > 1.0):
            # Newton starts from the quadratic extrapolation (reached from the
            # admissible prediction without contact); the geometry stays
            pos, theta = start
            self.nquadratic_start += 1
        its_total = 0
        outer = 1 if self.fluid_geometry == "predictor" else self.implicit_max_iter
        for k_outer in range(outer):
            pos, theta, trac, xi, its, R, Mb, u_lab, scheme = self.solve_step(t_new, dt, pos_geo, pos, theta)
            its_total += its
            if self.fluid_geometry == "predictor":
                break
            change = np.abs(pos - pos_geo).max() / p.params.H
            pos_geo = pos
            self._last_geometry = (t_new, pos_geo)
            if change < 1e3 * self.newton.tol:
                break
        else:
            raise ConvergenceError(
                f"implicit fluid geometry did not settle in {outer} rebuilds at t={t_new:.6g} T "
                f"(last change {change:.3g} H)",
                t=t_new,
                change=change,
                Fm=p.Fm,
                params=p.params,
            )
        hit = p.find_crossing(pos)
        if hit is not None:
            raise NearContactError(
                f"FSI step to t={t_new:.6g} T: hair element {hit[0]} crosses element {hit[1]} "
                f"(Fm={p.Fm}, {p.params}); the deformed mastigonemes passed through each other "
                "or the flagellum within one step: reduce the time step or Fm"
            )
        # Dissipated power P = ∫ f·u ds = tᵀ (M ⊗ I) u_lab.  Consistent by
        # construction: the tractions solve G t = u_lab on the fluid geometry
        # of the step (G, M, R all at pos_geo), with u_lab the step's own
        # velocities (``velocity_operator`` at the solved Δx, plus R ξ), so
        # P = u_labᵀ G⁻ᵀ M u_lab is the discrete dissipation of that
        # geometry, which Stokes flow makes > 0.  (The beams receive the
        # same tractions through the Hermite load L t, which integrates them
        # against the beam's own displacement field instead of the linear
        # one, so the beams' work differs from P at O(l²) of the hair
        # elements; P is the fluid's.)
        power = float(trac @ p.mkron(Mb, u_lab))
        if not power > 0.0:
            raise drag_error(p, t_new, f"the dissipated power of the step is {power:.3g}",
                             drag_positivity(p, pos_geo, t_new), power=power)
        if p.contact is not None:
            self._gap_pos, self._gap = pos, None
        self._prev2, self._prev2_dt = (self._prev, self._prev_dt) if self._prev is not None else (None, None)
        self._prev = self.root_relative(self.pos, self.theta, self.t)
        self._prev_dt = dt
        self._nsince += 1
        self.pos, self.theta, self.t = pos, theta, t_new
        self.nsteps += 1
        self.nbdf2 += scheme == "bdf2"
        U = float(xi[0]) if xi.size > 0 else 0.0
        V = float(xi[1]) if xi.size > 1 else 0.0
        Om = float(xi[2]) if xi.size > 2 else 0.0
        return StepResult(t=t_new, U=U, V=V, Omega=Om, power=power, newton_iterations=its_total, traction=trac.reshape(-1, 2), pos=pos)

    def solve_step(self, t_new, dt, pos_geo, pos0, theta0):
        """Newton solve of the step to t_new = t + dt with the fluid geometry
        frozen at pos_geo, from pos0, theta0.  Returns (pos, theta, traction
        (2N,), ξ, iterations, rigid modes R, mass matrix M at pos_geo, lab
        velocity u (2N,), scheme).  (Increments Δx_h = x_h − x_h^n rather
        than positions keep the fluid force free of the cancellation
        L G⁻¹ (B x_h − B x_h^n).)"""
        u0, Bv, scheme = self.velocity_operator(t_new, dt, pos0)
        sys = self.problem.step_system(t_new, pos_geo, self.pos, pos0, u0, Bv)
        dxh, theta, xi, trac, pos, its = self.newton.solve(sys, pos0, theta0)
        return pos, theta, trac, xi, its, sys.R, sys.Mb, sys.velocity(dxh, xi), scheme

    # -- beats -----------------------------------------------------------------------
    def tip_displacement(self) -> np.ndarray:
        """(n_hairs·2, 2) displacement [λ] of each hair tip from where the
        rigid hair's tip would be now, in the root's frame (components along
        the local flagellum tangent and normal), ordered (hair, side)."""
        p = self.problem
        (rig, _), (_, _, th, _) = p.prescribed(self.t)  # (``geometry.body_state``, ``geometry.root_frames``)
        d = self.pos[p.tips] - rig[p.tips]
        th = np.repeat(th, 2)
        c, s = np.cos(th), np.sin(th)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def run_beat(self, keep_snapshots: bool = False) -> BeatRecord:
        """Advance one whole beat of ``steps_per_cycle`` grid steps from the
        current state (which must sit on a grid point) and return its
        ``periodic.BeatRecord``: per-step U, V, Ω, power (values at the end
        of each step), Newton iterations and the hair-tip statistics."""
        p = self.problem
        S = self.steps_per_cycle
        t_end = self.snap(self.t + 1.0)
        rec = np.zeros((4, S))
        its = np.zeros(S, dtype=int)
        snaps = np.zeros((S,) + self.pos.shape) if keep_snapshots else None
        defl = 0.0
        strain = 0.0
        dsum = np.zeros((p.tips.size, 2))
        with self.blas_scope():
            for k in range(S):
                r = self.step(t_end if k == S - 1 else None)
                strain = max(strain, p.axial_strain(self.pos, self.theta, self.t))
                rec[:, k] = (r.U, r.V, r.Omega, r.power)
                its[k] = r.newton_iterations
                if keep_snapshots:
                    snaps[k] = self.pos
                dtip = self.tip_displacement()
                dsum += dtip
                defl = max(defl, float(np.hypot(*dtip.T).max()))
        return BeatRecord(U_t=rec[0], V_t=rec[1], Omega_t=rec[2], power_t=rec[3], newton_iterations=its,
                          tip_deflection_max=defl, tip_deflection_mean=float(np.hypot(*(dsum / S).T).max()),
                          snapshots=snaps, axial_strain_max=strain)
