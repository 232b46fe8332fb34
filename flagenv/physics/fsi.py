"""Flexible mastigonemes: Euler–Bernoulli beams coupled implicitly to the
Stokeslet fluid (paper Appendix, Eqs. (A1)–(A14)).

Units: lengths [λ], times [T], μ = 1; velocities [λ/T], tractions (force per
length on the fluid) [μλ/T / λ], bending rigidity EI per unit depth [μλ³/T].

Model
-----
The flagellum's shape is prescribed in the body frame (``geometry.body_state``)
and the body frame moves with the rigid velocity ξ (paper mode: ξ = U; free
mode: ξ = (U, V, Ω), or (U, V) in the periodic domain) exactly as in
``RigidBEM``.  Each mastigoneme (each side of each hair pair) is a chain of
``params.n_per_hair`` corotational Euler–Bernoulli elements
(``flagenv.physics.beam``), clamped at its root: the root node is the
flagellum node, and the clamp angle is the local tangent angle θ + 90° (upper
hair) or θ − 90° (lower hair).  Hairs are straight when unloaded.

Rigidity.  From the flexibility number (paper, "Dimensional analysis")

    Fm = 12 μ k A ω H³ / (E h³) = μ k A ω H³ / EI     ⇒   EI = k A ω H³ / Fm

with k = 2π/λ, ω = 2π/T and μ = 1.  The axial rigidity needs a thickness:
EA = E h = 12 EI / h² with h = ``thickness_ratio`` · H.  Default h/H = 0.1:
EA H²/EI = 12/0.1² = 1200, and Newton converges in ~4 iterations; thinner
hairs (0.02, EA H²/EI = 3·10⁴) give the same U to ~1e-3 but stiffer,
slower Newton solves (the axial stiffness makes the Newton model of a large
rotation poor).  At fixed h/H a floppier hair is a softer material, E ∝ 1/Fm,
so EA falls with Fm too, and the hairs stretch: measured at Fm = 100
(default mesh) the largest axial strain ε = P/EA was 10 % (at Fm = 10,
1.5 %).  Mastigonemes are meant to be inextensible, so EA has a floor,

    EA = max(12 EI / h², axial_floor · μ ω A H)        [μλ/T],

with axial_floor = 1000 by default: it acts from Fm ≈ 7.5 up (at H* = 1/8,
A* = 0.1) and keeps ε near 1 % from Fm = 10 to 1e3 (tensions reach
~0.8 μλ/T where the folded hairs touch, ten times μ ω A H).  A stiffer
floor (5000: ε ≈ 2e-3 at Fm = 100) made Newton fail in the first beat at
Fm = 1e3, where EA/EI then exceeds 10⁷ (the Newton model of a large
rotation is poor, see below); Fm ≤ 7.5 is unchanged (``axial_strain_max`` in the cycle result reports the largest strain).

Time step (monolithic, paper Eqs. (A11)–(A14), BDF2 in time).  From t_n to
t_{n+1} = t_n + Δt the unknowns are the hair dofs d = (x_i, y_i, θ_i) of every
non-root hair node at t_{n+1}, the nodal tractions t on the fluid at every
node, and ξ.  The equations are

    G t − R ξ = u_{n+1}                      no-slip at every node (A10, A13)
    F_int(d) + L t = 0                       beam equilibrium (A8, A11–A12)
    Rᵀ (M ⊗ I) t = 0                         zero net force (and torque)

where R holds the rigid modes and M = ∫N Nᵀ ds is the consistent matrix of
the linear traction interpolation, so Rᵀ(M ⊗ I)t is the exact net force of
the interpolated traction.

Velocity (``_velocity_operator``).  The flagellum's nodes move with their
prescribed velocity (exact, ``geometry.body_state``).  A hair node sits at
x = r + Q(θ_r) ρ on its root's frame (root position r, root tangent angle
θ_r: ``geometry.root_frames``; ρ its root-frame position), so

    u = ṙ + Ω S (x − r) + Q ρ̇ ,     Ω = dθ_r/dt,  S = [[0, −1], [1, 0]],

and only the shape rate ρ̇ is a difference quotient, by variable-step BDF2
(``integrator="bdf2"``, the default):

    ρ̇_{n+1} ≈ [c (ρ_{n+1} − ρ_n) − ω²/(1 + ω) (ρ_n − ρ_{n−1})] / Δt,
    c = (1 + 2ω)/(1 + ω),   ω = Δt/Δt_{n−1}

(constant steps: (3ρ_{n+1} − 4ρ_n + ρ_{n−1})/(2Δt)), with ρ_{n−1} the
previous shape the state carries (``FSIState.prev_rel``).  BDF2 is L-stable,
so the stiff relaxation modes of nearly rigid hairs (Fm → 0, relaxation
times ≪ Δt) are damped, not carried as step-to-step oscillation (the
trapezoidal / midpoint rule would carry them: its amplification → −1).  A
step falls back to backward Euler (c = 1, no history) when there is no
genuine previous step: the first step after ``reset`` (straight hairs; the
same rule as the predictor's), after restoring a state with
``nsince < 2``, or when Δt > BDF2_MAX_RATIO · Δt_{n−1} (after a very short
step that ends a fractional span); ``set_Fm`` and ``with_height`` keep the
history (the shape stays continuous).  Rigid hairs (ρ̇ = 0) move exactly
as in ``RigidBEM``, whatever Δt: the time discretisation acts only on the
hair's deformation.  ``integrator="euler"`` is backward Euler on ρ̇ in the
same frames; ``"euler-absolute"`` is the scheme before issue 10 §5,
backward Euler on every node's body-frame position,
u = (X_{n+1} − X_n)/Δt (also for the flagellum), which in the rigid limit
errs at O(Δt²) in the velocity amplitude and lags by Δt/2.  Measured Δt
errors: ``scripts/bench_fsi_speed.py``.

Load (``_chain_load``, issue 10 §7).  L maps the nodal tractions to the
work-equivalent load on every hair dof: on each hair element the linear
traction is integrated against the beam's own shape functions, linear
axially and cubic Hermite transversally (paper Eq. (A6);
``beam.element_load_matrix``), which gives nodal forces and end moments
(ql/2 and ±ql²/12 for a uniform load q).  The paper's A (M ⊗ I) (Eq. (A13))
loads only the translational dofs with the linear weights and no moments;
on the tip-graded hair mesh, whose longest element sits at the root, that
left a cantilever under uniform load too compliant by 7.3/4.2/1.9/1.1 % at
3/4/6/8 elements, against ~1e-10 with the consistent load
(``tests/physics/test_beam.py``).  ``fluid_load="linear"`` keeps the old
load.

Eliminating t = G⁻¹(u + Rξ), with u = u0 + P_h B Δx_h affine in the hair
increments Δx_h = x_h − x_h^n (B = c/Δt I + Ω S per node), gives the paper's
form (K_t + K_D) Δd = −F_int with the drag stiffness

    K_D = L G⁻¹ P_h B                        (paper Eq. (A13): A (M⊗I) G⁻¹ A/Δt)

plus the swimming unknowns and their force balance.  Each Newton iteration
solves this linearised system, but not in this form: forming K_D takes a
solve with G for every hair dof (2 n_hn + n_ξ + 1 right-hand sides), which
was the largest cost of a step.  ``_newton_matrix`` eliminates the beams
instead, δq = −K⁻¹(r_q + L δt), with K the beam tangent, block-diagonal per
hair side (a chain of 3 nh dofs; a contact pair joining two chains makes it
dense), and solves one (2N + n_ξ)-sized system for δt and δξ: the same
update, at about the cost of one LU of the fluid's size.  The tractions then
follow from the updates (the no-slip equation is linear), so G itself is
factorised only when a step's first update cannot be taken in full
(``_solve_step``, "Start").

Fluid geometry.  G, M and R depend on the configuration.  They are built
ONCE PER STEP, at a predicted configuration X*: the flagellum at t_{n+1}
(prescribed, so exact) and each hair's shape, written in its root's frame,
extrapolated linearly from t_{n-1} and t_n and placed on the root's frame at
t_{n+1}.  The paper evaluates K_D at the start-of-step configuration ("K_D^t",
Eq. (A13)); the predictor costs the same, is exact for rigid hairs (Fm → 0),
so the rigid limit reproduces ``RigidBEM`` on the same geometry, and for
flexible hairs leaves an O(Δt²) geometry error.  Its constant is not small:
measured at Fm = 1 (coarse mesh, backward Euler on absolute positions, before
issue 10 §5) the predictor's U differed from the fully implicit one by
9.0e-4, 2.2e-4, 5.3e-5 λ/T at 32, 64, 128 steps per cycle (order 2), while
the implicit scheme's own increments were 3.2e-4, 1.5e-4 (order 1); with
BDF2 both errors are second order.  (Carrying the last shape rigidly, ``extrapolate=False``, leaves O(Δt)
and at 32 steps per cycle lets floppy hairs (Fm = 2) fold over onto the
flagellum within ~10 cycles, which neither 64 steps nor the implicit geometry
do: a lag instability, not physics.)  Why not per Newton iteration: the G
assembly and the LU of the Newton matrix are the dominant cost, and with G
frozen the fluid part
of the residual is linear, so Newton with the consistent beam tangent is
exact.  ``fluid_geometry="implicit"`` instead rebuilds G at the converged
configuration and repeats the Newton solve until the configuration stops
changing (a fully implicit step, several times dearer).

Newton.  Each iteration solves the condensed system with the consistent
tangent (refactorised while the last update exceeded CHORD_MAX_UPDATE =
0.02 [H, rad], after a line search that cut the step, when an iteration on
the reused matrix shrank the update by less than CHORD_MAX_RATE = 0.2, or
when at its rate more than CHORD_MAX_MORE = 5 iterations would remain; else
the last factors are reused, a chord step).  In the common step the first
update (the fast start, at most 0.02) is followed by chord steps on its own
matrix: one LU of the (2N + n_ξ)² matrix per step instead of two on the
environments' swimmer, for 1–3 more residual evaluations; the answer moves
by ~1e-14 λ/T, within the Newton tolerance.  Interleaved against the
previous policy (refactorise after any update above 1e-3;
``scripts/bench_fsi_speed.py --chord-ab``, two runs, one core, 2026-12-15):
0.77–0.87 of the wall per beat on the environments' swimmer, 0.87–1.00 on
the reference scene (Fm = 0.1, 1, 10).  The iteration starts from the
hair shape extrapolated quadratically from the last three steps
(``quadratic_start``, default on; ``_predict``), not from the fluid
geometry's linear prediction: the first update is smaller and a step takes
4.3 / 4.0 / 3.0 iterations instead of 6.5 / 6.4 / 4.3 at Fm = 0.1 / 1 / 10
on the environments' swimmer (``bench_fsi_speed.py --against 2969b3e``),
with the same answer (the equations do not involve the start; U moved by
≤ 1.1e-13 λ/T).  The Newton matrix is factorised in place as its
transpose (a C-ordered array read in Fortran order), which saves LAPACK's
wrapper a copy.  Each update
then backtracks (halving, Armijo on the residual 2-norm with moments
divided by H) because the axial stiffness makes the Newton model of a large
rotation poor.  Converged when the largest update, or the next one
predicted from quadratic convergence (u_k³/u_{k-1}², after a full step; on
a reused matrix the remaining error u_k ρ/(1 − ρ), ρ = u_k/u_{k−1}), is
below ``newton_tol`` (resp. a tenth of it) (hair positions measured in H,
angles in rad) and the residual
is below ``newton_tol`` times the step's fluid force plus the round-off floor
of the internal forces (~16 eps (EA + EI/l0²)); an update at machine
precision (< 1e-13) with a relative residual below 1e-6 also counts
(round-off limited, met at Fm ≲ 1e-3).  A step that fails within
``newton_max_iter`` iterations is retried as two half steps, recursively up
to ``max_substep_depth`` times; failing that it raises ``ConvergenceError``
with the step, time, update and residual history.  Every solve is checked
for non-finite numbers (``SolverError``); ``NearContactError`` from the
quadrature passes through with the step's time added, and a step after which
a hair element properly crosses another element raises ``NearContactError``.

Contact.  Floppy hairs fold onto the flagellum and onto each other.  A
short-range barrier between non-neighbouring elements (``contact.py``: a
clamped log barrier within a gap δ = max(0.05 H, 0.4 flagellum elements), stiffness κ = k_c μωA/δ with
k_c = 100) enters the beam equilibrium as an internal force with its
(PSD-projected) tangent in the Newton matrix.  Newton's line search starts
short of the first contact along the update (a continuous collision test),
(pairs from a neighbour list with exact exclusion bounds,
``contact.py``), and a predicted configuration that passes through contact
is replaced by the
rigid carry of the last shape, or the step is halved (up to
``max_substep_depth`` + 4 times), so no iterate ever crosses.  Why δ is not
smaller: the linear-element collocation drag matrix M G⁻¹ loses positive
definiteness (negative dissipation) once a hair lies closer to another
element than a fraction of that element's length (measured at the default
mesh: a tip at 0.07 flagellum elements is still positive, at 0.04 not; a
hair folded flat at 0.6 elements is not), and the barrier keeps the gap
near 0.4 δ ≈ 0.16 flagellum elements at H* = 1/8.

State and time.  The solver carries one state (``fsi_state.FSIState``:
hair dofs, time, the predictor's previous shape, Fm, the swimmer and so H),
which ``get_state`` copies out and ``set_state`` restores exactly (the same
trajectory after a restore, bit for bit).  ``advance(span)`` moves it by any
span of beat time on the global grid t_k = k/steps_per_cycle [T] (a span
ending between grid points ends with a shortened step); ``set_Fm`` changes
the rigidity from the next step on, acting on the current shape;
``with_height`` gives a solver at another H with the state rescaled along
each hair's length (``fsi_state.rescale_height``).  A step that fails leaves
the state as it was.

Cycles.  ``cycle()`` returns the periodic gait.  By default
(``cycle_method="periodic"``) it solves for the fixed point of the one-beat
map Φ (hair state at the start of a beat → one beat later) by Anderson
acceleration (``flagenv.physics.periodic``), from straight hairs at t = 0:
converged when the hair state after a beat equals the one before to
``state_tol`` (positions in H, angles in rad), within ``max_cycles`` beats;
it reports the beats used, the final state residual and the estimated
leading eigenvalue of Φ (the slowest decay rate per beat).  Anderson finds
fixed points whether or not Φ contracts there; where it lands on one with
|λ| > 1 (a gait marching would leave, seen at Fm = 100) or does not
converge, ``periodic_fallback`` (default on) marches with the same state
criterion, on from the kicked gait or from straight hairs, and the result
says so (``fallback`` and the Anderson solve's U, beats, residual, |λ|).
``cycle_method="march"`` marches beat after beat until the cycle-averaged U
changes by at most max(cycle_rtol·|U|, cycle_atol) between successive beats
(at least ``min_cycles``), the rule of issue 3, which a slow drift of the
hair state passes.  Not converging raises ``ConvergenceError`` unless
``strict=False``, which returns the result with ``converged=False``.  The
cycle average is the mean over the beat's steps of the values at t_{n+1}.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .beam import assemble_force as beam_assemble_force
from .beam import assemble_tangent as beam_assemble_tangent
from .beam import LOADS, element_load_matrix, element_state
from ._assembly_numba import first_pair_crossing_numba
from ._beam_numba import element_state_compiled
from .bem import CycleResult, RigidBEM, blas_threads, lu_solve_factors, rigid_modes
from .contact import STIFFNESS, ContactModel
from .errors import ConvergenceError, NearContactError, SolverError
from .fsi_state import FSIState, rescale_height, root_relative
from .periodic import (BeatMap, BeatRecord, FixedPointResult, anderson_fixed_point, march_fixed_point,
                       state_from_vector, state_vector)
from .geometry import K_WAVE, OMEGA, MassOperator, Topology, body_state, root_frames
from .kernels import make_kernel
from .params import SwimmerParams

FM_MIN, FM_MAX = 1e-8, 1e6
_EPS = float(np.finfo(float).eps)
ROUNDOFF_UPDATE = 1e-13  # a Newton update this small (in H / rad) is round-off
ROUNDOFF_RESIDUAL = 1e-6  # ... and then a relative residual below this is accepted
NEWTON_MAX_HALVINGS = 8  # line-search step halvings per Newton iteration
FLUID_GEOMETRIES = ("predictor", "implicit")
INTEGRATORS = ("bdf2", "euler", "euler-absolute")
BDF2_MAX_RATIO = 10.0  # a step longer than this times the previous one is taken by backward Euler
CHORD_MAX_UPDATE = 0.02  # [H, rad] after an update larger than this the Newton matrix is refactorised
CHORD_MAX_RATE = 0.2  # a Newton iteration on a reused matrix must shrink the update by this factor
CHORD_MAX_MORE = 5  # ... and reach convergence within this many more iterations at its rate
FAST_START_MAX_UPDATE = 0.02  # [H, rad] a step's first Newton update up to this is taken in full ...
FAST_START_MAX_RESIDUAL = 0.5  # ... if it leaves a residual (merit) below this fraction of the fluid load's
CYCLE_METHODS = ("periodic", "march")
FALLBACK_KICK = 1e-4  # [H, rad] the kick off an unstable periodic gait before marching on from it
# FSI time steps per beat by default: BDF2 at 64 is within 5.0e-5 λ/T of 256 at the envs' swimmer, Fm = 1
# (2.1e-4 at 32; README, "time step"); the envs, the tables and the benchmarks all default to it
STEPS_PER_CYCLE = 64


CONTACT_EXTRA_DEPTH = 4  # further step halvings allowed when only the predictor meets contact
PREDICTOR_MIN_GAP = 0.05  # [δ] a predicted fluid geometry may not bring a contact pair closer


class _PredictorContact(ConvergenceError):
    """The predicted configuration of a step passes through contact (the
    step is halved)."""


def bending_rigidity(params: SwimmerParams, Fm: float) -> float:
    """EI per unit depth [μλ³/T] from the flexibility number:
    Fm = 12 μ k A ω H³ / (E h³) = μ k A ω H³ / EI (μ = 1)."""
    return K_WAVE * params.A * OMEGA * params.H**3 / Fm


@dataclass
class FSICycleResult(CycleResult):
    """``CycleResult`` of the flexible solver, plus its convergence record.

    Fm: flexibility number (of the upper row when ``Fm_bottom`` is set, the
    lower row's); cycles: beat cycles run; converged: whether the
    cycle-to-cycle change met its tolerance; cycle_change: the final
    |ΔU| [λ/T]; U_cycles: cycle-averaged U of every cycle [λ/T];
    newton_iterations_max / newton_iterations_mean: per step, over all steps;
    steps_per_cycle; dt [T]; EI [μλ³/T], EA [μλ/T] (of the upper row);
    tip_deflection_max:
    the largest distance [λ] of a hair tip from where a rigid hair's tip would
    be, over the last cycle (0 for rigid hairs); tip_deflection_mean: the
    largest magnitude [λ] of a tip's cycle-mean displacement in its root's
    frame (the persistent "deformed configuration" of paper Fig. 6b, as
    opposed to the oscillation about it); snapshots: node positions
    (steps_per_cycle, N, 2) [λ] over the last cycle if ``keep_snapshots``;
    state: the hair state at the start of the reported beat (t = 0, an
    ``FSIState``: the periodic state when converged); state_residual:
    ‖Φ(x) − x‖_∞ of that beat [H, rad]; leading_eigenvalue: the estimated
    modulus of the beat map's leading eigenvalue; method: "periodic" or
    "march".  ``counters`` holds these too (beats, state_residual,
    leading_eigenvalue, settling_beats = −1/ln ρ, and gait_unstable: a
    periodic solve that converged where |λ| > 1, a gait marching would leave,
    which also warns; set only with ``periodic_fallback=False``), so the CLI's
    JSON reports them.  Where the periodic fallback marched, ``counters``
    (and the JSON) also hold ``fallback`` (why) and the abandoned Anderson
    solve's ``periodic_U``, ``periodic_beats``, ``periodic_residual`` and
    ``periodic_eigenvalue``; ``cycles`` / ``beats`` count both.
    """

    Fm: float = float("nan")
    Fm_bottom: float | None = None
    cycles: int = 0
    converged: bool = False
    cycle_change: float = float("nan")
    U_cycles: np.ndarray = field(default_factory=lambda: np.zeros(0))
    newton_iterations_max: int = 0
    newton_iterations_mean: float = 0.0
    steps_per_cycle: int = 0
    dt: float = float("nan")
    EI: float = float("nan")
    EA: float = float("nan")
    tip_deflection_max: float = 0.0
    tip_deflection_mean: float = 0.0
    snapshots: np.ndarray | None = None
    axial_strain_max: float = 0.0
    state: FSIState | None = None
    state_residual: float = float("nan")
    leading_eigenvalue: float = float("nan")
    method: str = ""

    def as_dict(self) -> dict:
        return {
            "U": self.U,
            "V": self.V,
            "Omega": self.Omega,
            "power": self.power,
            "Fm": self.Fm,
            **({} if self.Fm_bottom is None else {"Fm_bottom": self.Fm_bottom}),
            "cycles": self.cycles,
            "converged": self.converged,
            "cycle_change": self.cycle_change,
            "newton_iterations_max": self.newton_iterations_max,
            "steps_per_cycle": self.steps_per_cycle,
            "wall_time_s": self.wall_time_s,
            "state_residual": self.state_residual,
            "leading_eigenvalue": self.leading_eigenvalue,
            "gait_unstable": bool(self.counters.get("gait_unstable", False)),
            "method": self.method,
            **({} if not self.counters.get("fallback") else {
                "fallback": self.counters["fallback"],
                **{k: self.counters[k] for k in ("periodic_U", "periodic_beats", "periodic_residual",
                                                 "periodic_eigenvalue") if k in self.counters}}),
        }


@dataclass
class _NodeRate:
    """The hair-velocity operator B of a step (``_velocity_operator``): per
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


def _check_number(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) or v < lo or v > hi:
        raise ValueError(f"{name}={v!r} must be finite and in [{lo}, {hi}]")
    return v


def _check_int(name, v, lo, hi):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    if v < lo or v > hi:
        raise ValueError(f"{name}={v!r} must be in [{lo}, {hi}]")
    return int(v)


def _isolated_pair_topology(topo: Topology, j: int) -> Topology:
    """The node graph of mastigoneme pair j alone: node 0 is its root (a
    one-node "flagellum" carrying no element), then the upper and the lower
    hair's nodes."""
    nh = topo.hair_nodes.shape[2] - 1
    ids = np.zeros((1, 2, nh + 1), dtype=int)
    ids[0, 0, 1:] = np.arange(1, nh + 1)
    ids[0, 1, 1:] = np.arange(nh + 1, 2 * nh + 1)
    elems = np.concatenate([np.stack([ids[0, s, :-1], ids[0, s, 1:]], axis=1) for s in range(2)])
    return Topology(
        X=np.array([topo.hair_X[j]]),
        flag_nodes=np.array([0]),
        hair_roots=np.array([0]),
        hair_X=np.array([topo.hair_X[j]]),
        hair_nodes=ids,
        hair_s=topo.hair_s.copy(),
        elems=elems,
        elem_shift=np.zeros((elems.shape[0], 2)),
        period=None,
        n_nodes=2 * nh + 1,
    )


class FlexibleFSI:
    """Flagellum with flexible mastigonemes: implicit beam–Stokeslet FSI.

    Args:
        params: the swimmer (must have hairs: H > 0, Nm > 0).
        Fm: flexibility number, 12 μ k A ω H³/(E h³) (> 0; Fm → 0 is rigid,
            use ``RigidBEM`` for exactly rigid hairs), of both rows, or of
            the upper row (s > 0) when ``Fm_bottom`` is given.
        Fm_bottom: the lower row's flexibility number (issue 13: the two
            rows switched apart; default None, the same as Fm).  The rows
            keep one height H.
        steps_per_cycle: time steps per beat, Δt = T/steps_per_cycle.
        thickness_ratio: h/H, sets the axial rigidity EA = 12 EI/h².
        axial_floor: EA ≥ axial_floor · μ ω A H (inextensible hairs at
            large Fm; module docstring, "Rigidity").
        newton_tol, newton_max_iter: Newton tolerance and cap (per step).
        max_substep_depth: halvings of a step whose Newton solve fails.
        cycle_method: "periodic" (default: the fixed point of the beat map,
            Anderson-accelerated) or "march" (beats until U settles).
        state_tol: [H, rad] the state residual of a periodic gait.
        anderson_depth: the Anderson mixing depth m.
        max_cycles: the most beats ``cycle()`` runs (either method; the
            periodic fallback below may march as many again).  400: at
            Fm = 100 (H* = 1/8, Nm = 8, A* = 0.1) the periodic solve needs
            215 beats (ρ = 0.98) and marching 399.
        periodic_fallback: with ``cycle_method="periodic"``, march (with
            the same state criterion) when the Anderson solve lands on an
            unstable gait (|λ| > 1: march on from it, kicked by
            FALLBACK_KICK along its residual) or does not converge (march
            from straight hairs); default on.  Off: the unstable gait is
            returned with a warning and ``gait_unstable``.
        cycle_rtol, cycle_atol [λ/T], min_cycles: the march's
            cycle-to-cycle stopping rule for U.
        fluid_geometry: "predictor" (G once per step, default) or "implicit".
        strict: raise ``ConvergenceError`` if the cycles do not converge.
        isolate_hair: None (default), or the index j of one mastigoneme pair
            to simulate ALONE: the fluid sees only that pair's two hairs, whose
            root follows exactly the displacement and basal angle it has on
            the beating flagellum (``root_frames``), prescribed in the lab
            frame (no swimming unknowns).  This is the paper's control
            experiment (discussion of Fig. 6b): an isolated hair under the
            same basal oscillation barely deforms.
        extrapolate: predict each hair's shape (in its root frame) linearly
            from the last two steps (default) instead of carrying the last
            shape rigidly; see "Fluid geometry" above.
        quadratic_start: start each step's Newton iteration from the
            shape extrapolated quadratically from the last three steps
            (default; ``_predict``), not from the fluid geometry's linear
            prediction.  The step's answer is the same to ``newton_tol``;
            only the iterations differ.

        contact: the steric barrier between non-neighbouring elements
            (default on; ``contact.py``); contact_delta: its range δ [λ]
            (default max(0.05 H, 0.4/n_per_wavelength)); contact_stiffness: k_c (κ = k_c μωA/δ).
        integrator: "bdf2" (default), "euler" (backward Euler on the
            root-frame shape) or "euler-absolute" (the scheme before issue
            10 §5); module docstring, "Velocity".
        fluid_load: "hermite" (default: the load integrated against the
            beam's shape functions, moments included) or "linear" (the
            paper's A (M ⊗ I), no moments); module docstring, "Load".

    Counters (scipy-style): ``nassemble`` G assemblies, ``nlu`` LU
    factorisations (of G and of the Newton matrix), ``njacobian`` Newton-
    matrix LUs, ``nsteps`` steps, ``nbdf2`` of them by BDF2, ``nnewton``
    Newton iterations.
    """

    def __init__(
        self,
        params: SwimmerParams,
        Fm: float,
        steps_per_cycle: int = STEPS_PER_CYCLE,
        *,
        Fm_bottom: float | None = None,
        thickness_ratio: float = 0.1,
        axial_floor: float = 1000.0,
        newton_tol: float = 1e-9,
        newton_max_iter: int = 25,
        cycle_rtol: float = 1e-3,
        cycle_atol: float = 1e-5,
        min_cycles: int = 2,
        max_cycles: int = 400,
        fluid_geometry: str = "predictor",
        implicit_max_iter: int = 20,
        strict: bool = True,
        isolate_hair: int | None = None,
        extrapolate: bool = True,
        quadratic_start: bool = True,
        max_substep_depth: int = 3,
        cycle_method: str = "periodic",
        state_tol: float = 1e-7,
        anderson_depth: int = 4,
        periodic_fallback: bool = True,
        contact: bool = True,
        contact_delta: float | None = None,
        contact_stiffness: float = STIFFNESS,
        integrator: str = "bdf2",
        fluid_load: str = "hermite",
    ):
        if not isinstance(params, SwimmerParams):
            raise ValueError(f"params must be a SwimmerParams, got {type(params).__name__}")
        if not params.has_hairs:
            raise ValueError(
                f"FlexibleFSI needs mastigonemes (H > 0 and Nm > 0), got H={params.H}, Nm={params.Nm}; "
                "use RigidBEM for a smooth flagellum"
            )
        params.require_symmetric_rows("the FSI (flexible hairs)")
        if isinstance(Fm, (int, float, np.floating, np.integer)) and not isinstance(Fm, bool) and Fm == 0:
            raise ValueError("Fm=0 means rigid mastigonemes: use RigidBEM (the FSI needs 0 < Fm <= 1e6)")
        self.Fm = _check_number("Fm", Fm, FM_MIN, FM_MAX)
        self.Fm_bottom = self._row_Fm(Fm_bottom)
        self.steps_per_cycle = _check_int("steps_per_cycle", steps_per_cycle, 2, 100000)
        self.thickness_ratio = _check_number("thickness_ratio", thickness_ratio, 1e-4, 0.5)
        self.axial_floor = _check_number("axial_floor", axial_floor, 0.0, 1e9)
        self.newton_tol = _check_number("newton_tol", newton_tol, 1e-14, 1e-2)
        self.newton_max_iter = _check_int("newton_max_iter", newton_max_iter, 1, 1000)
        self.cycle_rtol = _check_number("cycle_rtol", cycle_rtol, 0.0, 1.0)
        self.cycle_atol = _check_number("cycle_atol", cycle_atol, 0.0, 1.0)
        if self.cycle_rtol == 0.0 and self.cycle_atol == 0.0:
            raise ValueError("cycle_rtol and cycle_atol cannot both be 0")
        self.min_cycles = _check_int("min_cycles", min_cycles, 1, 10000)
        self.max_cycles = _check_int("max_cycles", max_cycles, self.min_cycles, 10000)
        if fluid_geometry not in FLUID_GEOMETRIES:
            raise ValueError(f"fluid_geometry={fluid_geometry!r} is not one of {FLUID_GEOMETRIES}")
        self.fluid_geometry = fluid_geometry
        self.implicit_max_iter = _check_int("implicit_max_iter", implicit_max_iter, 1, 1000)
        self.strict = bool(strict)
        self.extrapolate = bool(extrapolate)
        self.quadratic_start = bool(quadratic_start)
        self.max_substep_depth = _check_int("max_substep_depth", max_substep_depth, 0, 10)
        if cycle_method not in CYCLE_METHODS:
            raise ValueError(f"cycle_method={cycle_method!r} is not one of {CYCLE_METHODS}")
        self.cycle_method = cycle_method
        self.state_tol = _check_number("state_tol", state_tol, 1e-14, 1.0)
        self.anderson_depth = _check_int("anderson_depth", anderson_depth, 1, 100)
        self.periodic_fallback = bool(periodic_fallback)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator={integrator!r} is not one of {INTEGRATORS}")
        self.integrator = integrator
        if fluid_load not in LOADS:
            raise ValueError(f"fluid_load={fluid_load!r} is not one of {LOADS}")
        self.fluid_load = fluid_load
        self._options = dict(integrator=self.integrator, fluid_load=self.fluid_load,
            cycle_method=self.cycle_method, state_tol=self.state_tol, anderson_depth=self.anderson_depth,
            periodic_fallback=self.periodic_fallback,
            contact=bool(contact), contact_delta=contact_delta, contact_stiffness=contact_stiffness,
            thickness_ratio=self.thickness_ratio, axial_floor=self.axial_floor, newton_tol=self.newton_tol, newton_max_iter=self.newton_max_iter,
            cycle_rtol=self.cycle_rtol, cycle_atol=self.cycle_atol, min_cycles=self.min_cycles,
            max_cycles=self.max_cycles, fluid_geometry=self.fluid_geometry, implicit_max_iter=self.implicit_max_iter,
            strict=self.strict, isolate_hair=isolate_hair, extrapolate=self.extrapolate,
            quadratic_start=self.quadratic_start, max_substep_depth=self.max_substep_depth,
        )

        self.params = params
        if params.domain == "channel":  # walls: their fluid operator with the walls eliminated (issue 12)
            from .channel import ChannelBEM

            self.bem = ChannelBEM(params, flexible=True)
        else:
            self.bem = RigidBEM(params)
        self.swimming = True
        if isolate_hair is not None:
            n_h = self.bem.topo.hair_nodes.shape[0]
            j = _check_int("isolate_hair", isolate_hair, 0, n_h - 1)
            self.bem.topo = _isolated_pair_topology(self.bem.topo, j)
            self.bem.kernel = make_kernel(None)
            self.bem.periodic = False
            self.swimming = False
        self.isolate_hair = isolate_hair
        self.topo = topo = self.bem.topo
        self.periodic = self.bem.periodic
        self.dt = 1.0 / self.steps_per_cycle  # [T]

        nf = topo.n_flag
        self.n_hn = topo.n_nodes - nf  # free hair nodes
        self.ndof = 3 * self.n_hn
        # hair elements: every element with a hair node at its far end
        hn = topo.hair_nodes  # (n_hairs, 2, nh+1)
        nh = params.n_per_hair
        a = hn[:, :, :-1].reshape(-1)
        b = hn[:, :, 1:].reshape(-1)
        self.he_a, self.he_b = a, b
        self.he_first = np.tile(np.arange(nh) == 0, hn.shape[0] * 2)  # element touches the root
        self.he_side = np.repeat(np.tile(np.array([0, 1]), hn.shape[0]), nh)
        self.he_hair = np.repeat(np.arange(hn.shape[0]), 2 * nh)
        # reference element lengths [λ] from the node distances (the hair mesh
        # may be graded towards the tip)
        self.l0 = np.tile(np.diff(topo.hair_s), hn.shape[0] * 2)
        dof_a = np.where(self.he_first[:, None], -1, 3 * (a - nf)[:, None] + np.arange(3)[None, :])
        dof_b = 3 * (b - nf)[:, None] + np.arange(3)[None, :]
        self.he_dofs = np.concatenate([dof_a, dof_b], axis=1)
        # translational dofs of the hair nodes in the interleaved 2N vector
        self.hpos_idx = (2 * np.arange(nf, topo.n_nodes)[:, None] + np.arange(2)[None, :]).ravel()
        self.dof_pos = (3 * np.arange(self.n_hn)[:, None] + np.arange(2)[None, :]).ravel()
        self.dof_rot = 3 * np.arange(self.n_hn) + 2
        self.tips = hn[:, :, -1].reshape(-1)
        # chains: each hair side is a chain of nh free nodes whose 3 nh dofs
        # are contiguous (nodes ordered (hair, side, i)); the fluid load of a
        # chain involves only the tractions of its root and its own nodes
        nc = hn.shape[0] * 2
        if not np.array_equal(hn[:, :, 1:].reshape(nc, nh) - nf, np.arange(nc * nh).reshape(nc, nh)):
            raise AssertionError("hair nodes are not ordered (hair, side, i)")
        self.n_chain, m, q = nc, 3 * nh, 2 * (nh + 1)
        chain_nodes = hn.reshape(nc, nh + 1)  # column 0: the root (a flagellum node)
        self._chain_cols = (2 * chain_nodes[:, :, None] + np.arange(2)).reshape(nc, q)  # tractions of a chain
        self._chain_lpos = (3 * np.arange(nh)[:, None] + np.arange(2)).ravel()  # position dofs within a chain
        # the per-chain load blocks (nc, m, q) from the element load matrices
        # (m_e, 6, 4): rows the element's dofs (local index m = a clamped
        # root, dropped), columns the tractions of its two nodes
        j = np.tile(np.arange(nh), nc)
        ch = np.repeat(np.arange(nc), nh)
        lrow = np.concatenate([np.where(j[:, None] == 0, m, 3 * (j[:, None] - 1) + np.arange(3)),
                               3 * j[:, None] + np.arange(3)], axis=1)  # (m_e, 6)
        lcol = np.concatenate([2 * j[:, None] + np.arange(2), 2 * (j[:, None] + 1) + np.arange(2)], axis=1)  # (m_e, 4)
        self._chain_load_idx = ((ch[:, None, None] * (m + 1) + lrow[:, :, None]) * q + lcol[:, None, :]).ravel()
        self._load_col_set = np.unique(self._chain_cols)  # the tractions that load some hair dof
        # the same for the element tangents (m_e, 6, 6) → the chains' diagonal blocks (nc, m, m)
        self._chain_K_idx = ((ch[:, None, None] * (m + 1) + lrow[:, :, None]) * (m + 1) + lrow[:, None, :]).ravel()

        # candidate pairs for the crossing check: every hair element against
        # every element that shares no node with it
        E = topo.elems
        n_fe = E.shape[0] - a.size  # flagellum elements come first
        hi = np.arange(n_fe, E.shape[0])
        I, Jx = np.meshgrid(hi, np.arange(E.shape[0]), indexing="ij")
        I, Jx = I.ravel(), Jx.ravel()
        keep = (Jx < n_fe) | (Jx > I)
        share = (E[I, 0] == E[Jx, 0]) | (E[I, 0] == E[Jx, 1]) | (E[I, 1] == E[Jx, 0]) | (E[I, 1] == E[Jx, 1])
        I, Jx = I[keep & ~share], Jx[keep & ~share]
        # only pairs that can touch: in the body frame a flagellum point sits
        # at x = X, and a hair point within H (1 + 5 % for stretch) of its
        # root, so |Δx| between the two elements' reach must be ≤ their sum
        Xn = np.zeros(topo.n_nodes)
        Xn[topo.flag_nodes] = topo.X
        reach = np.zeros(topo.n_nodes)
        for jh in range(hn.shape[0]):
            Xn[hn[jh, :, 1:]] = topo.hair_X[jh]
            reach[hn[jh, :, 1:]] = 1.05 * params.H
        Xa, Xb = Xn[E[:, 0]], Xn[E[:, 1]] + topo.elem_shift[:, 0]
        lo = np.minimum(Xa, Xb) - np.maximum(reach[E[:, 0]], reach[E[:, 1]])
        hi_ = np.maximum(Xa, Xb) + np.maximum(reach[E[:, 0]], reach[E[:, 1]])
        gap = np.maximum(lo[I] - hi_[Jx], lo[Jx] - hi_[I])
        if topo.period is not None:
            per = topo.period
            mi, mj = 0.5 * (lo[I] + hi_[I]), 0.5 * (lo[Jx] + hi_[Jx])
            d = np.abs(mi - mj)
            d = np.minimum(d, per - np.mod(d, per))
            gap = d - 0.5 * (hi_[I] - lo[I]) - 0.5 * (hi_[Jx] - lo[Jx])
        near = gap <= 1e-9
        self._pairs = (I[near], Jx[near])
        self._set_rigidity(self.Fm, self.Fm_bottom)
        # steric repulsion between non-neighbouring elements (contact.py)
        hair_dof = np.full(topo.n_nodes, -1)
        hair_dof[nf:] = 3 * np.arange(self.n_hn)
        self.contact = None
        if contact:
            if contact_delta is not None:
                contact_delta = _check_number("contact_delta", contact_delta, 1e-8, 0.5 * params.H)
            contact_stiffness = _check_number("contact_stiffness", contact_stiffness, 1e-6, 1e6)
            self.contact = ContactModel(topo, params, hair_dof, delta=contact_delta, stiffness=contact_stiffness)
        self._gap_pos, self._gap = None, None  # the last converged step's node positions, and their min_gap
        self._rel_memo = None  # (pos, theta, t, root-frame shape) of the current state (``_root_relative``)
        self._presc_memo = {}  # t -> (body_state, root_frames), the last two times (``_prescribed``)
        self._nb_idx = (None, None)  # (matrix size, flat indices) of the Newton matrix's hair blocks
        self.ncontact_refused = 0  # predictions refused because they would pass through contact
        self.nassemble = 0
        self.nlu = 0
        self.nsteps = 0
        self.nsubsteps = 0
        self.nnewton = 0
        self.njacobian = 0  # Newton-matrix LU factorisations (also counted in nlu)
        self.nslow_start = 0  # steps whose first Newton update was not taken in full (one LU of G each)
        self.nquadratic_start = 0  # steps whose Newton iteration started from the quadratic extrapolation
        self.ncoupled = 0  # Newton matrices built with a contact pair joining two hair chains (a dense LU of the beam tangent)
        self.nbdf2 = 0  # steps taken with BDF2 (the rest: backward Euler)
        self.reset()

    @property
    def min_gap(self) -> float:
        """The smallest contact-pair gap [λ] at the last converged step (inf
        without contact or before the first step); computed when asked."""
        if self.contact is None or self._gap_pos is None:
            return float("inf")
        if self._gap is None:
            self._gap = self.contact.min_distance(self._gap_pos)
        return self._gap

    # -- state -------------------------------------------------------------
    def _row_Fm(self, Fm_bottom):
        """The lower row's Fm, or None when it is the upper row's."""
        if Fm_bottom is None:
            return None
        Fm_bottom = _check_number("Fm_bottom", Fm_bottom, FM_MIN, FM_MAX)
        return None if Fm_bottom == self.Fm else Fm_bottom

    def _set_rigidity(self, Fm: float, Fm_bottom: float | None = None):
        """EI [μλ³/T] from Fm (paper, "Dimensional analysis"), EA = 12 EI/h²
        [μλ/T] with h = thickness_ratio · H, and the round-off floor of the
        internal forces that the Newton test allows [μλ/T].  With rows of
        different Fm, EI and EA are per hair element (the lower row's from
        Fm_bottom); ``EI_rows`` and ``EA_rows`` hold (upper, lower)."""
        self.Fm = float(Fm)
        self.Fm_bottom = self._row_Fm(Fm_bottom)
        h = self.thickness_ratio * self.params.H

        def rigidities(F):
            EI = bending_rigidity(self.params, F)  # [μλ³/T]
            # [μλ/T], with the inextensibility floor (module docstring, "Rigidity")
            return EI, max(12.0 * EI / h**2, self.axial_floor * OMEGA * self.params.A * self.params.H)

        top = rigidities(self.Fm)
        bot = top if self.Fm_bottom is None else rigidities(self.Fm_bottom)
        self.EI_rows, self.EA_rows = (top[0], bot[0]), (top[1], bot[1])
        if self.Fm_bottom is None:
            self.EI, self.EA = top
        else:
            lower = self.he_side == 1
            self.EI = np.where(lower, bot[0], top[0])
            self.EA = np.where(lower, bot[1], top[1])
        self._res_floor = 16.0 * _EPS * (max(self.EA_rows) + max(self.EI_rows) / self.l0.min() ** 2)  # [μλ/T]

    def set_Fm(self, Fm: float, Fm_bottom: float | None = None):
        """Change the flexibility number now (of both rows, or with
        ``Fm_bottom`` of the upper and the lower row): the new rigidity acts
        on the current shape from the next step on (the hairs are straight
        when unloaded, so the shape itself is not touched)."""
        self._set_rigidity(_check_number("Fm", Fm, FM_MIN, FM_MAX), Fm_bottom)

    def reset(self, t: float = 0.0):
        """Straight (rigid-shaped) hairs at time t [T]."""
        self.t = float(t)
        self.pos, _ = body_state(self.params, self.topo, self.t)
        self.theta = self._rigid_angles(self.t)
        self._prev = None  # the previous step's hair shape in the root frames
        self._prev_dt = self.dt
        self._prev2 = None  # ... and the one before (the Newton start's quadratic extrapolation)
        self._prev2_dt = None
        self._nsince = 0  # steps since the reset (the first step is a jump from straight hairs)

    def get_state(self) -> FSIState:
        """A copy of the current state (``fsi_state.FSIState``): hair dofs,
        time, the predictor's previous shape, Fm and the swimmer (H)."""
        prev_rel, prev_ang = (None, None) if self._prev is None else (self._prev[0].copy(), self._prev[1].copy())
        p2_rel, p2_ang = (None, None) if self._prev2 is None else (self._prev2[0].copy(), self._prev2[1].copy())
        return FSIState(params=self.params, Fm=self.Fm, t=self.t, pos=self.pos.copy(), theta=self.theta.copy(),
                        prev_rel=prev_rel, prev_ang=prev_ang, prev_dt=self._prev_dt, nsince=self._nsince,
                        Fm_bottom=self.Fm_bottom, prev2_rel=p2_rel, prev2_ang=p2_ang, prev2_dt=self._prev2_dt)

    @property
    def state(self) -> FSIState:
        return self.get_state()

    def set_state(self, state: FSIState):
        """Continue from ``state`` (copied in).  Its swimmer must be this
        solver's; its Fm becomes the solver's.  Restoring a state saved by
        ``get_state`` reproduces the trajectory bit for bit."""
        if not isinstance(state, FSIState):
            raise ValueError(f"state must be an FSIState, got {type(state).__name__}")
        if state.params != self.params:
            raise ValueError(
                f"state is for {state.params}, this solver is for {self.params}; change H with with_height()"
            )
        nh = self.params.n_per_hair
        shape = (self.topo.hair_nodes.shape[0], 2, nh)
        if state.pos.shape != self.pos.shape or state.theta.shape != (self.n_hn,):
            raise ValueError(f"state arrays have shapes {state.pos.shape}, {state.theta.shape}; expected {self.pos.shape}, {(self.n_hn,)}")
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
        if (state.Fm, Fm_bottom) != (self.Fm, self.Fm_bottom):
            self.set_Fm(state.Fm, Fm_bottom)
        self.t = float(state.t)
        self.pos = np.array(state.pos, dtype=float)
        self.theta = np.array(state.theta, dtype=float)
        self._prev = None if state.prev_rel is None else (np.array(state.prev_rel, dtype=float), np.array(state.prev_ang, dtype=float))
        self._prev_dt = float(state.prev_dt)
        self._prev2 = None if p2_rel is None else (np.array(p2_rel, dtype=float), np.array(p2_ang, dtype=float))
        self._prev2_dt = None if p2_dt is None else float(p2_dt)
        self._nsince = int(state.nsince)

    def solver_options(self) -> dict:
        """The keyword options this solver was built with (to build a twin)."""
        return dict(self._options)

    def with_height(self, H: float, *, keep: str = "Fm") -> "FlexibleFSI":
        """A solver for the same swimmer with mastigoneme height H [λ],
        carrying the current state over by ``fsi_state.rescale_height``
        (each hair's shape stretched along its length in its root's frame).
        ``keep="Fm"`` keeps the flexibility number; ``keep="EI"`` keeps the
        hair's material and thickness-to-height ratio, so Fm scales as H³
        (Fm = μ k A ω H³ / EI)."""
        if keep not in ("Fm", "EI"):
            raise ValueError(f"keep={keep!r} is not one of ('Fm', 'EI')")
        p_new = self.params.replace(H=float(H))
        scale = 1.0 if keep == "Fm" else (p_new.H / self.params.H) ** 3
        Fm_new = _check_number("Fm", self.Fm * scale, FM_MIN, FM_MAX)
        Fm_bot = None if self.Fm_bottom is None else _check_number("Fm_bottom", self.Fm_bottom * scale, FM_MIN, FM_MAX)
        st = rescale_height(self.get_state(), p_new, Fm_new)
        st.Fm_bottom = Fm_bot
        twin = FlexibleFSI(p_new, Fm_new, self.steps_per_cycle, Fm_bottom=Fm_bot, **self._options)
        twin.set_state(st)
        return twin

    def _clamp_angles(self, t):
        """(n_hairs, 2) clamp angles [rad]: θ + 90° (upper), θ − 90° (lower)."""
        _, _, th, _ = self._root_frames(t)
        return np.stack([th + 0.5 * np.pi, th - 0.5 * np.pi], axis=1)

    def _body_state(self, t):
        """``geometry.body_state`` at t, kept for the last two times asked
        (a step asks for the same t_new in the predictor and the velocity;
        callers only read the arrays)."""
        return self._prescribed(t)[0]

    def _root_frames(self, t):
        """``geometry.root_frames`` at t, kept like ``_body_state``."""
        return self._prescribed(t)[1]

    def _prescribed(self, t):
        memo = self._presc_memo
        out = memo.get(t)
        if out is None:
            out = (body_state(self.params, self.topo, t), root_frames(self.params, self.topo, t))
            if len(memo) >= 2:
                memo.pop(next(iter(memo)))
            memo[t] = out
        return out

    def _rigid_angles(self, t):
        clamp = self._clamp_angles(t)
        nh = self.params.n_per_hair
        return np.repeat(clamp.reshape(-1), nh)  # hair nodes are ordered (hair, side, i)

    def rigid_positions(self, t):
        return body_state(self.params, self.topo, t)[0]

    # -- beam --------------------------------------------------------------
    def _beam(self, pos, theta, clamp, tangent=True):
        """Internal force F_int (ndof,) of the hair beams plus the contact
        barrier, and their tangent K_t (ndof, ndof), or, with
        ``tangent=False``, a function that assembles K_t when called (a
        Newton iteration on a reused Jacobian needs only F_int)."""
        nf = self.topo.n_flag
        a, b = self.he_a, self.he_b
        th_b = theta[b - nf]
        th_a = np.where(self.he_first, clamp[self.he_hair, self.he_side], theta[np.maximum(a - nf, 0)])
        z = np.zeros(a.size)
        # the compiled twin of beam.element_state (same formulas, tested to round-off)
        f, *_ = element_state_compiled(pos[a], pos[b], th_a, th_b, self.l0, z, z, z, self.EA, self.EI, tangent=False)
        F = beam_assemble_force(f, self.he_dofs, self.ndof)
        if self.contact is not None:
            self.contact.add_forces(pos, F, None)

        def kt(K=None):
            if K is None:
                K = element_state_compiled(pos[a], pos[b], th_a, th_b, self.l0, z, z, z, self.EA, self.EI)[1]
            Kt = beam_assemble_tangent(K, self.he_dofs, self.ndof)
            if self.contact is not None:
                self.contact.add_forces(pos, np.zeros(self.ndof), Kt)
            return Kt

        def kt_chains():
            # the tangent as the chains' diagonal blocks (n_chain, 3 nh, 3 nh),
            # or, when a contact pair joins two chains, the dense (ndof, ndof)
            K = element_state_compiled(pos[a], pos[b], th_a, th_b, self.l0, z, z, z, self.EA, self.EI)[1]
            nc, m = self.n_chain, 3 * self.params.n_per_hair
            Kb = np.bincount(self._chain_K_idx, weights=K.ravel(), minlength=nc * (m + 1) * (m + 1))
            Kb = Kb.reshape(nc, m + 1, m + 1)[:, :m, :m]
            terms = None if self.contact is None else self.contact.tangent_terms(pos, self.ndof)
            if terms is None:
                return Kb
            uk, Ku, joins = terms
            if joins:
                return kt(K)
            ci, li = np.divmod(uk, m)
            same = ci[:, None] == ci[None, :]
            I, J = np.nonzero(same)
            Kb[ci[I], li[I], li[J]] += Ku[I, J]
            return Kb

        if tangent:
            return F, kt()
        return F, kt_chains

    # -- one step ------------------------------------------------------------
    def _root_relative(self, pos, theta, t):
        """Hair nodes in their root's frame: (rel (n_hairs, 2, nh, 2) [λ],
        angle relative to the root tangent (n_hairs, 2, nh) [rad]).  The
        current state's is asked for three times a step (predictor, velocity,
        history): it is kept for the arrays it was computed from (held, so
        their ids cannot be reused; the solver replaces self.pos and
        self.theta, never writes into them)."""
        memo = self._rel_memo
        if memo is not None and memo[0] is pos and memo[1] is theta and memo[2] == t:
            return memo[3]
        out = root_relative(self.params, self.topo, pos, theta, t)
        if pos is self.pos and theta is self.theta:
            self._rel_memo = (pos, theta, t, out)
        return out

    def _admissible_prediction(self, pos_pred) -> bool:
        """A predicted configuration is used only if the straight path to it
        from the current one meets no contact and it keeps every contact gap
        above PREDICTOR_MIN_GAP δ (the fluid geometry is built there)."""
        c = self.contact
        if c.first_contact(self.pos, pos_pred - self.pos) <= 1.0:
            return False
        return c.gap_at_least(pos_pred, PREDICTOR_MIN_GAP * c.delta)

    def _predict(self, t_new, extrapolate=True, start=False):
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
        topo = self.topo
        pos_new = np.array(self.pos)
        flag_new, _ = self._body_state(t_new)
        pos_new[topo.flag_nodes] = flag_new[topo.flag_nodes]
        rel, ang = self._root_relative(self.pos, self.theta, self.t)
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
        r1, _, th1, _ = self._root_frames(t_new)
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

    def _fluid(self, pos_geo, context):
        """G, R and M at the fluid geometry.  With contact on, a fluid
        geometry the quadrature refuses is a poor prediction: the step is
        halved (``_PredictorContact``) before the error is passed on."""
        try:
            G = self.bem.single_layer(pos_geo)
        except NearContactError as exc:
            if self.contact is not None:
                raise _PredictorContact(f"FSI step to t={context:.6g} T: {exc}", t=context, Fm=self.Fm,
                                        params=self.params) from exc
            raise NearContactError(f"FSI step to t={context:.6g} T: {exc}") from exc
        if not np.all(np.isfinite(G)):
            raise SolverError(f"non-finite single-layer matrix at t={context}", t=context)
        self.nassemble += 1
        return G, self._modes(pos_geo), MassOperator(self.topo, pos_geo)

    def _lu_G(self, G, context):
        """LU of G (only for a step whose first Newton update is not taken in full)."""
        try:
            lu = sla.lu_factor(G, check_finite=False)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise SolverError(f"LU of G failed at t={context}: {exc}", t=context) from exc
        self.nlu += 1
        return lu

    def find_crossing(self, pos):
        """First (hair element, element) pair that properly cross at node
        positions ``pos``, or None.  Orientation tests with strict signs, so
        collinear neighbours (the upper and lower hair of a rigid pair) and
        touching ends are not crossings; those are near-contacts, which the
        quadrature refuses on its own.  (Compiled: ``_assembly_numba.
        first_pair_crossing_numba``; ``_find_crossing_numpy`` is its
        reference, tested to agree.)"""
        I, J = self._pairs
        P = pos[self.topo.elems[:, 0]]
        Q = pos[self.topo.elems[:, 1]] + self.topo.elem_shift
        k = first_pair_crossing_numba(P, Q, I, J, self.topo.period if self.periodic else -1.0)
        return None if k < 0 else (int(I[k]), int(J[k]))

    def _find_crossing_numpy(self, pos):
        """The vectorised reference of ``find_crossing``."""
        I, J = self._pairs
        P = pos[self.topo.elems[:, 0]]
        Q = pos[self.topo.elems[:, 1]] + self.topo.elem_shift
        p, r = P[I], Q[I] - P[I]
        q, s = P[J], Q[J] - P[J]
        if self.periodic:
            per = self.topo.period
            mid = 0.5 * (p[:, 0] + Q[I][:, 0]) - 0.5 * (q[:, 0] + Q[J][:, 0])
            q = q + np.stack([per * np.round(mid / per), np.zeros(mid.size)], axis=1)

        def cross(u, v):
            return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

        o1, o2 = cross(r, q - p), cross(r, q + s - p)
        o3, o4 = cross(s, p - q), cross(s, p + r - q)
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        if not hit.any():
            return None
        k = int(np.argmax(hit))
        return int(I[k]), int(J[k])

    def _modes(self, pos):
        """Rigid modes of the swimming unknowns (none for an isolated hair)."""
        if not self.swimming:
            return np.zeros((2 * pos.shape[0], 0))
        return rigid_modes(pos, self.params.mode, self.periodic, self.bem.center(pos))

    def _chain_load(self, pos):
        """The fluid load on the hair dofs, per chain: Lc (n_chain, 3 nh,
        2 (nh + 1)), so that the load on chain c's dofs is −Lc[c] t[chain
        c's root and nodes] for nodal tractions t on the fluid (module
        docstring, "Time step").  ``fluid_load="hermite"``: each hair
        element's linear traction integrated against its own shape functions
        (``beam.element_load_matrix``: nodal forces and moments, issue 10
        §7); ``"linear"``: Aᵀ (M ⊗ I), the translational dofs only.  On the
        element chords at ``pos`` [λ] (the step's fluid geometry)."""
        Le = element_load_matrix(pos[self.he_a], pos[self.he_b], self.fluid_load)  # (m_e, 6, 4)
        nc, m, q = self.n_chain, 3 * self.params.n_per_hair, self._chain_cols.shape[1]
        Lc = np.bincount(self._chain_load_idx, weights=Le.ravel(), minlength=nc * (m + 1) * q)
        return Lc.reshape(nc, m + 1, q)[:, :m, :]

    def _apply_load(self, Lc, t):
        """L t (ndof,) for nodal tractions t (2N,)."""
        return np.einsum("cmq,cq->cm", Lc, t[self._chain_cols]).reshape(-1)

    @staticmethod
    def _mkron(Mb, X):
        """(M ⊗ I) X for interleaved vectors/columns."""
        out = np.empty_like(X)
        out[0::2] = Mb @ X[0::2]
        out[1::2] = Mb @ X[1::2]
        return out

    # -- time grid ------------------------------------------------------------
    # Steps land on the global grid t_k = k Δt = k/S (k integer), except the
    # last step of a span that ends between grid points, which is shortened;
    # the next span then starts with the rest of that grid interval.  So
    # splitting a span at grid points (e.g. two half beats) gives the same
    # steps, bit for bit, as one call over the whole span.
    _GRID_TOL = 1e-6  # [Δt] a time within this of a grid point is on it

    def _grid_index(self, t: float) -> int:
        """Index k of the last grid point t_k <= t (within _GRID_TOL)."""
        return int(math.floor(t * self.steps_per_cycle + self._GRID_TOL))

    def _snap(self, t: float) -> float:
        """t, or the grid point k/S it lies within _GRID_TOL Δt of."""
        k = round(t * self.steps_per_cycle)
        return k / self.steps_per_cycle if abs(t * self.steps_per_cycle - k) < self._GRID_TOL else float(t)

    def _next_time(self, t_end: float | None = None) -> float:
        """The end of the next step from self.t: the next grid point, or
        t_end if that comes first (or within _GRID_TOL Δt after it)."""
        t_next = (self._grid_index(self.t) + 1) / self.steps_per_cycle
        if t_end is not None and t_next >= t_end - self._GRID_TOL * self.dt:
            return t_end
        return t_next

    def step(self, t_new: float | None = None) -> StepResult:
        """Advance by one time step (BDF2 or backward Euler, monolithic, Newton on the
        beams) to the next grid point t_{k+1} = (k+1)Δt, or to ``t_new`` [T]
        (a time after self.t) if given.

        If Newton fails, the step is retried as two half
        steps, recursively up to ``max_substep_depth`` times (counted in
        ``nsubsteps``); only then does the ``ConvergenceError`` propagate.
        The dense solves (a few hundred unknowns) run on one BLAS thread
        (``bem.blas_threads``): on a shared machine spinning BLAS threads made
        each LU ~70× slower."""
        t_new = self._next_time() if t_new is None else float(t_new)
        if not (math.isfinite(t_new) and t_new > self.t):
            raise ValueError(f"step: t_new={t_new!r} must be finite and after t={self.t!r}")
        t_start = self.t
        saved = self.get_state()
        try:
            with blas_threads(2 * self.topo.n_nodes + self.ndof):
                r = self._step_adaptive(t_new, 0)
        except Exception:
            self.set_state(saved)  # a failed step leaves the state where it was
            raise
        r.dt = t_new - t_start
        return r

    def advance(self, span: float, *, keep_snapshots: bool = False) -> "AdvanceResult":
        """Advance the current state by ``span`` [T] of beat time (whole
        beats or any fraction), on the time grid described above.  Returns
        the per-step record (values at the end of each step) and its
        time-weighted means."""
        span = _check_number("span", span, 0.0, 1e7)
        t_end = self._snap(self.t + span)
        rec, snaps = [], []
        while self.t < t_end - self._GRID_TOL * self.dt:
            r = self.step(self._next_time(t_end))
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

    def _step_adaptive(self, t_new, depth):
        try:
            return self._advance(t_new)
        except _PredictorContact as exc:
            if depth >= self.max_substep_depth + CONTACT_EXTRA_DEPTH:
                raise NearContactError(f"{exc} (after {depth} step halvings)") from exc
        except ConvergenceError:
            if depth >= self.max_substep_depth:
                raise
        self.nsubsteps += 1
        t_mid = self.t + 0.5 * (t_new - self.t)
        r1 = self._step_adaptive(t_mid, depth + 1)
        r2 = self._step_adaptive(t_new, depth + 1)
        r2.newton_iterations += r1.newton_iterations
        return r2

    def _advance(self, t_new) -> StepResult:
        dt = t_new - self.t
        if self.quadratic_start and self.fluid_geometry == "predictor":
            (pos_pred, theta_pred), start = self._predict(t_new, start=True)
        else:
            (pos_pred, theta_pred), start = self._predict(t_new), None
        if self.contact is not None and not self._admissible_prediction(pos_pred):
            # the predicted shape cannot be reached without contact, or comes
            # closer than PREDICTOR_MIN_GAP δ: carry the last shape rigidly on
            # the root frames instead, or halve the step
            self.ncontact_refused += 1
            pos_pred, theta_pred = self._predict(t_new, extrapolate=False)
            start = None
            if not self._admissible_prediction(pos_pred):
                raise _PredictorContact(
                    f"FSI step to t={t_new:.6g} T: the predicted configuration passes through contact",
                    t=t_new, Fm=self.Fm, params=self.params)
        pos_geo = pos_pred
        pos, theta = pos_pred, theta_pred
        if start is not None and (self.contact is None
                                  or self.contact.first_contact(pos_pred, start[0] - pos_pred) > 1.0):
            # Newton starts from the quadratic extrapolation (reached from the
            # admissible prediction without contact); the geometry stays
            pos, theta = start
            self.nquadratic_start += 1
        its_total = 0
        outer = 1 if self.fluid_geometry == "predictor" else self.implicit_max_iter
        for k_outer in range(outer):
            pos, theta, trac, xi, its, R, Mb, u_lab, scheme = self._solve_step(t_new, dt, pos_geo, pos, theta)
            its_total += its
            if self.fluid_geometry == "predictor":
                break
            change = np.abs(pos - pos_geo).max() / self.params.H
            pos_geo = pos
            if change < 1e3 * self.newton_tol:
                break
        else:
            raise ConvergenceError(
                f"implicit fluid geometry did not settle in {outer} rebuilds at t={t_new:.6g} T "
                f"(last change {change:.3g} H)",
                t=t_new,
                change=change,
                Fm=self.Fm,
                params=self.params,
            )
        hit = self.find_crossing(pos)
        if hit is not None:
            raise NearContactError(
                f"FSI step to t={t_new:.6g} T: hair element {hit[0]} crosses element {hit[1]} "
                f"(Fm={self.Fm}, {self.params}); the deformed mastigonemes passed through each other "
                "or the flagellum within one step: reduce the time step or Fm"
            )
        # Dissipated power P = ∫ f·u ds = tᵀ (M ⊗ I) u_lab.  Consistent by
        # construction: the tractions solve G t = u_lab on the fluid geometry
        # of the step (G, M, R all at pos_geo), with u_lab the step's own
        # velocities (``_velocity_operator`` at the solved Δx, plus R ξ), so
        # P = u_labᵀ G⁻ᵀ M u_lab is the discrete dissipation of that
        # geometry, which Stokes flow makes > 0.  (The beams receive the
        # same tractions through the Hermite load L t, which integrates them
        # against the beam's own displacement field instead of the linear
        # one, so the beams' work differs from P at O(l²) of the hair
        # elements; P is the fluid's.)
        power = float(trac @ self._mkron(Mb, u_lab))
        if not power > 0.0:
            raise SolverError(
                f"non-positive dissipated power {power:.3g} at t={t_new:.6g} T (Fm={self.Fm}, {self.params}): the "
                "discrete drag lost positivity (hairs closer to an element than the mesh resolves); raise "
                "n_per_wavelength / n_per_hair or contact_delta",
                t=t_new, Fm=self.Fm, params=self.params, power=power)
        if self.contact is not None:
            self._gap_pos, self._gap = pos, None
        self._prev2, self._prev2_dt = (self._prev, self._prev_dt) if self._prev is not None else (None, None)
        self._prev = self._root_relative(self.pos, self.theta, self.t)
        self._prev_dt = dt
        self._nsince += 1
        self.pos, self.theta, self.t = pos, theta, t_new
        self.nsteps += 1
        self.nbdf2 += scheme == "bdf2"
        U = float(xi[0]) if xi.size > 0 else 0.0
        V = float(xi[1]) if xi.size > 1 else 0.0
        Om = float(xi[2]) if xi.size > 2 else 0.0
        return StepResult(t=t_new, U=U, V=V, Omega=Om, power=power, newton_iterations=its_total, traction=trac.reshape(-1, 2), pos=pos)

    def _chord_policy(self, hist_upd, fresh) -> bool:
        """Whether the next Newton iteration refactorises its matrix: after
        an update above CHORD_MAX_UPDATE, or when the last chord iteration
        contracted by less than CHORD_MAX_RATE, or when at its rate ρ more
        than CHORD_MAX_MORE chord iterations would still be needed to reach
        the convergence test (the remaining error u ρ/(1 − ρ) below a tenth
        of newton_tol); a refactorisation costs about as much as that many
        chord iterations."""
        if hist_upd[-1] > CHORD_MAX_UPDATE:
            return True
        if len(hist_upd) < 2 or fresh[-1]:
            return False
        u, rho = hist_upd[-1], hist_upd[-1] / hist_upd[-2] if hist_upd[-2] > 0 else 0.0
        if rho > CHORD_MAX_RATE:
            return True
        goal = 0.1 * self.newton_tol * (1.0 - rho)
        return 0.0 < rho and u > goal and math.log(goal / u) / math.log(rho) > CHORD_MAX_MORE

    def _bdf2_ratio(self, dt):
        """ω = Δt/Δt_prev if this step may use BDF2 (the previous step is a
        genuine one: from the second step after straight hairs or a restored
        state without history on, and ω ≤ BDF2_MAX_RATIO), else None."""
        if (self.integrator != "bdf2" or self._prev is None or self._nsince < 2
                or not dt <= BDF2_MAX_RATIO * self._prev_dt):
            return None
        return dt / self._prev_dt

    def _velocity_operator(self, t_new, dt, pos0):
        """The no-slip velocity of the step as an affine function of the
        hair-node increments Δx = x_{n+1} − x_n (module docstring, "Time
        step"): u = u0 + P_h B Δx.  Returns (u0 (2N,) [λ/T], B (a
        ``_NodeRate``: 2×2 blocks per hair node [1/T]), scheme).

        Root-frame schemes ("bdf2", "euler"): the flagellum moves with its
        prescribed velocity (exact); a hair node x = r + Q(θ_r) ρ (root
        position r, root tangent angle θ_r, root-frame shape ρ) moves with
        u = ṙ + Ω S (x − r) + Q ρ̇, Ω = dθ_r/dt, S the 90° rotation, and only
        the shape rate ρ̇ is differenced: BDF2 ρ̇ ≈ [c (ρ_{n+1} − ρ_n) −
        ω²/(1+ω) (ρ_n − ρ_{n−1})]/Δt with c = (1+2ω)/(1+ω), ω = Δt/Δt_prev
        (variable-step BDF2), or backward Euler (ρ_{n+1} − ρ_n)/Δt.  Rigid
        hairs (ρ̇ = 0) then move exactly as in ``RigidBEM``.
        "euler-absolute" (the scheme before issue 10 §5): backward Euler on
        every node's body-frame position, u = (X_{n+1} − X_n)/Δt."""
        topo = self.topo
        nf = topo.n_flag
        if self.integrator == "euler-absolute":
            u0 = ((pos0 - self.pos) / dt).ravel()
            u0[self.hpos_idx] = 0.0
            return u0, _NodeRate(1.0 / dt, np.zeros(self.n_hn)), "euler"
        w = self._bdf2_ratio(dt)
        c = 1.0 if w is None else (1.0 + 2.0 * w) / (1.0 + w)
        _, vel = self._body_state(t_new)
        u = np.zeros((topo.n_nodes, 2))
        u[topo.flag_nodes] = vel[topo.flag_nodes]
        r1, rdot, th1, om = self._root_frames(t_new)
        hn = topo.hair_nodes[:, :, 1:]  # (n_hairs, 2, nh)
        cs, sn = np.cos(th1)[:, None, None], np.sin(th1)[:, None, None]
        rel_n, _ = self._root_relative(self.pos, self.theta, self.t)  # ρ_n
        drho = -c * rel_n  # the terms of ρ̇ Δt not proportional to ρ_{n+1}
        if w is not None:
            drho = drho - (w * w / (1.0 + w)) * (rel_n - self._prev[0])
        # Q (c ρ_{n+1} + drho)/Δt with Q ρ_{n+1} = x_{n+1} − r, at Δx = 0
        xn = self.pos[hn] - r1[:, None, None, :]  # x_n − r_{n+1}
        qd = np.stack([cs * drho[..., 0] - sn * drho[..., 1], sn * drho[..., 0] + cs * drho[..., 1]], axis=-1)
        Om = np.broadcast_to(om[:, None, None], hn.shape)
        u[hn] = (rdot[:, None, None, :] + Om[..., None] * np.stack([-xn[..., 1], xn[..., 0]], axis=-1)
                 + (c * xn + qd) / dt)
        # B: per hair node (c/Δt) I + Ω S, S = [[0, −1], [1, 0]]
        Omn = np.empty(self.n_hn)
        Omn[hn.reshape(-1) - nf] = Om.reshape(-1)
        B = _NodeRate(c / dt, Omn)
        return u.ravel(), B, ("euler" if w is None else "bdf2")

    def _solve_step(self, t_new, dt, pos_geo, pos0, theta0):
        """Newton solve of the step to t_new = t + dt with the fluid geometry
        frozen at pos_geo.  Returns (pos, theta, traction (2N,), ξ, iterations,
        rigid modes R, mass matrix M at pos_geo, lab velocity u (2N,), scheme).

        The unknowns are the hair dofs q (positions and angles), ξ and the
        tractions t.  Each Newton iteration solves the linearised step
        (``_newton_matrix``: the beams are eliminated, not the fluid, so no
        multi-right-hand-side solve with G is needed).  The no-slip and
        force-balance equations are linear, so after one full update they
        hold (to round-off) at every later iterate, and t follows from the
        updates: Newton on the beams with t eliminated exactly, the paper's
        (K_t + K_D) form (Eq. (A13)), with the same iterates.

        Start.  The first update is solved from the predictor with any
        tractions (zero), which leaves the same first iterate as a start
        from the predictor's consistent tractions.  It is taken in full,
        with no line search, when it is small (≤ FAST_START_MAX_UPDATE in H
        and rad), its path is clear of contact, and the residual after it is
        at most FAST_START_MAX_RESIDUAL of the fluid load.  That stands in
        for Armijo's test against the residual at the predictor, which this
        start never computes; the two are of the same size (0.4–1.4 times,
        in a one-off check at Fm = 1e-4 … 100 on the environments' swimmer),
        so the test is looser than Armijo's, and the line search of the
        later iterations is what globalises.  Otherwise the step starts again from the
        predictor with its consistent tractions (one LU of G) and the
        backtracking line search from the first iteration on."""
        topo = self.topo
        G, R, Mb = self._fluid(pos_geo, t_new)
        nr, N = R.shape[1], G.shape[0]
        clamp = self._clamp_angles(t_new)
        # velocity u = u0 + P_h B Δx_h with Δx_h = x_h − x_h^n
        # (``_velocity_operator``).  (Increments rather than positions keep
        # the fluid force free of the cancellation L G⁻¹ (B x_h − B x_h^n).)
        u0, Bv, scheme = self._velocity_operator(t_new, dt, pos0)
        hp = self.hpos_idx
        xh_old = self.pos.ravel()[hp]
        Lc = self._chain_load(pos_geo)  # (n_chain, 3 nh, 2 (nh + 1))
        MR = self._mkron(Mb, R)  # (M ⊗ I) R: the net force of t is MRᵀ t
        nd = self.ndof
        dpos, drot = self.dof_pos, self.dof_rot
        H = self.params.H

        def velocity(dxh, xi):
            u = u0 + R @ xi
            u[hp] += Bv @ dxh
            return u

        def evaluate(dxh, theta, xi, trac):
            pos = np.array(pos0)
            pos[topo.n_flag :] = (xh_old + dxh).reshape(-1, 2)
            Fint, kt = self._beam(pos, theta, clamp, tangent=False)
            fluid_h = self._apply_load(Lc, trac)
            res = np.empty(nd + nr)
            res[:nd] = Fint + fluid_h
            res[nd:] = MR.T @ trac
            if not np.all(np.isfinite(res)):
                raise SolverError(f"non-finite FSI residual at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
            return pos, res, kt, fluid_h

        def merit(res):
            # forces [μλ/T] and moments/H, in one 2-norm
            r = res.copy()
            r[drot] /= H
            return float(np.linalg.norm(r))

        def update_size(dw):
            dd = dw[:nd].reshape(-1, 3)
            return max(np.abs(dd[:, :2]).max() / H, np.abs(dd[:, 2]).max())

        def contact_step(pos, dw):
            """The largest fraction of the update dw whose path from pos meets no contact."""
            if self.contact is None:
                return 1.0
            dpos_n = np.zeros_like(pos)
            dpos_n[topo.n_flag :] = dw[:nd].reshape(-1, 3)[:, :2]
            return self.contact.safe_step(pos, dpos_n)

        dxh = pos0[topo.n_flag :].ravel() - xh_old
        theta = np.array(theta0)
        pos, res, kt, fluid_h = evaluate(dxh, theta, np.zeros(nr), np.zeros(N))
        newton = self._newton_matrix(kt(), G, Lc, Bv, R, MR, t_new)
        self.nlu += 1
        self.njacobian += 1
        # the first update from zero tractions (the no-slip residual −u)
        dw, dtr = newton(res, -velocity(dxh, np.zeros(nr)))
        if not (np.all(np.isfinite(dw)) and np.all(np.isfinite(dtr))):
            raise SolverError(f"non-finite Newton update at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        self.nnewton += 1
        u1 = update_size(dw)
        fast = u1 <= FAST_START_MAX_UPDATE and contact_step(pos, dw) >= 1.0
        if fast:
            trial = (dxh + dw[dpos], theta + dw[drot], dw[nd:], dtr)
            out = evaluate(*trial)
            # Armijo's test with the fluid load in place of the residual at
            # the predictor, which is not computed (the two are of one size)
            fast = merit(out[1]) <= FAST_START_MAX_RESIDUAL * merit(np.concatenate([out[3], np.zeros(nr)]))
        if fast:
            dxh, theta, xi, trac = trial
            pos, res, kt, fluid_h = out
            hist_upd, fresh = [u1], [True]
        else:
            # the start from the predictor's consistent tractions: ξ from the
            # force balance alone, t = G⁻¹ u; the first Newton iteration then
            # reuses the matrix just built (it is the one it would build)
            self.nslow_start += 1
            lu = self._lu_G(G, t_new)
            Tx = sla.lu_solve(lu, np.column_stack([velocity(dxh, np.zeros(nr)), R]), check_finite=False)
            xi = np.linalg.solve(MR.T @ Tx[:, 1:], -(MR.T @ Tx[:, 0])) if nr else np.zeros(0)
            trac = Tx[:, 0] + Tx[:, 1:] @ xi
            pos, res, kt, fluid_h = evaluate(dxh, theta, xi, trac)
            hist_upd, fresh = [], []
        # round-off scale of the fluid force L t: the tractions and the first
        # update's change through |L|
        fluid_scale = self._apply_load(np.abs(Lc), np.abs(trac) + np.abs(dtr)).max()
        hist_res = []
        converged = False
        last_alpha = 1.0
        reuse_first = not fast  # the slow start's first iteration uses the matrix built above
        for it in range(1, self.newton_max_iter + 1):
            # residual tolerance: relative to the fluid load, plus the
            # round-off floor of the internal force (an axial force EA·ε
            # carries an absolute error ~ EA·eps from the chord length)
            fscale = max(np.abs(fluid_h).max(), np.abs(res[nd:]).max(initial=0.0), 1e-300)
            floor = self._res_floor + 16.0 * _EPS * fluid_scale
            rabs = np.abs(res).max()
            hist_res.append(rabs / fscale)
            # the next update, predicted from the convergence so far: after a
            # full Newton step quadratic (u_{k+1} ≈ u_k³/u_{k-1}²); after a
            # full step on a reused Jacobian linear with the observed rate
            # ρ = u_k/u_{k-1} (the remaining error ≈ u_k ρ/(1 − ρ))
            pred = np.inf
            if len(hist_upd) >= 2 and hist_upd[-2] > 0 and last_alpha == 1.0:
                if fresh[-1]:
                    pred = hist_upd[-1] ** 3 / hist_upd[-2] ** 2
                else:
                    rho = hist_upd[-1] / hist_upd[-2]
                    pred = hist_upd[-1] * rho / (1.0 - rho) if rho < 1.0 else np.inf
            if hist_upd and (hist_upd[-1] < self.newton_tol or pred < 0.1 * self.newton_tol):
                if rabs <= self.newton_tol * fscale + floor:
                    converged = True
                    break
                # round-off limited: the update is at machine precision and
                # the residual, though above the floor estimate, is small
                if max(hist_upd[-1], pred if np.isfinite(pred) else 0.0) < ROUNDOFF_UPDATE and rabs <= ROUNDOFF_RESIDUAL * fscale:
                    converged = True
                    break
            # the Newton matrix: refactorised on the first iteration, after a
            # line search that cut the step, or when the last iteration on the
            # reused matrix shrank the update by less than CHORD_MAX_RATE;
            # else the last factors are reused (a chord step: the beam tangent
            # changes little within a step, and the fluid part is exact)
            refresh = reuse_first or last_alpha < 1.0 or self._chord_policy(hist_upd, fresh)
            if refresh and not reuse_first:
                newton = self._newton_matrix(kt(), G, Lc, Bv, R, MR, t_new)
                self.nlu += 1
                self.njacobian += 1
            reuse_first = False
            dw, dtr = newton(res)
            if not (np.all(np.isfinite(dw)) and np.all(np.isfinite(dtr))):
                raise SolverError(f"non-finite Newton update at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
            self.nnewton += 1
            # globalisation: backtracking on the residual norm (Armijo).  The
            # axial stiffness makes the Newton model of a large rotation
            # poor (a rotated node stretches its element to second order),
            # so a full step can overshoot far from the solution.
            m0 = merit(res)
            # start the line search short of the first contact on the path
            alpha = contact_step(pos, dw)
            if not alpha > 0.0:
                raise ConvergenceError(f"Newton update at t={t_new:.6g} T runs straight into contact",
                                       t=t_new, Fm=self.Fm, params=self.params)
            for _ls in range(NEWTON_MAX_HALVINGS + 1):
                trial = (dxh + alpha * dw[dpos], theta + alpha * dw[drot], xi + alpha * dw[nd:], trac + alpha * dtr)
                try:
                    out = evaluate(*trial)
                    m1 = merit(out[1])
                except FloatingPointError:  # a closed gap (cannot happen inside the safe step)
                    out, m1 = None, np.inf
                if m1 <= (1.0 - 1e-4 * alpha) * m0 or (_ls == NEWTON_MAX_HALVINGS and out is not None):
                    break
                if not refresh:
                    break  # a reused matrix that does not descend: refactorise rather than backtrack
                alpha *= 0.5
            if out is None:
                raise ConvergenceError(f"Newton line search at t={t_new:.6g} T found no update clear of contact",
                                       t=t_new, Fm=self.Fm, params=self.params)
            if not refresh and not m1 <= (1.0 - 1e-4 * alpha) * m0:
                last_alpha = 0.0  # discard the chord update; the next iteration refactorises
                hist_res.pop()
                continue
            dxh, theta, xi, trac = trial
            pos, res, kt, fluid_h = out
            last_alpha = alpha
            fresh.append(refresh)
            hist_upd.append(alpha * update_size(dw))
        if not converged:
            raise ConvergenceError(
                f"Newton did not converge in {self.newton_max_iter} iterations at t={t_new:.6g} T "
                f"(Fm={self.Fm}, steps_per_cycle={self.steps_per_cycle}): last update {hist_upd[-1] if hist_upd else float('nan'):.3g}, "
                f"relative residual {hist_res[-1]:.3g}, tolerance {self.newton_tol}",
                t=t_new,
                Fm=self.Fm,
                updates=hist_upd,
                residuals=hist_res,
                params=self.params,
            )
        self.last_newton = (hist_upd, fresh)  # the step's updates and which used a fresh matrix (diagnostics)
        # the iteration that confirmed convergence did not solve: count solves
        its = len(hist_upd)
        if not (np.all(np.isfinite(trac)) and np.all(np.isfinite(pos)) and np.all(np.isfinite(theta))):
            raise SolverError(f"non-finite FSI state at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        return pos, theta, trac, xi, its, R, Mb, velocity(dxh, xi), scheme

    def _newton_block_index(self, n):
        """Flat indices into an (n, n) matrix of each chain's hair-velocity
        rows × its traction columns, (n_chain, 2 nh, 2 (nh + 1)) raveled
        (cached per n)."""
        if self._nb_idx[0] != n:
            nc, lpos = self.n_chain, self._chain_lpos
            rows = self.hpos_idx.reshape(nc, len(lpos))
            self._nb_idx = (n, (rows[:, :, None] * n + self._chain_cols[:, None, :]).ravel())
        return self._nb_idx[1]

    def _newton_matrix(self, Kt, G, Lc, Bv, R, MR, t_new):
        """The Newton update as a function of the residual, for the beam
        tangent Kt (ndof, ndof) and the frozen fluid geometry.

        The linearised step is
            K δq + L δt = −r_q,   G δt − P_h B E δq − R δξ = 0,   MRᵀ δt = −r_ξ
        (E picks the hair positions out of q).  Eliminating the beams,
        δq = −K⁻¹ (r_q + L δt), leaves the fluid-sized system
            [G + P_h B E K⁻¹ L   −R] [δt]   [−P_h B E K⁻¹ r_q]
            [MRᵀ                  0] [δξ] = [−r_ξ           ]
        (2N + n_ξ unknowns).  This is the same update as the paper's
        condensed (K_t + K_D) form (Eq. (A13)) without the solve
        G⁻¹ [P_h B, R, u0] with 2 n_hn + n_ξ + 1 right-hand sides, which was
        the largest cost of a step.  K couples the dofs of one chain (a
        hair side) only, unless a contact pair joins two chains: Kt is then
        given dense (ndof, ndof) and K⁻¹ comes from one dense LU, else as
        the chains' blocks (n_chain, 3 nh, 3 nh)."""
        N, nr, nd = G.shape[0], R.shape[1], self.ndof
        nc, m = Lc.shape[0], Lc.shape[1]
        hp, cols, lpos = self.hpos_idx, self._chain_cols, self._chain_lpos
        if not (np.all(np.isfinite(Kt)) and np.all(np.isfinite(Lc))):
            raise SolverError(f"non-finite FSI Jacobian at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        C = np.empty((N + nr, N + nr))
        C[:N, :N] = G
        C[:N, N:] = -R
        C[N:, :N] = MR.T
        C[N:, N:] = 0.0
        if Kt.ndim == 3:  # the chains' blocks: one small inverse per chain
            try:
                Kinv = np.linalg.inv(Kt)
            except np.linalg.LinAlgError as exc:
                raise SolverError(f"FSI beam tangent is singular at t={t_new:.6g} T: {exc}", t=t_new, Fm=self.Fm) from exc
            Y = Kinv @ Lc  # K⁻¹ L, chain by chain (nc, m, q)
            D = (Bv @ Y[:, lpos, :].reshape(2 * self.n_hn, -1)).reshape(nc, len(lpos), -1)
            # the hair rows × the chain's traction columns (distinct (row, column) pairs)
            idx = self._newton_block_index(N + nr)
            C.ravel()[idx] += D.ravel()
            finite = bool(np.all(np.isfinite(D)))  # (G is checked where it is built; R and MR are geometry)

            def k_solve(r):
                return (Kinv @ r.reshape(nc, m, 1)).reshape(-1)

            def l_apply(t):
                return self._apply_load(Lc, t)
        else:  # contact joins chains: K⁻¹ from a dense LU
            self.ncoupled += 1
            Ld = np.zeros((nd, N))
            Ld[np.arange(nd).reshape(nc, m)[:, :, None], cols[:, None, :]] = Lc
            try:
                lu_k = sla.lu_factor(Kt, check_finite=True)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise SolverError(f"FSI beam tangent LU failed at t={t_new:.6g} T: {exc}", t=t_new, Fm=self.Fm) from exc
            cs = self._load_col_set
            Y = sla.lu_solve(lu_k, Ld[:, cs], check_finite=False)
            C[np.ix_(hp, cs)] += Bv @ Y[self.dof_pos]

            def k_solve(r):
                return sla.lu_solve(lu_k, r, check_finite=False)

            def l_apply(t):
                return Ld @ t
            finite = bool(np.all(np.isfinite(C)))
        if not finite:
            raise SolverError(f"non-finite FSI Jacobian at t={t_new:.6g} T (Fm={self.Fm})", t=t_new, Fm=self.Fm, params=self.params)
        try:
            # LU of Cᵀ: the transpose of a C-ordered array is Fortran-ordered,
            # so LAPACK factorises it in place; solves then use trans=1
            # (one copy of C saved: 1.76 against 2.67 ms at 389², one core)
            lu_c = sla.lu_factor(C.T, overwrite_a=True, check_finite=False)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise SolverError(f"FSI Jacobian LU failed at t={t_new:.6g} T: {exc}", t=t_new, Fm=self.Fm) from exc
        dpos = self.dof_pos

        def solve(res, res_fluid=None):
            """(δq and δξ (ndof + n_ξ,), δt (2N,)) for the residual (beam
            dofs, force balance) and, if given, the no-slip residual
            G t − u (2N,)."""
            rq, rx = res[:nd], res[nd:]
            rhs = np.zeros(N + nr)
            rhs[hp] = -(Bv @ k_solve(rq)[dpos])
            if res_fluid is not None:
                rhs[:N] -= res_fluid
            rhs[N:] = -rx
            s = lu_solve_factors(lu_c, rhs)
            return np.concatenate([-k_solve(rq + l_apply(s[:N])), s[N:]]), s[:N]

        return solve

    # -- cycles --------------------------------------------------------------
    def tip_displacement(self) -> np.ndarray:
        """(n_hairs·2, 2) displacement [λ] of each hair tip from where the
        rigid hair's tip would be now, in the root's frame (components along
        the local flagellum tangent and normal), ordered (hair, side)."""
        rig = self.rigid_positions(self.t)
        d = self.pos[self.tips] - rig[self.tips]
        _, _, th, _ = root_frames(self.params, self.topo, self.t)
        th = np.repeat(th, 2)
        c, s = np.cos(th), np.sin(th)
        return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)

    def tip_deflection(self) -> float:
        """Largest distance [λ] of a hair tip from the rigid hair's tip now."""
        return float(np.hypot(*self.tip_displacement().T).max())

    def run_beat(self, keep_snapshots: bool = False):
        """Advance one whole beat of ``steps_per_cycle`` grid steps from the
        current state (which must sit on a grid point) and return its
        ``periodic.BeatRecord``: per-step U, V, Ω, power (values at the end
        of each step), Newton iterations and the hair-tip statistics."""
        S = self.steps_per_cycle
        t_end = self._snap(self.t + 1.0)
        rec = np.zeros((4, S))
        its = np.zeros(S, dtype=int)
        snaps = np.zeros((S,) + self.pos.shape) if keep_snapshots else None
        defl = 0.0
        strain = 0.0
        dsum = np.zeros((self.tips.size, 2))
        for k in range(S):
            r = self.step(t_end if k == S - 1 else None)
            strain = max(strain, self.axial_strain())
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

    def axial_strain(self, pos=None, theta=None, t=None) -> float:
        """Largest axial (Lagrange) strain |ε| = |P|/EA of any hair element,
        paper Eq. (A2) with the corotational element (``beam.py``), at the
        current state or at given node positions, angles and time."""
        pos = self.pos if pos is None else pos
        theta = self.theta if theta is None else theta
        t = self.t if t is None else t
        nf = self.topo.n_flag
        a, b = self.he_a, self.he_b
        clamp = self._clamp_angles(t)
        th_a = np.where(self.he_first, clamp[self.he_hair, self.he_side], theta[np.maximum(a - nf, 0)])
        z = np.zeros(a.size)
        _, _, P, _, _ = element_state(pos[a], pos[b], th_a, theta[b - nf], self.l0, z, z, z, self.EA, self.EI)
        return float(np.abs(P / self.EA).max())

    def cycle(self, progress: bool = False, keep_snapshots: bool = False, *, method: str | None = None,
              state: FSIState | None = None) -> FSICycleResult:
        """The periodic gait and its cycle averages.

        ``method`` (default: the solver's ``cycle_method``):

        * "periodic": the fixed point of the one-beat map, Anderson-accelerated
          (``flagenv.physics.periodic``), from straight hairs at t = 0 or from
          ``state``'s hair state; converged when the hair state after a beat
          equals the one before to ``state_tol`` (positions in H, angles in
          rad).  Reports the beats used, the final state residual and the
          estimated leading eigenvalue of the beat map.
        * "march": beat after beat from straight hairs (or ``state``) until
          the cycle-averaged U settles (the cycle-to-cycle rule of
          ``cycle_rtol`` / ``cycle_atol``); the state residual of the last
          beat is reported too.
        """
        method = self.cycle_method if method is None else method
        if method not in CYCLE_METHODS:
            raise ValueError(f"method={method!r} is not one of {CYCLE_METHODS}")
        p = self.params
        t0 = time.perf_counter()
        if state is None:
            self.reset(0.0)
        else:
            self.set_state(state)
            self.t = 0.0 if abs(state.t - round(state.t)) < 1e-12 else self.t
            if self.t != 0.0:
                raise ValueError(f"cycle(state=...) needs a state at a whole beat, got t={state.t}")
        bar = None
        fallback = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=self.max_cycles, desc=f"FSI Fm={self.Fm:g} beats", leave=False)
        phi = BeatMap(self, keep_snapshots=keep_snapshots, progress=bar)
        x0 = state_vector(self)
        try:
            if method == "periodic":
                sol = anderson_fixed_point(phi, x0, tol=self.state_tol, max_beats=self.max_cycles,
                                           depth=self.anderson_depth, feasible=phi.feasible)
                converged = sol.converged
                if self.periodic_fallback:
                    sol, fallback = self._periodic_fallback(phi, x0, sol)
                    converged = sol.converged
            else:
                sol = self._march_U_rule(phi, x0)
                converged = sol.converged
        finally:
            if bar is not None:
                bar.close()
        rec = sol.record
        U_cycles = np.array(sol.U_beats)
        finite = U_cycles[np.isfinite(U_cycles)]
        change = float(abs(finite[-1] - finite[-2])) if finite.size >= 2 else float("nan")
        its_all = np.concatenate([r.newton_iterations for r in phi.records])
        lam = sol.leading_eigenvalue
        rho = float(abs(lam))
        # Anderson (like Newton) converges to a fixed point of Φ whether or not
        # the beat map contracts there: |λ| > 1 is a periodic gait that
        # marching would leave (seen at Fm = 100, H* = 1/8, Nm = 8, A* = 0.1:
        # |λ| ≈ 1.12, and the residual of beats marched on from it grows
        # about 7 % a beat; marching from straight hairs settles on another
        # gait, U 1.4e-4 λ/T away)
        # (with the periodic fallback on, such a gait has been marched on from)
        unstable = bool(method == "periodic" and converged and rho > 1.0 and fallback is None)
        if unstable:
            warnings.warn(
                f"FSI periodic gait at Fm={self.Fm} ({p}) has an estimated leading eigenvalue |λ| = {rho:.3f} > 1: "
                "it is a periodic solution that marching would leave, not the attractor; periodic_fallback=True "
                "(the default) or cycle_method='march' finds the stable gait", RuntimeWarning, stacklevel=2)
        counters = {
            "nassemble": self.nassemble, "nlu": self.nlu, "nsteps": self.nsteps, "nsubsteps": self.nsubsteps,
            "nnewton": self.nnewton, "beats": int(phi.beats), "state_residual": float(sol.residual),
            "state_tol": self.state_tol, "leading_eigenvalue": rho,
            "leading_eigenvalue_arg": float(np.angle(lam)) if np.isfinite(rho) else float("nan"),
            "settling_beats": float(sol.settling_beats) if np.isfinite(rho) else float("nan"),
            "cycle_method": method, "restarts": int(sol.restarts), "pulled_back": int(sol.pulled_back),
            "gait_unstable": unstable,
            "fallback": None if fallback is None else fallback["why"],
            **({} if fallback is None else {"periodic_" + k: v for k, v in fallback.items() if k != "why"}),
            "axial_strain_max": float(rec.axial_strain_max),
            **({"min_gap": float(self.min_gap)} if math.isfinite(self.min_gap) else {}),
        }
        res = FSICycleResult(
            params=p,
            U=float(rec.U_t.mean()),
            V=float(rec.V_t.mean()),
            Omega=float(rec.Omega_t.mean()),
            power=float(rec.power_t.mean()),
            U_t=rec.U_t.copy(),
            V_t=rec.V_t.copy(),
            Omega_t=rec.Omega_t.copy(),
            power_t=rec.power_t.copy(),
            wall_time_s=time.perf_counter() - t0,
            counters=counters,
            Fm=self.Fm,
            Fm_bottom=self.Fm_bottom,
            cycles=int(phi.beats),
            converged=bool(converged),
            cycle_change=change,
            U_cycles=U_cycles,
            newton_iterations_max=int(its_all.max()),
            newton_iterations_mean=float(its_all.mean()),
            steps_per_cycle=self.steps_per_cycle,
            dt=self.dt,
            EI=self.EI_rows[0],
            EA=self.EA_rows[0],
            tip_deflection_max=rec.tip_deflection_max,
            tip_deflection_mean=rec.tip_deflection_mean,
            snapshots=rec.snapshots,
            axial_strain_max=rec.axial_strain_max,
            state=state_from_vector(self, sol.x, 0.0),
            state_residual=float(sol.residual),
            leading_eigenvalue=rho,
            method=method,
        )
        if not converged and self.strict:
            what = ("the hair state did not become periodic" if method == "periodic" else "cycle-averaged U did not settle")
            raise ConvergenceError(
                f"{what} in {phi.beats} beats (Fm={self.Fm}, {p}): state residual {sol.residual:.3g} "
                f"(tol {self.state_tol:g}), last |dU| {change:.3g} λ/T, U per beat {np.round(U_cycles, 7).tolist()}",
                result=res,
                U_cycles=U_cycles.tolist(),
                Fm=self.Fm,
                params=p,
            )
        return res

    def _periodic_fallback(self, phi, x0, sol):
        """The periodic solve's result, or a march with the same state
        criterion (``march_fixed_point``, up to max_cycles more beats) where
        the Anderson solve (``sol``) is no answer: a converged gait with
        |λ| > 1 (periodic but unstable: Anderson converges to fixed points of
        Φ whether or not Φ contracts there, seen at Fm = 100) is left by
        marching on from it, kicked by FALLBACK_KICK along its residual
        Φ(x) − x (mostly the slowest modes, the unstable one among them); a
        solve that did not converge is replaced by marching from straight
        hairs (x0).  Marching converges only to a gait that attracts.
        Returns (result, None) or (the march's result, a dict of why and the
        periodic solve's U, beats, residual and |λ|)."""
        rho = float(abs(sol.leading_eigenvalue))
        if sol.converged and not rho > 1.0:
            return sol, None
        info = {"U": float(sol.record.U), "beats": int(sol.beats), "residual": float(sol.residual), "eigenvalue": rho}
        if sol.converged:
            g = sol.fx - sol.x
            start = sol.x + FALLBACK_KICK * g / max(float(np.abs(g).max()), 1e-300)
            if not phi.feasible(start):
                start = sol.fx
            info["why"] = f"periodic gait unstable (|λ| = {rho:.3f}): marched on from it"
        else:
            start = x0
            info["why"] = "periodic solve did not converge: marched from straight hairs"
        march = march_fixed_point(phi, start, tol=self.state_tol, max_beats=self.max_cycles)
        return march, info

    def _march_U_rule(self, phi, x0):
        """March beat after beat until the cycle-averaged U changes by at most
        max(cycle_rtol |U|, cycle_atol) between beats (at least min_cycles)."""
        x = x0
        Us, res = [], []
        converged = False
        while True:
            fx, rec = phi(x)
            Us.append(rec.U)
            res.append(float(np.abs(fx - x).max()))
            if len(Us) >= max(2, self.min_cycles) and abs(Us[-1] - Us[-2]) <= max(self.cycle_rtol * abs(Us[-1]), self.cycle_atol):
                converged = True
                break
            if len(Us) >= self.max_cycles:
                break
            x = fx
        ratios = [b / a for a, b in zip(res[:-1], res[1:]) if a > 0][-5:]
        lam = complex(float(np.exp(np.mean(np.log(ratios))))) if ratios else complex("nan")
        return FixedPointResult(x=x, fx=fx, residual=res[-1], residuals=res, beats=len(res), converged=converged,
                                record=rec, method="march", leading_eigenvalue=lam,
                                eigenvalue_source="ratio of successive residuals (last 5)", U_beats=Us)
