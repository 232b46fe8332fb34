"""The periodic-state solve's beat budget and its progress report
(``fsi_periodic``: ``max_beats``, ``BeatProgress``, ``ReportingBeatMap``)."""
import numpy as np
import pytest

from flagenv.physics import SwimmerParams
from flagenv.physics.errors import BeatBudgetError, ConvergenceError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.fsi_periodic import BeatProgress, ReportingBeatMap, _BudgetReached
from flagenv.physics.periodic import BeatRecord, anderson_fixed_point, state_from_vector, state_vector

COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
S = 16


class _FakeFSI:
    Fm = 1.0
    nsubsteps = 0


class _LinearBeatMap:
    """x -> x* + J (x - x*), J symmetric with spectral radius rho (a beat map
    whose leading eigenvalue is known)."""

    def __init__(self, n=30, rho=0.9, seed=1):
        rng = np.random.default_rng(seed)
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        lam = np.concatenate([[rho], rng.uniform(-0.5, 0.5, n - 1)])
        self.J = Q @ np.diag(lam) @ Q.T
        self.xs = rng.normal(size=n)
        self.fsi = _FakeFSI()
        self.beats = 0
        self.records = []

    def feasible(self, x):
        return True

    def __call__(self, x):
        self.beats += 1
        z = np.zeros(2)
        rec = BeatRecord(U_t=z + self.beats, V_t=z, Omega_t=z, power_t=z, newton_iterations=np.zeros(2, int),
                         tip_deflection_max=0.0, tip_deflection_mean=0.0)
        self.records.append(rec)
        return self.xs + self.J @ (x - self.xs), rec


class _CubicBeatMap(_LinearBeatMap):
    """The linear map plus 0.5 e ‖x − x*‖³ (e = ones): the same fixed point
    and Jacobian there, a far field that is not."""

    def __call__(self, x):
        fx, rec = super().__call__(x)
        return fx + 0.5 * np.linalg.norm(x - self.xs) ** 3, rec


def test_running_eigenvalue_of_the_report_finds_the_known_rho_of_a_plain_march():
    """Marching a linear map with leading eigenvalue 0.9: the report's
    Ritz estimate from consecutive beats converges to 0.9 (the other
    eigenvalues are at most 0.5 in modulus), and the report's residual is
    ‖Φ(x) − x‖_∞ of each beat."""
    phi = _LinearBeatMap(rho=0.9)
    seen = []
    rep = ReportingBeatMap(phi, callback=seen.append, state_tol=1e-12)
    x = np.zeros(30)
    for _ in range(25):
        fx, _ = rep(x)
        assert seen[-1].state_residual == pytest.approx(np.abs(fx - x).max(), rel=1e-15)
        x = fx
    assert [s.beat for s in seen] == list(range(1, 26))
    assert seen[0].leading_eigenvalue != seen[0].leading_eigenvalue  # nan before two beats
    assert seen[-1].leading_eigenvalue == pytest.approx(0.9, abs=1e-3)
    assert seen[-1].best_residual == min(s.state_residual for s in seen)


def test_running_eigenvalue_skips_an_iterate_the_safeguards_reject():
    """A wild iterate (residual far above the best, as an Anderson
    extrapolation that the safeguards discard) in a nonlinear map: the secant
    pairs across it would span the map's far field; the report drops them,
    and three beats later its estimate is that of the fixed point again."""
    phi = _CubicBeatMap(rho=0.9)
    seen = []
    rep = ReportingBeatMap(phi, callback=seen.append)
    x = phi.xs + 1e-3
    for _ in range(20):
        x, _ = rep(x)
    assert seen[-1].leading_eigenvalue == pytest.approx(0.9, abs=1e-2)
    rep(x + 10.0)  # the wild iterate
    for _ in range(3):  # the restart from the current iterate, and on
        x, _ = rep(x)
    assert seen[-1].leading_eigenvalue == pytest.approx(0.9, abs=1e-2)


class _FailingBeatMap(_LinearBeatMap):
    """The linear map, whose third beat fails (a Newton failure)."""

    def __call__(self, x):
        if self.beats == 2:
            self.beats += 1
            raise ConvergenceError("Newton did not converge in 25 iterations at t=2.5 T (Fm=1.0): last update 0.1")
        return super().__call__(x)


def test_a_failed_beat_is_reported_and_anderson_restarts_after_it():
    phi = _FailingBeatMap(rho=0.5)
    seen = []
    rep = ReportingBeatMap(phi, callback=seen.append)
    sol = anderson_fixed_point(rep, np.zeros(30), tol=1e-8, max_beats=60, feasible=rep.feasible)
    assert sol.converged and sol.restarts >= 1 and rep.failed == 1
    assert [s.beat for s in seen] == list(range(1, phi.beats + 1))  # every beat, the failed one too
    bad = seen[2]
    assert bad.failed.startswith("ConvergenceError: Newton did not converge") and bad.U != bad.U
    assert "beat 3 (anderson) failed: ConvergenceError" in bad.line() and "\n" not in bad.line()
    assert not any(s.failed for s in seen[:2] + seen[3:])


def test_budget_stops_anderson_before_the_beat_past_it():
    phi = _LinearBeatMap(rho=0.99)
    rep = ReportingBeatMap(phi, max_beats=7)
    with pytest.raises(_BudgetReached):
        anderson_fixed_point(rep, np.zeros(30), tol=1e-14, max_beats=100, feasible=rep.feasible)
    assert phi.beats == 7 and len(rep.residuals) == 7
    res = rep.stopped_result("periodic")
    assert not res.converged and res.beats == 7 and res.residual == rep.residuals[-1]
    assert res.U_beats[-1] == 7.0  # the last beat's record (the fake map's U is its beat count)


def test_fsi_budget_result_is_the_last_beat_and_the_error_one_line():
    """max_beats = 2 on the coarse swimmer (converges in about 9 beats): the
    solve stops after 2 beats.  Its U is that of the second beat, marched
    independently from straight hairs (Anderson's second beat starts from
    the plain step Φ(x₀)), and
    the progress callback saw both beats with the residuals of the result."""
    seen = []
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, max_beats=2, strict=False)
    res = f.cycle(progress=seen.append)
    assert not res.converged and res.cycles == 2 and res.counters["stopped_at_budget"] is True
    ref = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    ref.reset(0.0)
    ref.set_state(state_from_vector(ref, state_vector(ref), 0.0))  # straight hairs that have been still (the map's start)
    ref.run_beat()
    x1 = state_vector(ref)
    U2 = ref.run_beat().U
    x2 = state_vector(ref)
    assert res.U == pytest.approx(U2, rel=1e-12)
    assert res.state_residual == pytest.approx(np.abs(x2 - x1).max(), rel=1e-9)
    assert [s.beat for s in seen] == [1, 2] and all(isinstance(s, BeatProgress) for s in seen)
    assert seen[-1].state_residual == res.state_residual and seen[-1].max_beats == 2
    assert seen[-1].U == res.U and seen[0].phase == "anderson"
    # strict (the default): one line with the last U and the residual, the result attached
    g = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, max_beats=1)
    with pytest.raises(BeatBudgetError) as ei:
        g.cycle()
    msg, first = str(ei.value), ei.value.state["result"]
    assert first.cycles == 1 and first.U == seen[0].U and first.state_residual == seen[0].state_residual
    assert "\n" not in msg and f"last U = {first.U:.6g}" in msg and f"state residual {first.state_residual:.3g}" in msg
    assert isinstance(ei.value, ConvergenceError) and g.status["gait"]["stopped_at_budget"] is True


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_bad_max_beats_is_refused(bad):
    with pytest.raises(ValueError, match="max_beats"):
        FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, max_beats=bad)


def test_progress_must_be_a_bool_or_a_callable():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    with pytest.raises(ValueError, match="progress"):
        f.cycle(progress="yes")
