"""The periodic-state solve of the FSI: the gait as the fixed point of the
one-beat map, its stability estimate, and the fallback to marching
(``fsi``'s module docstring, "Cycles").

The beat map Φ (hair state at the start of a beat → one beat later,
``periodic.BeatMap``) is one beat of the time integrator (``fsi_integrator``)
over the paper's step equations (Eqs. (A8), (A10)–(A14)); the paper marches
beats until the motion repeats.  ``PeriodicGaitSolver.solve`` finds the fixed
point by Anderson acceleration (``periodic.anderson_fixed_point``), with the
leading eigenvalue of Φ estimated from the iterates; where that gait is
unstable (|λ| > 1) or the solve does not converge it marches with the same
state criterion (``periodic.march_fixed_point``).  ``cycle_method="march"``
marches until the cycle-averaged U settles.

Units: U, V [λ/T] in the body frame (``bem.VELOCITY_FRAME``), Ω [rad/T],
power [μλ²/T²]; the state residual in H (positions) and rad (angles).
Status and work: the result's ``counters`` (beats, state residual, leading
eigenvalue, restarts, fallback, and the solver's work counters).

Progress and budget.  ``solve(progress=...)`` reports every beat: ``True``
draws a tqdm bar (the state residual and |λ| in its postfix); a callable is
called after each beat with a ``BeatProgress`` (beat count, U of the beat,
its state residual, the running estimate of the leading eigenvalue, the
phase: Anderson, fallback march or march, wall time).  ``max_beats`` caps
the beats of one solve, the fallback's included (None: no cap beyond
``max_cycles`` per phase): the solve stops before the beat past it and
returns (``strict=False``) or raises ``BeatBudgetError`` with the last
beat's U and state residual, never a result passed off as converged.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .bem import CycleResult
from .errors import BeatBudgetError, ConvergenceError, NearContactError, SolverError
from .fsi_state import FSIState
from .periodic import (RESTART_GROWTH, BeatMap, FixedPointResult, anderson_fixed_point, march_fixed_point,
                       ritz_leading_eigenvalue, state_from_vector, state_vector)

CYCLE_METHODS = ("periodic", "march")
FALLBACK_KICK = 1e-4  # [H, rad] the kick off an unstable periodic gait before marching on from it
PROGRESS_EIG_PAIRS = 4  # secant pairs of the progress report's running |λ| estimate (Anderson's depth)


class _BudgetReached(Exception):
    """Raised by ``ReportingBeatMap`` before a beat past the budget (not a
    ``SolverError``: the Anderson safeguards must not catch it)."""


@dataclass
class BeatProgress:
    """One beat of a periodic-state solve, as handed to a progress callback.

    beat: beats run so far in this solve (1 for the first); max_beats: the
    budget (None: none); U: cycle-mean U of this beat [λ/T, body frame];
    state_residual: ‖Φ(x) − x‖_∞ of this beat [H, rad]; best_residual: the
    smallest so far; state_tol: the target [H, rad]; leading_eigenvalue: the
    running estimate of |λ| of the beat map (Rayleigh–Ritz on the last
    PROGRESS_EIG_PAIRS secant pairs of consecutive beats, none across an
    iterate whose residual exceeds RESTART_GROWTH times the best; nan
    before two);
    phase: "anderson", "fallback march" or "march"; substeps: step halvings
    in this beat; beat_s, wall_s: this beat's and the solve's wall time [s];
    Fm: the solver's flexibility number; failed: the error of a beat that
    raised (the Anderson safeguards restart after it; then U and
    state_residual are nan), else empty."""

    beat: int
    max_beats: int | None
    U: float
    state_residual: float
    best_residual: float
    state_tol: float
    leading_eigenvalue: float
    phase: str
    substeps: int
    beat_s: float
    wall_s: float
    Fm: float
    failed: str = ""  # the error of a beat that failed (then U, state_residual are nan)

    def line(self) -> str:
        """One line for a log: beat, U, residual, |λ|, time."""
        cap = "" if self.max_beats is None else f"/{self.max_beats}"
        if self.failed:
            return (f"FSI Fm={self.Fm:g} beat {self.beat}{cap} ({self.phase}) failed: {self.failed} "
                    f"(best residual so far {self.best_residual:.2e}), {self.beat_s:.1f} s, {self.wall_s:.0f} s")
        lam = "nan" if not math.isfinite(self.leading_eigenvalue) else f"{self.leading_eigenvalue:.3f}"
        return (f"FSI Fm={self.Fm:g} beat {self.beat}{cap} ({self.phase}): U = {self.U:.6g} λ/T, state residual "
                f"{self.state_residual:.2e} (best {self.best_residual:.2e}, tol {self.state_tol:.0e}), |λ| ≈ {lam}"
                f"{f', {self.substeps} step halvings' if self.substeps else ''}, {self.beat_s:.1f} s/beat, "
                f"{self.wall_s:.0f} s")


class ReportingBeatMap:
    """The beat map Φ (``periodic.BeatMap``) with a budget and a report per
    beat: raises ``_BudgetReached`` instead of running beat max_beats + 1,
    and after each beat hands a ``BeatProgress`` to ``callback``.  Keeps the
    last beat (x, Φ(x), its record) for a stop at the budget.  Delegates
    ``feasible``, ``beats``, ``records`` and ``fsi`` to the map."""

    def __init__(self, phi: BeatMap, *, max_beats: int | None = None, callback=None, state_tol: float = float("nan")):
        self.phi = phi
        self.max_beats = max_beats
        self.callback = callback
        self.state_tol = state_tol
        self.phase = "anderson"
        self.t0 = time.perf_counter()
        self.last = None  # (x, Φ(x), BeatRecord) of the last beat
        self.residuals: list[float] = []
        self.U_beats: list[float] = []
        self.failed = 0  # beats that raised (the safeguards restarted after them)
        self._pairs = []  # (x, Φ(x)) of the last PROGRESS_EIG_PAIRS + 1 beats

    fsi = property(lambda self: self.phi.fsi)
    beats = property(lambda self: self.phi.beats)
    records = property(lambda self: self.phi.records)

    def feasible(self, x):
        return self.phi.feasible(x)

    def leading_eigenvalue(self) -> complex:
        """Ritz estimate of Φ's leading eigenvalue from consecutive beats."""
        pr = self._pairs
        pairs = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(pr[:-1], pr[1:])]
        pairs = [(u, v) for u, v in pairs if np.any(u)]  # (a repeated start, e.g. after a restart, spans nothing)
        if not pairs:
            return complex("nan")
        try:
            return ritz_leading_eigenvalue([u for u, _ in pairs], [v for _, v in pairs])
        except np.linalg.LinAlgError:
            return complex("nan")

    def __call__(self, x):
        if self.max_beats is not None and self.phi.beats >= self.max_beats:
            raise _BudgetReached()
        fsi = self.phi.fsi
        n_sub, t1 = fsi.nsubsteps, time.perf_counter()
        try:
            fx, rec = self.phi(x)
        except (SolverError, NearContactError) as exc:
            # a failed beat (the Anderson safeguards restart after it): reported, not counted as a residual
            self.failed += 1
            self._report(t1, n_sub, U=float("nan"), state_residual=float("nan"),
                         best_residual=min(self.residuals, default=float("nan")), leading_eigenvalue=float("nan"),
                         failed=f"{type(exc).__name__}: {str(exc).split(' (')[0][:120]}")
            raise
        r = float(np.abs(fx - x).max())
        self.last = (np.array(x, dtype=float), fx, rec)
        best = min(self.residuals, default=math.inf)
        self.residuals.append(r)
        self.U_beats.append(rec.U)
        if not r <= RESTART_GROWTH * best:
            # an iterate the Anderson safeguards reject (its residual far above
            # the best): the secant pairs start again after it
            self._pairs = []
        else:
            self._pairs = (self._pairs + [(self.last[0], fx)])[-(PROGRESS_EIG_PAIRS + 1):]
        if self.callback is not None:
            self._report(t1, n_sub, U=float(rec.U), state_residual=r, best_residual=float(np.nanmin(self.residuals)),
                         leading_eigenvalue=float(abs(self.leading_eigenvalue())))
        return fx, rec

    def _report(self, t1, n_sub, **beat):
        """Hand the beat that started at perf_counter t1 (step halvings
        n_sub before it) to the callback, with the fields ``beat`` gives."""
        if self.callback is None:
            return
        fsi, now = self.phi.fsi, time.perf_counter()
        self.callback(BeatProgress(beat=int(self.phi.beats), max_beats=self.max_beats, state_tol=self.state_tol,
                                   phase=self.phase, substeps=int(fsi.nsubsteps - n_sub), beat_s=now - t1,
                                   wall_s=now - self.t0, Fm=float(fsi.Fm), **beat))

    def stopped_result(self, method: str) -> FixedPointResult:
        """The last beat as a non-converged fixed-point result (a stop at the budget)."""
        x, fx, rec = self.last
        return FixedPointResult(x=x, fx=fx, residual=self.residuals[-1], residuals=list(self.residuals),
                                beats=len(self.residuals), converged=False, record=rec, method=method,
                                leading_eigenvalue=self.leading_eigenvalue(),
                                eigenvalue_source="Rayleigh-Ritz on the last secant pairs of consecutive beats",
                                U_beats=list(self.U_beats))


def _tqdm_callback(bar):
    """A progress callback that moves a tqdm bar and shows the residual and |λ|."""

    def report(info: BeatProgress):
        bar.update(1)
        bar.set_postfix_str(f"residual {info.state_residual:.1e}, |λ|≈{info.leading_eigenvalue:.3f}, U={info.U:.5g}",
                            refresh=False)

    return report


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
class PeriodicGaitSolver:
    """The periodic gait of a ``FlexibleFSI`` (``solve``).

    Fields: ``FlexibleFSI``'s options of the same names: cycle_method,
    state_tol [H, rad], anderson_depth, max_cycles, periodic_fallback,
    cycle_rtol, cycle_atol [λ/T], min_cycles, strict, max_beats (checked
    by the caller).
    """

    cycle_method: str = "periodic"
    state_tol: float = 1e-7
    anderson_depth: int = 4
    max_cycles: int = 400
    periodic_fallback: bool = True
    cycle_rtol: float = 1e-3
    cycle_atol: float = 1e-5
    min_cycles: int = 2
    strict: bool = True
    max_beats: int | None = None  # the most beats of one solve, fallback included (None: no budget)
    last: dict = field(default_factory=dict)  # the last solve's status (``status``)
    _pending_fallback: dict | None = field(default=None, repr=False)  # why the fallback marches, while it does

    def __post_init__(self):
        if self.cycle_method not in CYCLE_METHODS:
            raise ValueError(f"cycle_method={self.cycle_method!r} is not one of {CYCLE_METHODS}")

    @property
    def status(self) -> dict:
        """The last solve's method, beats, convergence, state residual [H,
        rad], leading |λ| and fallback (empty before the first)."""
        return dict(self.last)

    def _start(self, fsi, state):
        if state is None:
            fsi.reset(0.0)
            return
        fsi.set_state(state)
        fsi.t = 0.0 if abs(state.t - round(state.t)) < 1e-12 else fsi.t
        if fsi.t != 0.0:
            raise ValueError(f"cycle(state=...) needs a state at a whole beat, got t={state.t}")

    def solve(self, fsi, progress=False, keep_snapshots: bool = False, *, method: str | None = None,
              state: FSIState | None = None, anderson=anderson_fixed_point) -> FSICycleResult:
        """The periodic gait and its cycle averages on ``fsi`` (whose state it
        drives), by ``method`` (default ``cycle_method``); ``anderson`` is
        the fixed-point solver (``FlexibleFSI.cycle``).  ``progress``: False,
        True (a tqdm bar) or a callable taking a ``BeatProgress`` after each
        beat.  At ``max_beats`` beats the solve stops (module docstring)."""
        method = self.cycle_method if method is None else method
        if method not in CYCLE_METHODS:
            raise ValueError(f"method={method!r} is not one of {CYCLE_METHODS}")
        if progress is not None and not isinstance(progress, bool) and not callable(progress):
            raise ValueError(f"progress must be a bool or a callable taking a BeatProgress, got {type(progress).__name__}")
        t0 = time.perf_counter()
        self._start(fsi, state)
        bar = None
        fallback = None
        callback = progress if callable(progress) else None
        if progress is True:
            from tqdm import tqdm

            total = self.max_cycles if self.max_beats is None else min(self.max_beats, 2 * self.max_cycles)
            bar = tqdm(total=total, desc=f"FSI Fm={fsi.Fm:g} beats", leave=False)
            callback = _tqdm_callback(bar)
        phi = ReportingBeatMap(BeatMap(fsi, keep_snapshots=keep_snapshots), max_beats=self.max_beats,
                               callback=callback, state_tol=self.state_tol)
        phi.phase = "anderson" if method == "periodic" else "march"
        x0 = state_vector(fsi)
        stopped = False
        try:
            if method == "periodic":
                sol = anderson(phi, x0, tol=self.state_tol, max_beats=self.max_cycles,
                               depth=self.anderson_depth, feasible=phi.feasible)
                converged = sol.converged
                if self.periodic_fallback:
                    phi.phase = "fallback march"
                    sol, fallback = self.fallback(phi, x0, sol)
                    converged = sol.converged
            else:
                sol = self.march_U_rule(phi, x0)
                converged = sol.converged
        except (SolverError, NearContactError) as exc:
            # a beat failed past the safeguards: the error says where, and
            # here also what the solve had reached (one line)
            if phi.last is not None and exc.args and isinstance(exc.args[0], str):
                last_U, last_res = phi.U_beats[-1], phi.residuals[-1]
                gap = fsi.min_gap / fsi.contact.delta if fsi.contact is not None else float("inf")
                near = (f"; the smallest contact gap at the last converged step {gap:.2f} δ (δ = {fsi.contact.delta:.3g} λ)"
                        if math.isfinite(gap) else "")
                exc.args = (f"{exc.args[0]} [in beat {phi.beats} of the periodic-state solve ({phi.phase}); "
                            f"the last completed beat: U = {last_U:.6g} λ/T, state residual {last_res:.3g}{near}]",
                            ) + exc.args[1:]
                if isinstance(getattr(exc, "state", None), dict):
                    exc.state.update(beats=len(phi.residuals), last_U=last_U, last_state_residual=last_res)
            elif phi.last is None and exc.args and isinstance(exc.args[0], str):
                exc.args = (f"{exc.args[0]} [in beat {phi.beats} of the periodic-state solve ({phi.phase}); "
                            "no beat completed]",) + exc.args[1:]
                if isinstance(getattr(exc, "state", None), dict):
                    exc.state.update(beats=0)
            raise
        except _BudgetReached:
            stopped, converged = True, False
            sol = phi.stopped_result(method)
            if phi.phase == "fallback march" and fallback is None:
                fallback = self._pending_fallback
        finally:
            if bar is not None:
                bar.close()
            self._pending_fallback = None
        res = self._result(fsi, phi, sol, method, converged, fallback, time.perf_counter() - t0)
        res.counters["stopped_at_budget"] = stopped
        res.counters["max_beats"] = self.max_beats
        self.last = {"method": method, "beats": int(phi.beats), "converged": bool(converged),
                     "state_residual": res.state_residual, "leading_eigenvalue": res.leading_eigenvalue,
                     "fallback": res.counters["fallback"], "stopped_at_budget": stopped}
        if stopped:
            k = int(np.argmin(phi.residuals))
            res.counters.update(best_beat_residual=float(phi.residuals[k]), best_beat_U=float(phi.U_beats[k]),
                                failed_beats=int(phi.failed))
        if stopped and self.strict:
            failed = f", {phi.failed} failed beats" if phi.failed else ""
            raise BeatBudgetError(
                f"stopped at the beat budget of {self.max_beats} beats ({res.wall_time_s:.0f} s, Fm={fsi.Fm:g}{failed}) "
                f"without a periodic gait: last U = {res.U:.6g} λ/T (body frame), state residual "
                f"{res.state_residual:.3g} (tol {self.state_tol:g}), |λ| ≈ {res.leading_eigenvalue:.3f}; the "
                f"smallest residual {phi.residuals[k]:.3g} (U = {phi.U_beats[k]:.6g} λ/T)",
                result=res, Fm=fsi.Fm, params=fsi.params, beats=int(phi.beats), U=res.U,
                state_residual=res.state_residual)
        if not converged and self.strict:
            what = ("the hair state did not become periodic" if method == "periodic" else "cycle-averaged U did not settle")
            raise ConvergenceError(
                f"{what} in {phi.beats} beats (Fm={fsi.Fm}, {fsi.params}): state residual {sol.residual:.3g} "
                f"(tol {self.state_tol:g}), last |dU| {res.cycle_change:.3g} λ/T, U per beat {np.round(res.U_cycles, 7).tolist()}",
                result=res,
                U_cycles=res.U_cycles.tolist(),
                Fm=fsi.Fm,
                params=fsi.params,
            )
        return res

    def _result(self, fsi, phi, sol, method, converged, fallback, wall) -> FSICycleResult:
        """The cycle result of a solve, with the stability check's warning."""
        p = fsi.params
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
                f"FSI periodic gait at Fm={fsi.Fm} ({p}) has an estimated leading eigenvalue |λ| = {rho:.3f} > 1: "
                "it is a periodic solution that marching would leave, not the attractor; periodic_fallback=True "
                "(the default) or cycle_method='march' finds the stable gait", RuntimeWarning, stacklevel=4)
        counters = {
            "nassemble": fsi.nassemble, "nlu": fsi.nlu, "nsteps": fsi.nsteps, "nsubsteps": fsi.nsubsteps,
            "nnewton": fsi.nnewton, "beats": int(phi.beats), "state_residual": float(sol.residual),
            "state_tol": self.state_tol, "leading_eigenvalue": rho,
            "leading_eigenvalue_arg": float(np.angle(lam)) if np.isfinite(rho) else float("nan"),
            "settling_beats": float(sol.settling_beats) if np.isfinite(rho) else float("nan"),
            "cycle_method": method, "restarts": int(sol.restarts), "pulled_back": int(sol.pulled_back),
            "gait_unstable": unstable,
            "fallback": None if fallback is None else fallback["why"],
            **({} if fallback is None else {"periodic_" + k: v for k, v in fallback.items() if k != "why"}),
            "axial_strain_max": float(rec.axial_strain_max),
            **({"min_gap": float(fsi.min_gap)} if math.isfinite(fsi.min_gap) else {}),
        }
        return FSICycleResult(
            params=p,
            U=float(rec.U_t.mean()),
            V=float(rec.V_t.mean()),
            Omega=float(rec.Omega_t.mean()),
            power=float(rec.power_t.mean()),
            U_t=rec.U_t.copy(),
            V_t=rec.V_t.copy(),
            Omega_t=rec.Omega_t.copy(),
            power_t=rec.power_t.copy(),
            wall_time_s=wall,
            counters=counters,
            Fm=fsi.Fm,
            Fm_bottom=fsi.Fm_bottom,
            cycles=int(phi.beats),
            converged=bool(converged),
            cycle_change=change,
            U_cycles=U_cycles,
            newton_iterations_max=int(its_all.max()),
            newton_iterations_mean=float(its_all.mean()),
            steps_per_cycle=fsi.steps_per_cycle,
            dt=fsi.dt,
            EI=fsi.EI_rows[0],
            EA=fsi.EA_rows[0],
            tip_deflection_max=rec.tip_deflection_max,
            tip_deflection_mean=rec.tip_deflection_mean,
            snapshots=rec.snapshots,
            axial_strain_max=rec.axial_strain_max,
            state=state_from_vector(fsi, sol.x, 0.0),
            state_residual=float(sol.residual),
            leading_eigenvalue=rho,
            method=method,
        )

    def fallback(self, phi, x0, sol):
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
        self._pending_fallback = info  # (a stop at the budget during the march still reports why it marched)
        march = march_fixed_point(phi, start, tol=self.state_tol, max_beats=self.max_cycles)
        return march, info

    def march_U_rule(self, phi, x0):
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
