"""The periodic gait as a fixed point of the one-beat map (issue 10, section
2): Anderson acceleration with safeguards, the leading-eigenvalue estimate,
and the FSI's periodic solve against marching."""
import collections

import numpy as np
import pytest

from flagenv.physics import SwimmerParams
from flagenv.physics.errors import ConvergenceError, SolverError
from flagenv.physics.fsi import FlexibleFSI
from flagenv.physics.periodic import (
    BeatRecord,
    BeatMap,
    anderson_fixed_point,
    march_fixed_point,
    ritz_leading_eigenvalue,
    state_from_vector,
    state_vector,
)

COARSE = SwimmerParams(A=0.1, L=1.0, H=0.125, Nm=8, n_per_wavelength=32, n_per_hair=3)
S = 16


def _rec():
    z = np.zeros(2)
    return BeatRecord(U_t=z, V_t=z, Omega_t=z, power_t=z, newton_iterations=np.zeros(2, int),
                      tip_deflection_max=0.0, tip_deflection_mean=0.0)


def _linear_map(n=40, rho=0.97, seed=0, nonlinear=0.0):
    """x -> x* + J (x - x*) (+ a small quadratic term), J with spectral radius rho."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.concatenate([[rho], rng.uniform(-0.6, 0.8, n - 1)])
    J = Q @ np.diag(lam) @ Q.T
    xs = rng.normal(size=n)
    calls = []

    def phi(x):
        calls.append(1)
        dx = x - xs
        return xs + J @ dx + nonlinear * dx * dx, _rec()

    return phi, xs, calls


def test_anderson_beats_marching_on_a_slow_contraction_and_finds_rho():
    phi, xs, calls = _linear_map(rho=0.97)
    x0 = np.zeros_like(xs)
    a = anderson_fixed_point(phi, x0, tol=1e-10, max_beats=500)
    na = len(calls)
    assert a.converged and np.abs(a.x - xs).max() < 1e-8 and a.beats == na
    calls.clear()
    m = march_fixed_point(phi, x0, tol=1e-10, max_beats=2000)
    assert m.converged and m.beats == len(calls)
    assert a.beats < m.beats / 5, (a.beats, m.beats)
    assert m.spectral_radius == pytest.approx(0.97, abs=2e-3)
    assert a.spectral_radius == pytest.approx(0.97, abs=0.02)
    assert a.settling_beats == pytest.approx(-1 / np.log(a.spectral_radius))


def test_anderson_converges_on_a_mildly_nonlinear_map():
    phi, xs, calls = _linear_map(rho=0.95, nonlinear=0.05, seed=2)
    a = anderson_fixed_point(phi, xs + 0.3, tol=1e-10, max_beats=300)
    assert a.converged and np.abs(a.x - xs).max() < 1e-8


def test_anderson_safeguard_restarts_after_a_failed_beat():
    phi0, xs, calls = _linear_map(rho=0.9, seed=4)
    state = {"n": 0}

    def phi(x):
        state["n"] += 1
        if state["n"] == 4:  # one extrapolated state the solver refuses
            raise SolverError("refused")
        return phi0(x)

    a = anderson_fixed_point(phi, np.zeros_like(xs), tol=1e-10, max_beats=300)
    assert a.converged and a.restarts == 1 and np.isnan(a.residuals[3])


def test_repeated_stalls_do_not_replay_the_same_beats():
    """A map with no fixed point (x -> x + c) stalls again and again.  A
    restart from the same best iterate each time would replay the same beats
    for ever (the bug seen at Fm = 100); after a stall without progress the
    march must go on from where it is, so no state is visited more than
    twice (once, and once more on the first return to the best iterate)."""
    c = np.array([1.0, 0.5])
    seen = []

    def phi(x):
        seen.append(float(x[0]))
        z = np.zeros(2)
        rec = BeatRecord(U_t=np.full(2, x[0]), V_t=z, Omega_t=z, power_t=z, newton_iterations=np.zeros(2, int),
                         tip_deflection_max=0.0, tip_deflection_mean=0.0)
        return x + c, rec

    a = anderson_fixed_point(phi, np.zeros(2), tol=1e-10, max_beats=80)
    assert not a.converged and a.restarts >= 3
    visits = collections.Counter(seen)
    assert len(seen) == a.beats and max(visits.values()) <= 2, f"the restarts replay: {visits.most_common(3)}"


def test_ritz_estimate_of_a_known_operator():
    rng = np.random.default_rng(5)
    J = np.diag([0.9, 0.5, 0.2, -0.3])
    dX = [rng.normal(size=4) for _ in range(4)]
    assert ritz_leading_eigenvalue(dX, [J @ v for v in dX]) == pytest.approx(0.9, abs=1e-12)


def test_state_vector_round_trip():
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    f.advance(1.0)
    x = state_vector(f)
    st = state_from_vector(f, x, 0.0)
    g = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    g.set_state(st)
    assert np.allclose(state_vector(g), x, atol=1e-14)
    # positions differ from the solver's only by the round-off of t = 1 vs 0
    assert np.abs(g.pos - f.pos).max() < 1e-13


def test_periodic_solve_agrees_with_marching_and_is_periodic():
    """Fm = 1 (coarse, 16 steps): the Anderson fixed point and marching until
    the state is periodic give the same U; the periodic state really repeats."""
    res = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S).cycle()
    assert res.converged and res.method == "periodic" and res.state_residual < 1e-7
    c = res.counters
    for k in ("beats", "state_residual", "leading_eigenvalue", "settling_beats"):
        assert k in c and np.isfinite(c[k])
    assert c["beats"] == res.cycles and 0 < c["leading_eigenvalue"] < 1
    f = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    f.reset(0.0)
    m = march_fixed_point(BeatMap(f), state_vector(f), tol=1e-7, max_beats=200)
    assert m.converged and abs(m.record.U - res.U) < 1e-6
    assert res.cycles <= m.beats
    # one beat from the periodic state returns to it
    g = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S)
    g.set_state(res.state)
    x0 = state_vector(g)
    assert g.advance(1.0).U == pytest.approx(res.U, abs=1e-9)
    assert np.abs(state_vector(g) - x0).max() < 1e-6


def test_march_method_reports_its_state_residual():
    res = FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, cycle_method="march").cycle()
    assert res.method == "march" and res.converged and res.state_residual > 0
    assert res.counters["cycle_method"] == "march"


def test_periodic_nonconvergence_raises_with_the_result():
    """Not converged in max_cycles: without the fallback after max_cycles
    beats; with it (default) after as many more beats of marching, and the
    result says that the march was the fallback."""
    with pytest.raises(ConvergenceError, match="periodic") as exc:
        FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, max_cycles=2, periodic_fallback=False).cycle()
    res = exc.value.state["result"]
    assert not res.converged and res.cycles == 2 and res.state_residual > 1e-7 and np.isfinite(res.U)
    with pytest.raises(ConvergenceError, match="periodic") as exc:
        FlexibleFSI(COARSE, 1.0, steps_per_cycle=S, max_cycles=2).cycle()
    res = exc.value.state["result"]
    assert not res.converged and res.cycles == 4 and res.state_residual > 1e-7 and np.isfinite(res.U)
    assert res.as_dict()["fallback"].startswith("periodic solve did not converge")


@pytest.mark.slow
def test_floppy_periodic_gait_with_contact():
    """Fm = 10 (coarse mesh, 32 steps per beat): the hairs fold and touch
    the flagellum, the periodic solve converges (no contact failure) and
    U < 0 (no reversal).  With BDF2 and the root-frame velocities (issue 10
    §5) the settled hairs stay 1.9 δ from the flagellum at the default δ on
    this mesh (U = −0.0214 λ/T; the old backward Euler on absolute
    positions folded them to 0.5 δ, U = −0.058, a Δt artefact: −0.049 and
    not periodic in 200 beats at 64 steps, while BDF2 gives −0.0231,
    −0.0240, −0.0242 at 32, 64, 128 steps with the linear load), so the
    barrier's range is raised to δ = 0.03 λ here to keep the contact in
    the periodic solve.  Measured: 19 beats, ρ = 0.75, U = −0.01873 λ/T,
    the smallest gap over the settled beat 0.82 δ."""
    f = FlexibleFSI(COARSE, 10.0, steps_per_cycle=32, contact_delta=0.03)
    res = f.cycle()
    assert res.converged and res.U < 0 and res.state_residual < 1e-7
    assert res.cycles <= 40
    assert 0.4 < res.leading_eigenvalue < 0.9
    f.set_state(res.state)
    gaps = []
    for _ in range(f.steps_per_cycle):
        f.step()
        gaps.append(f.min_gap)
        assert f.find_crossing(f.pos) is None
    assert 0 < min(gaps) < f.contact.delta, min(gaps) / f.contact.delta  # in contact, and not crossed


def test_anderson_lands_on_an_unstable_fixed_point_and_its_estimate_says_so(monkeypatch):
    """Anderson converges to a fixed point whether or not Φ contracts there
    (here |λ| = 1.15, which marching leaves), and the Ritz estimate sees
    |λ| > 1.  With ``periodic_fallback=False`` the FSI's cycle() then flags
    the gait (counters and the result's dict) and warns; a contracting gait
    is not flagged.  By default it marches on from the gait instead (here
    the gait really contracts, so the march comes back to it: the same U)."""
    phi, xs, _ = _linear_map(rho=1.15, seed=2)
    a = anderson_fixed_point(phi, np.zeros_like(xs), tol=1e-10, max_beats=300)
    assert a.converged and np.abs(a.x - xs).max() < 1e-8
    assert abs(a.leading_eigenvalue) > 1.0
    m = march_fixed_point(phi, xs + 1e-9, tol=1e-12, max_beats=40)
    assert not m.converged  # marching moves away from it

    import flagenv.physics.fsi as fsi_mod

    real = fsi_mod.anderson_fixed_point

    def with_unstable_estimate(*args, **kw):
        sol = real(*args, **kw)
        sol.leading_eigenvalue = 1.12 + 0.0j
        return sol

    res = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S).cycle()
    assert res.counters["gait_unstable"] is False and res.as_dict()["gait_unstable"] is False
    monkeypatch.setattr(fsi_mod, "anderson_fixed_point", with_unstable_estimate)
    with pytest.warns(RuntimeWarning, match="leading eigenvalue"):
        flagged = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S, periodic_fallback=False).cycle()
    assert flagged.counters["gait_unstable"] is True and flagged.as_dict()["gait_unstable"] is True
    assert "fallback" not in flagged.as_dict()

    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        fell = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S).cycle()
    d = fell.as_dict()
    assert d["gait_unstable"] is False and d["fallback"].startswith("periodic gait unstable")
    assert fell.converged and d["state_residual"] < 1e-7
    assert d["periodic_beats"] == flagged.cycles and d["periodic_eigenvalue"] == pytest.approx(1.12)
    assert fell.cycles > flagged.cycles  # the Anderson beats and the march's, counted together
    assert d["periodic_U"] == pytest.approx(flagged.U, abs=1e-12)
    assert abs(fell.U - flagged.U) < 1e-6
    assert fell.leading_eigenvalue < 1.0  # the march's own estimate: the gait attracts


def test_periodic_fallback_marches_from_straight_hairs_when_anderson_fails(monkeypatch):
    """A periodic solve that does not converge (here cut off after 1 beat)
    is replaced by marching from straight hairs, which lands on the same
    gait as the plain periodic solve."""
    import flagenv.physics.fsi as fsi_mod

    real = fsi_mod.anderson_fixed_point
    ref = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S).cycle()
    monkeypatch.setattr(fsi_mod, "anderson_fixed_point", lambda *a, **kw: real(*a, **{**kw, "max_beats": 1}))
    res = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S).cycle()
    d = res.as_dict()
    assert d["fallback"].startswith("periodic solve did not converge") and d["periodic_beats"] == 1
    assert d["periodic_residual"] > 1e-7
    assert res.converged and d["state_residual"] < 1e-7
    assert abs(res.U - ref.U) < 1e-6
    off = FlexibleFSI(COARSE, 0.1, steps_per_cycle=S, periodic_fallback=False)
    with pytest.raises(ConvergenceError):
        off.cycle()
