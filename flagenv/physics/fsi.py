"""Flexible mastigonemes: Euler–Bernoulli beams coupled implicitly to the
Stokeslet fluid (paper Appendix, Eqs. (A1)–(A14)).

``FlexibleFSI`` is the public face of the solver, with its state API and
its results; the pieces live in their own modules, after scipy's
``OdeSolver`` and ``root`` (a problem, a stepper, a driver, each with its
status and work counters):

=========================  ===============================================  ==========================
module                     what it holds                                    paper
=========================  ===============================================  ==========================
``fsi_problem``            the discrete problem: ``FluidOperator`` (the     (A1)–(A3), (A6)–(A8) beams;
                           single-layer G of ``RigidBEM`` in free space,    (A9)–(A10) fluid; (A11)–(A12)
                           of ``channel.ChannelBEM`` between walls: the     load; (A13) no-slip; (A14)
                           seam for a domain's boundaries), the hair        the condensed tangent;
                           mesh, the rows' rigidities, the beams' F_int     "Dimensional analysis" (Fm)
                           and K_t with contact, the load L, the step's
                           residual (``StepSystem``) and its condensed
                           Newton matrix
``fsi_newton``             the Newton solve of a step: the fast start,      (A14) solved by Newton with
                           the chord policy, the line search, and the       the consistent tangent
                           ``LinearSolver`` interface (``DenseLU``)
``fsi_integrator``         the stepper that owns the state: predictor,      (A13)'s U = A Δd/Δt, here
                           BDF2 on the root-frame shape, the time grid,     BDF2 on the root-frame
                           step halving; ``step``/``advance``/``run_beat``  shape ("Velocity")
``fsi_periodic``           the periodic-state solve: Anderson on the beat   no equation: the cycle
                           map, the stability estimate (|λ| of Φ), the      averages of Fig. 6, here
                           fallback to marching; ``FSICycleResult``         at the beat map's fixed point
``contact``                the steric barrier between elements              (not in the paper)
``fsi_drag``               the positivity of the discrete drag M G⁻¹ after  (A10)–(A11): G and M
                           a failed step (``DiscreteDragError``)
``fsi_state``              the state (``FSIState``) and its rescaling in H
``periodic``               the fixed-point algorithms and the beat map
=========================  ===============================================  ==========================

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

Velocity (``fsi_integrator.FSIStepper.velocity_operator``).  The flagellum's nodes move with their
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
same frames; ``"euler-absolute"`` is the earlier scheme (paper Eq. (A13)),
backward Euler on every node's body-frame position,
u = (X_{n+1} − X_n)/Δt (also for the flagellum), which in the rigid limit
errs at O(Δt²) in the velocity amplitude and lags by Δt/2.  Measured Δt
errors: ``scripts/bench_fsi_speed.py``.

Load (``fsi_problem.FSIProblem.chain_load``).  L maps the nodal tractions to the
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
form (K_t + K_D) Δd = −F_int (Eq. (A14)) with the drag stiffness

    K_D = L G⁻¹ P_h B                        (paper Eq. (A13): A (M⊗I) G⁻¹ A/Δt)

plus the swimming unknowns and their force balance.  Each Newton iteration
solves this linearised system, but not in this form: forming K_D takes a
solve with G for every hair dof (2 n_hn + n_ξ + 1 right-hand sides), which
was the largest cost of a step.  ``FSIProblem.newton_matrix`` eliminates the beams
instead, δq = −K⁻¹(r_q + L δt), with K the beam tangent, block-diagonal per
hair side (a chain of 3 nh dofs; a contact pair joining two chains makes it
dense), and solves one (2N + n_ξ)-sized system for δt and δξ: the same
update, at about the cost of one LU of the fluid's size.  The tractions then
follow from the updates (the no-slip equation is linear), so G itself is
factorised only when a step's first update cannot be taken in full
(``fsi_newton.NewtonSolver.solve``, "Start").

Fluid geometry.  G, M and R depend on the configuration.  They are built
ONCE PER STEP, at a predicted configuration X*: the flagellum at t_{n+1}
(prescribed, so exact) and each hair's shape, written in its root's frame,
extrapolated linearly from t_{n-1} and t_n and placed on the root's frame at
t_{n+1}.  The paper evaluates K_D at the start-of-step configuration ("K_D^t",
Eq. (A13)); the predictor costs the same, is exact for rigid hairs (Fm → 0),
so the rigid limit reproduces ``RigidBEM`` on the same geometry, and for
flexible hairs leaves an O(Δt²) geometry error.  Its constant is not small:
measured at Fm = 1 (coarse mesh, backward Euler on absolute positions, the
earlier scheme) the predictor's U differed from the fully implicit one by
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
(``quadratic_start``, default on; ``FSIStepper.predict``), not from the fluid
geometry's linear prediction: the first update is smaller and a step takes
4.3 / 4.0 / 3.0 iterations instead of 6.5 / 6.4 / 4.3 at Fm = 0.1 / 1 / 10
on the environments' swimmer (``bench_fsi_speed.py --against 2969b3e``),
with the same answer (the equations do not involve the start; U moved by
≤ 1.1e-13 λ/T).  The Newton matrix is built in a buffer the problem
keeps (no fresh allocation per step) and factorised there in place as its
transpose (a C-ordered array read in Fortran order), which saves LAPACK's
wrapper a copy.  The step's small sweeps (the contact tests, the chain
load, the hair velocity, Newton's update norms) run compiled
(``_fsi_numba``, ``_contact_numba``), each the numpy form's arithmetic in
its order, so the numbers are the same to the last bit
(``docs/speed.md``, "The FSI step").  Each update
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
with the step, time, update and residual history, or ``DiscreteDragError``
where the discrete drag at the step's fluid geometry is not positive
(``fsi_drag``, checked only then; a non-positive dissipated power raises it
too).  Every solve is checked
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
acceleration (``fsi_periodic``, ``periodic``), from straight hairs at t = 0:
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
(at least ``min_cycles``), a rule which a slow drift of the
hair state passes.  Not converging raises ``ConvergenceError`` unless
``strict=False``, which returns the result with ``converged=False``.  The
cycle average is the mean over the beat's steps of the values at t_{n+1}.
"""
from __future__ import annotations

import numpy as np

from .contact import STIFFNESS
from .errors import ConvergenceError, NearContactError, SolverError
from .fsi_integrator import (BDF2_MAX_RATIO, CONTACT_EXTRA_DEPTH, FLUID_GEOMETRIES, INTEGRATORS,
                             PREDICTOR_MIN_GAP, AdvanceResult, FSIStepper, NodeRate, StepResult)
from .fsi_newton import (CHORD_MAX_MORE, CHORD_MAX_RATE, CHORD_MAX_UPDATE, FAST_START_MAX_RESIDUAL,
                         FAST_START_MAX_UPDATE, NEWTON_MAX_HALVINGS, ROUNDOFF_RESIDUAL, ROUNDOFF_UPDATE, DenseLU,
                         LinearSolver, NewtonSolver)
from .fsi_periodic import CYCLE_METHODS, FALLBACK_KICK, BeatBudgetError, BeatProgress, FSICycleResult, PeriodicGaitSolver
from .fsi_problem import (FM_MAX, FM_MIN, FluidOperator, FSIProblem, PredictorContact,
                          bending_rigidity, check_int, check_number, fluid_operator)
from .fsi_state import FSIState, rescale_height
from .beam import LOADS
from .bem import body_to_lab
from .geometry import body_state
from .linsolve import FSI_LINEAR_CHOICES, fsi_linear_solver
from .params import SwimmerParams
from .periodic import anderson_fixed_point

# FSI time steps per beat by default: BDF2 at 64 is within 5.0e-5 λ/T of 256 at the envs' swimmer, Fm = 1
# (2.1e-4 at 32; README, "time step"); the envs, the tables and the benchmarks all default to it
STEPS_PER_CYCLE = 64

_PredictorContact = PredictorContact  # (the name before the split)
_NodeRate = NodeRate

# the names importable from here, as before the split (their homes: the parts' modules)
__all__ = [
    "FlexibleFSI", "FSICycleResult", "StepResult", "AdvanceResult", "STEPS_PER_CYCLE", "bending_rigidity",
    "FM_MIN", "FM_MAX", "FLUID_GEOMETRIES", "INTEGRATORS", "CYCLE_METHODS", "BDF2_MAX_RATIO",
    "CHORD_MAX_UPDATE", "CHORD_MAX_RATE", "CHORD_MAX_MORE", "FAST_START_MAX_UPDATE", "FAST_START_MAX_RESIDUAL",
    "ROUNDOFF_UPDATE", "ROUNDOFF_RESIDUAL", "NEWTON_MAX_HALVINGS", "FALLBACK_KICK", "CONTACT_EXTRA_DEPTH",
    "PREDICTOR_MIN_GAP", "FluidOperator", "fluid_operator", "LinearSolver", "DenseLU", "FSIProblem",
    "NewtonSolver", "FSIStepper", "PeriodicGaitSolver", "BeatBudgetError", "BeatProgress", "ConvergenceError",
    "NearContactError", "SolverError",
]


class _Part:
    """An attribute of ``FlexibleFSI`` held by one of its parts (read and
    written through)."""

    def __init__(self, part: str, name: str | None = None):
        self.part, self.name = part, name

    def __set_name__(self, owner, name):
        self.name = self.name or name

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        return getattr(getattr(obj, self.part), self.name)

    def __set__(self, obj, value):
        setattr(getattr(obj, self.part), self.name, value)


class FlexibleFSI:
    """Flagellum with flexible mastigonemes: implicit beam–Stokeslet FSI.

    The face of the solver's parts (module docstring): ``problem``
    (``fsi_problem.FSIProblem``), ``newton`` (``fsi_newton.NewtonSolver``),
    ``stepper`` (``fsi_integrator.FSIStepper``, which owns the state) and
    ``gait`` (``fsi_periodic.PeriodicGaitSolver``).

    Args:
        params: the swimmer (must have hairs: H > 0, Nm > 0).
        Fm: flexibility number, 12 μ k A ω H³/(E h³) (> 0; Fm → 0 is rigid,
            use ``RigidBEM`` for exactly rigid hairs), of both rows, or of
            the upper row (s > 0) when ``Fm_bottom`` is given.
        Fm_bottom: the lower row's flexibility number (the two rows
            switched apart; default None, the same as Fm).  The rows may
            differ in height too (``params.H_top`` / ``H_bottom``, both > 0):
            each row's Fm is then of its own height, Fm = μ k A ω H_row³/EI.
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
        max_beats: the most beats one ``cycle()`` runs in all, the periodic
            fallback's included (default None: no budget beyond
            max_cycles per phase); past it ``cycle()`` stops with
            ``errors.BeatBudgetError`` (one line: the beats, the last
            U and the state residual), or with ``strict=False`` returns the
            last beat's result, not converged.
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
            (default; ``FSIStepper.predict``), not from the fluid geometry's
            linear prediction.  The step's answer is the same to
            ``newton_tol``; only the iterations differ.

        contact: the steric barrier between non-neighbouring elements
            (default on; ``contact.py``); contact_delta: its range δ [λ]
            (default max(0.05 H, 0.4/n_per_wavelength)); contact_stiffness: k_c (κ = k_c μωA/δ).
        integrator: "bdf2" (default), "euler" (backward Euler on the
            root-frame shape) or "euler-absolute" (backward Euler on the
            body-frame positions, paper Eq. (A13)); module docstring,
            "Velocity".
        fluid_load: "hermite" (default: the load integrated against the
            beam's shape functions, moments included) or "linear" (the
            paper's A (M ⊗ I), no moments); module docstring, "Load".
        linear: the Newton matrix's linear solver (``linsolve.
            fsi_linear_solver``): "lu" a fresh LU of every Newton matrix,
            "reuse" ``linsolve.ReusedLU`` (the LU of an earlier Newton matrix,
            kept across iterations and steps in float32, preconditions FGMRES
            on the new one, refactorised when a solve needs more than
            ``linsolve.FSI_STALE_ITERS`` iterations), or "auto" (default):
            "reuse" from ``linsolve.FSI_REUSE_MIN_UNKNOWNS`` (5,000) unknowns
            (2 N_nodes + the rigid modes) on, where it measured faster, "lu"
            below, so the shipped scenes keep the LU path.  Bound: every reuse-path solve
            stops at ‖b − C x‖₂ ≤ 1e-12 ‖b‖₂ (recomputed from C; a solve
            that misses it is finished by a fresh LU), so each Newton update
            differs from the LU path's by at most ‖C⁻¹‖₂ · 1e-12 ‖b‖₂ plus
            the LU's own round-off; the step is accepted by the same
            nonlinear test on the true residual, so both paths return steps
            converged to ``newton_tol``, and U agrees to 1e-10 λ/T over a
            beat (``tests/physics/test_fsi_reuse.py``).

    Counters (scipy-style), summed from the parts: ``nassemble`` G
    assemblies, ``nlu`` LU factorisations (of G and of the Newton matrix),
    ``njacobian`` Newton-matrix LUs, ``nsteps`` steps, ``nbdf2`` of them by
    BDF2, ``nnewton`` Newton iterations; ``status`` holds them all.
    """

    # the problem's
    params = _Part("problem")
    bem = _Part("problem")
    topo = _Part("problem")
    periodic = _Part("problem")
    swimming = _Part("problem")
    contact = _Part("problem")
    n_hn = _Part("problem")
    ndof = _Part("problem")
    he_a = _Part("problem")
    he_b = _Part("problem")
    he_first = _Part("problem")
    he_side = _Part("problem")
    he_hair = _Part("problem")
    he_dofs = _Part("problem")
    l0 = _Part("problem")
    hpos_idx = _Part("problem")
    dof_pos = _Part("problem")
    dof_rot = _Part("problem")
    tips = _Part("problem")
    n_chain = _Part("problem")
    _chain_cols = _Part("problem")
    Fm = _Part("problem")
    Fm_bottom = _Part("problem")
    EI = _Part("problem")
    EA = _Part("problem")
    EI_rows = _Part("problem")
    EA_rows = _Part("problem")
    thickness_ratio = _Part("problem")
    axial_floor = _Part("problem")
    fluid_load = _Part("problem")
    nassemble = _Part("problem")
    ncoupled = _Part("problem")
    # the stepper's (the state among them)
    t = _Part("stepper")
    pos = _Part("stepper")
    theta = _Part("stepper")
    _prev = _Part("stepper")
    _prev_dt = _Part("stepper")
    _prev2 = _Part("stepper")
    _prev2_dt = _Part("stepper")
    _nsince = _Part("stepper")
    _rel_memo = _Part("stepper")
    _gap_pos = _Part("stepper")
    _gap = _Part("stepper")
    min_gap = _Part("stepper")
    steps_per_cycle = _Part("stepper")
    dt = _Part("stepper")
    integrator = _Part("stepper")
    fluid_geometry = _Part("stepper")
    implicit_max_iter = _Part("stepper")
    extrapolate = _Part("stepper")
    quadratic_start = _Part("stepper")
    max_substep_depth = _Part("stepper")
    nsteps = _Part("stepper")
    nsubsteps = _Part("stepper")
    nbdf2 = _Part("stepper")
    nquadratic_start = _Part("stepper")
    ncontact_refused = _Part("stepper")
    # Newton's
    newton_tol = _Part("newton", "tol")
    newton_max_iter = _Part("newton", "max_iter")
    nnewton = _Part("newton")
    njacobian = _Part("newton")
    nlu = _Part("newton")
    nslow_start = _Part("newton")
    last_newton = _Part("newton")
    # the periodic-state solve's
    cycle_method = _Part("gait")
    state_tol = _Part("gait")
    anderson_depth = _Part("gait")
    max_cycles = _Part("gait")
    max_beats = _Part("gait")
    periodic_fallback = _Part("gait")
    cycle_rtol = _Part("gait")
    cycle_atol = _Part("gait")
    min_cycles = _Part("gait")
    strict = _Part("gait")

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
        max_beats: int | None = None,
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
        linear: str = "auto",
    ):
        if not isinstance(params, SwimmerParams):
            raise ValueError(f"params must be a SwimmerParams, got {type(params).__name__}")
        if not params.has_hairs:
            raise ValueError(
                f"FlexibleFSI needs mastigonemes (H > 0 and Nm > 0), got H={params.H}, Nm={params.Nm}; "
                "use RigidBEM for a smooth flagellum"
            )
        if min(params.row_heights) == 0.0:  # rows may differ in height, but each needs its beams
            raise ValueError(f"{params.heights_text()}: the FSI needs hairs in both rows (a row of height 0 has "
                             "no beams); give both rows a height, or use RigidBEM for rigid hairs")
        if isinstance(Fm, (int, float, np.floating, np.integer)) and not isinstance(Fm, bool) and Fm == 0:
            raise ValueError("Fm=0 means rigid mastigonemes: use RigidBEM (the FSI needs 0 < Fm <= 1e6)")
        Fm = check_number("Fm", Fm, FM_MIN, FM_MAX)
        if Fm_bottom is not None:
            Fm_bottom = check_number("Fm_bottom", Fm_bottom, FM_MIN, FM_MAX)
        steps_per_cycle = check_int("steps_per_cycle", steps_per_cycle, 2, 100000)
        thickness_ratio = check_number("thickness_ratio", thickness_ratio, 1e-4, 0.5)
        axial_floor = check_number("axial_floor", axial_floor, 0.0, 1e9)
        newton_tol = check_number("newton_tol", newton_tol, 1e-14, 1e-2)
        newton_max_iter = check_int("newton_max_iter", newton_max_iter, 1, 1000)
        cycle_rtol = check_number("cycle_rtol", cycle_rtol, 0.0, 1.0)
        cycle_atol = check_number("cycle_atol", cycle_atol, 0.0, 1.0)
        if cycle_rtol == 0.0 and cycle_atol == 0.0:
            raise ValueError("cycle_rtol and cycle_atol cannot both be 0")
        min_cycles = check_int("min_cycles", min_cycles, 1, 10000)
        max_cycles = check_int("max_cycles", max_cycles, min_cycles, 10000)
        if max_beats is not None:
            max_beats = check_int("max_beats", max_beats, 1, 10**7)
        if fluid_geometry not in FLUID_GEOMETRIES:
            raise ValueError(f"fluid_geometry={fluid_geometry!r} is not one of {FLUID_GEOMETRIES}")
        implicit_max_iter = check_int("implicit_max_iter", implicit_max_iter, 1, 1000)
        max_substep_depth = check_int("max_substep_depth", max_substep_depth, 0, 10)
        if cycle_method not in CYCLE_METHODS:
            raise ValueError(f"cycle_method={cycle_method!r} is not one of {CYCLE_METHODS}")
        state_tol = check_number("state_tol", state_tol, 1e-14, 1.0)
        anderson_depth = check_int("anderson_depth", anderson_depth, 1, 100)
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator={integrator!r} is not one of {INTEGRATORS}")
        if fluid_load not in LOADS:
            raise ValueError(f"fluid_load={fluid_load!r} is not one of {LOADS}")
        if linear not in FSI_LINEAR_CHOICES:
            raise ValueError(f"linear={linear!r} is not one of {FSI_LINEAR_CHOICES}")
        self._options = dict(integrator=integrator, fluid_load=fluid_load, linear=linear,
            cycle_method=cycle_method, state_tol=state_tol, anderson_depth=anderson_depth,
            periodic_fallback=bool(periodic_fallback),
            contact=bool(contact), contact_delta=contact_delta, contact_stiffness=contact_stiffness,
            thickness_ratio=thickness_ratio, axial_floor=axial_floor, newton_tol=newton_tol, newton_max_iter=newton_max_iter,
            cycle_rtol=cycle_rtol, cycle_atol=cycle_atol, min_cycles=min_cycles,
            max_cycles=max_cycles, max_beats=max_beats, fluid_geometry=fluid_geometry, implicit_max_iter=implicit_max_iter,
            strict=bool(strict), isolate_hair=isolate_hair, extrapolate=bool(extrapolate),
            quadratic_start=bool(quadratic_start), max_substep_depth=max_substep_depth,
        )
        self.isolate_hair = isolate_hair
        self.problem = FSIProblem(params, Fm, Fm_bottom, thickness_ratio=thickness_ratio, axial_floor=axial_floor,
                                  isolate_hair=isolate_hair, contact=bool(contact), contact_delta=contact_delta,
                                  contact_stiffness=contact_stiffness, fluid_load=fluid_load)
        # (the fast start's cap is read here, so that it can be set for a solver built after)
        # the Newton matrix's size: 2 N_nodes tractions + the rigid modes
        n_unknowns = getattr(self.problem.bem, "n_unknowns", 2 * self.problem.topo.n_nodes)
        self.newton = NewtonSolver(newton_tol, newton_max_iter, linear=fsi_linear_solver(linear, n_unknowns),
                                   fast_start_max_update=FAST_START_MAX_UPDATE, steps_per_cycle=steps_per_cycle)
        self.stepper = FSIStepper(self.problem, self.newton, steps_per_cycle, integrator=integrator,
                                  fluid_geometry=fluid_geometry, implicit_max_iter=implicit_max_iter,
                                  extrapolate=bool(extrapolate), quadratic_start=bool(quadratic_start),
                                  max_substep_depth=max_substep_depth)
        self.gait = PeriodicGaitSolver(cycle_method=cycle_method, state_tol=state_tol, anderson_depth=anderson_depth,
                                       max_cycles=max_cycles, periodic_fallback=bool(periodic_fallback),
                                       cycle_rtol=cycle_rtol, cycle_atol=cycle_atol, min_cycles=min_cycles,
                                       strict=bool(strict), max_beats=max_beats)

    @property
    def status(self) -> dict:
        """Every part's work counters (the problem's, Newton's, the
        stepper's) and, under "gait", the last periodic-state solve's
        status."""
        return {**self.problem.status, **self.newton.status, **self.stepper.status, "gait": self.gait.status}

    # -- state -------------------------------------------------------------
    def set_Fm(self, Fm: float, Fm_bottom: float | None = None):
        """Change the flexibility number now (of both rows, or with
        ``Fm_bottom`` of the upper and the lower row): the new rigidity acts
        on the current shape from the next step on (the hairs are straight
        when unloaded, so the shape itself is not touched)."""
        self.problem.set_rigidity(check_number("Fm", Fm, FM_MIN, FM_MAX), Fm_bottom)

    def reset(self, t: float = 0.0):
        """Straight (rigid-shaped) hairs at time t [T]."""
        self.stepper.reset(t)

    def get_state(self) -> FSIState:
        """A copy of the current state (``fsi_state.FSIState``): hair dofs,
        time, the predictor's previous shape, Fm and the swimmer (H)."""
        return self.stepper.get_state()

    @property
    def state(self) -> FSIState:
        return self.get_state()

    def set_state(self, state: FSIState):
        """Continue from ``state`` (copied in).  Its swimmer must be this
        solver's; its Fm becomes the solver's.  Restoring a state saved by
        ``get_state`` reproduces the trajectory bit for bit."""
        self.stepper.set_state(state)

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
        if not self.params.rows_symmetric:
            raise ValueError(f"with_height: {self.params.heights_text()}: rows of different height have no one H "
                             "to change")
        p_new = self.params.replace(H=float(H))
        scale = 1.0 if keep == "Fm" else (p_new.H / self.params.H) ** 3
        Fm_new = check_number("Fm", self.Fm * scale, FM_MIN, FM_MAX)
        Fm_bot = None if self.Fm_bottom is None else check_number("Fm_bottom", self.Fm_bottom * scale, FM_MIN, FM_MAX)
        st = rescale_height(self.get_state(), p_new, Fm_new)
        st.Fm_bottom = Fm_bot
        return FlexibleFSI.from_state(st, self.steps_per_cycle, **self._options)

    @classmethod
    def from_state(cls, state: FSIState, steps_per_cycle: int = STEPS_PER_CYCLE, **options) -> "FlexibleFSI":
        """A solver for ``state``'s swimmer (``state.params``) and rows'
        rigidities (``state.Fm``, ``state.Fm_bottom``), continuing from
        ``state``; ``options`` as the constructor's (``solver_options()`` of
        the solver the state came from gives its twin)."""
        twin = cls(state.params, state.Fm, steps_per_cycle, Fm_bottom=state.Fm_bottom, **options)
        twin.set_state(state)
        return twin

    def moved(self, y0: float, theta: float) -> "FlexibleFSI":
        """A solver for the same swimmer at another pose in the channel,
        the centre's offset ``y0`` [λ] from the axis and the body's angle
        ``theta`` [rad], carrying the current state over unchanged: the
        state (hair dofs, the BDF2 and predictor history, t, Fm) is in the
        body frame, so only the walls' position relative to the body
        changes (a new ``ChannelBEM`` at the pose, its clearance checked:
        ValueError where the swimmer does not fit).  The same twin as
        ``FlexibleFSI(params at the pose, ...)`` given this state by
        ``set_state``, so its trajectory is that solver's bit for bit."""
        if self.params.domain != "channel":
            raise ValueError(f"moved: domain={self.params.domain!r} has no walls to move the swimmer between "
                             "(domain='channel' only)")
        st = self.get_state()
        st.params = self.params.replace(y0=float(y0), theta=float(theta))
        return FlexibleFSI.from_state(st, self.steps_per_cycle, **self._options)

    def rigid_positions(self, t):
        return body_state(self.params, self.topo, t)[0]

    # -- the problem's pieces ------------------------------------------------
    def _clamp_angles(self, t):
        return self.problem.clamp_angles(t)

    def _beam(self, pos, theta, clamp, tangent=True):
        return self.problem.beam(pos, theta, clamp, tangent)

    def _fluid(self, pos_geo, context):
        return self.problem.fluid(pos_geo, context)

    def _chain_load(self, pos):
        return self.problem.chain_load(pos)

    def _apply_load(self, Lc, t):
        return self.problem.apply_load(Lc, t)

    _mkron = staticmethod(FSIProblem.mkron)

    def _newton_matrix(self, Kt, G, Lc, Bv, R, MR, t_new):
        """The Newton update as a function of the residual
        (``FSIProblem.newton_matrix``, factorised by Newton's linear solver)."""
        return self.problem.newton_matrix(Kt, G, Lc, Bv, R, MR, t_new, self.newton.linear)

    def find_crossing(self, pos):
        """First (hair element, element) pair that properly cross at node
        positions ``pos``, or None (``FSIProblem.find_crossing``)."""
        return self.problem.find_crossing(pos)

    def _find_crossing_numpy(self, pos):
        return self.problem.find_crossing_numpy(pos)

    def axial_strain(self, pos=None, theta=None, t=None) -> float:
        """Largest axial (Lagrange) strain |ε| = |P|/EA of any hair element,
        paper Eq. (A2) with the corotational element (``beam.py``), at the
        current state or at given node positions, angles and time."""
        return self.problem.axial_strain(self.pos if pos is None else pos, self.theta if theta is None else theta,
                                         self.t if t is None else t)

    # -- stepping --------------------------------------------------------------
    def _root_relative(self, pos, theta, t):
        return self.stepper.root_relative(pos, theta, t)

    def _predict(self, t_new, extrapolate=True, start=False):
        return self.stepper.predict(t_new, extrapolate, start)

    def _velocity_operator(self, t_new, dt, pos0):
        return self.stepper.velocity_operator(t_new, dt, pos0)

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
        return self.stepper.step(t_new)

    def advance(self, span: float, *, keep_snapshots: bool = False) -> AdvanceResult:
        """Advance the current state by ``span`` [T] of beat time (whole
        beats or any fraction), on the time grid t_k = k/steps_per_cycle (a
        span ending between grid points ends with a shortened step).
        Returns the per-step record (values at the end of each step) and its
        time-weighted means."""
        return self.stepper.advance(span, keep_snapshots=keep_snapshots)

    def run_beat(self, keep_snapshots: bool = False):
        """Advance one whole beat of ``steps_per_cycle`` grid steps from the
        current state (on a grid point); its ``periodic.BeatRecord``."""
        return self.stepper.run_beat(keep_snapshots)

    def tip_displacement(self) -> np.ndarray:
        """(n_hairs·2, 2) displacement [λ] of each hair tip from where the
        rigid hair's tip would be now, in the root's frame (components along
        the local flagellum tangent and normal), ordered (hair, side)."""
        return self.stepper.tip_displacement()

    def tip_deflection(self) -> float:
        """Largest distance [λ] of a hair tip from the rigid hair's tip now."""
        return float(np.hypot(*self.tip_displacement().T).max())

    # -- cycles --------------------------------------------------------------
    def cycle(self, progress: bool = False, keep_snapshots: bool = False, *, method: str | None = None,
              state: FSIState | None = None) -> FSICycleResult:
        """The periodic gait and its cycle averages (``fsi_periodic``).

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

        ``progress``: False, True (a tqdm bar), or a callable that gets a
        ``fsi_periodic.BeatProgress`` (beat, U, state residual, running
        |λ| estimate) after every beat.
        """
        res = self.gait.solve(self, progress, keep_snapshots, method=method, state=state,
                              anderson=anderson_fixed_point)
        if getattr(self.bem, "supports_walls", False):
            # between walls, as the rigid channel results: the lab components [λ/T] along and across the
            # channel beside the body-frame (U, V); the pose θ is held, so the mean turns with it exactly
            res.U_lab, res.V_lab = (float(v) for v in body_to_lab(res.U, res.V, self.bem.theta))
        return res
