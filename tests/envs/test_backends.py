"""Physics through the one solver interface (flagenv/envs/backends.py):
the env's speeds are the solvers' cycle averages."""
import gymnasium as gym
import numpy as np
import pytest

from flagenv.envs.backends import SolverBackend, SurrogateBackend, make_backend, phase_key
from flagenv.physics import RigidBEM
from flagenv.fidelity.surrogate import load_default


def hold(env, action, n):
    env.reset(seed=0)
    for _ in range(n):
        _, _, _, _, info = env.step(action)
    return info


def test_extended_rigid_hairs_swim_plus_x_retracted_minus_x():
    env = gym.make("flagenv/Reach-v0", channel_length=40.0, switch_time=0.25).unwrapped
    up = hold(env, 4, 30)
    down = hold(env, 0, 30)
    assert up["U"] > 0.02 and down["U"] < -0.02


@pytest.mark.parametrize("level", [0, 4])
def test_surrogate_speed_equals_bem_cycle_average(level):
    env = gym.make("flagenv/Reach-v0", channel_length=40.0, switch_time=0.05).unwrapped
    info = hold(env, level, 10)  # the lag has relaxed to exp(-200)
    H = env._levels[level]
    res = RigidBEM(load_default().source_params(H=H)).cycle()
    assert info["U"] == pytest.approx(res.U, rel=1e-9)
    assert info["power"] == pytest.approx(res.power, rel=1e-9)


def test_bem_fidelity_caches_cycles_and_matches_solver():
    env = gym.make("flagenv/Reach-v0", fidelity="bem", channel_length=40.0, switch_time=0.05,
                   switch_model="rate").unwrapped
    info = hold(env, 4, 6)
    res = RigidBEM(load_default().source_params(H=env.H_max)).cycle()
    assert info["U"] == pytest.approx(res.U, rel=1e-12)
    assert info["power"] == pytest.approx(res.power, rel=1e-12)
    d = info["solver"]
    assert d["backend"] == "bem" and d["H_solved"] == pytest.approx((env.H_max,))
    # a rate limit of H_max per 0.05 T reaches the command inside the first substep:
    # cycles solved at H = 0 (the reference power), at the first substep's mean height H_max/2 and at H_max
    stats = env.solver_stats()
    assert stats["cycles_solved"] <= 3 and stats["cached_states"] == stats["cycles_solved"]
    assert stats["cache_hits"] >= 6 * env.n_substeps - stats["cycles_solved"]  # every other lookup was cached


def test_rft_fidelity_reverses_too():
    env = gym.make("flagenv/Reach-v0", fidelity="rft", channel_length=40.0, switch_time=0.05).unwrapped
    assert hold(env, 0, 3)["U"] < 0
    assert hold(env, 4, 3)["U"] > 0


def test_fractional_steps_sum_to_the_cycle_average():
    """Eight eighth-beat steps with the hairs held are one full beat."""
    b = SurrogateBackend()
    for H in (0.0, 0.06, 0.2):
        quarters = [b.rates(H, phase_key(j * 0.125, 0.125))[0] for j in range(8)]
        assert np.mean(quarters) == pytest.approx(b.cycle_average(H)[0], rel=1e-12, abs=1e-15)
        # the velocity within a beat is not constant (it has period T/2: the
        # swimmer is symmetric, so quarter beats would all be equal)
        assert np.ptp(quarters) > 1e-4


def test_solver_backend_rejects_bad_fidelity():
    fixed = load_default().fixed
    with pytest.raises(ValueError, match="envelope"):
        SolverBackend("envelope", fixed)
    with pytest.raises(ValueError, match="rigid"):
        SolverBackend("bem", fixed, Fm=1.0)


def test_flexible_hairs_need_fsi_table():
    from flagenv.fidelity.surrogate import OutOfGridError

    with pytest.raises(OutOfGridError, match="Fm"):
        make_backend("surrogate", Fm=2.0)


@pytest.mark.slow
def test_surrogate_trajectory_matches_bem_through_transients():
    """Train fast, check on the full solver: the same actions, with the hairs
    switching through every height, give the same trajectory within 2 % of
    the distance travelled."""
    kw = dict(channel_length=40.0, switch_time=3.0)
    sur = gym.make("flagenv/Reach-v0", **kw).unwrapped
    bem = gym.make("flagenv/Reach-v0", fidelity="bem", **kw).unwrapped
    sur.reset(seed=0)
    bem.reset(seed=0)
    path = 0.0
    for k in range(60):
        a = [4, 0, 2, 3, 1][(k // 6) % 5]
        _, _, _, _, i1 = sur.step(a)
        _, _, _, _, i2 = bem.step(a)
        path += abs(i1["velocity"])
        assert i2["power"] == pytest.approx(i1["power"], rel=0.02)
    assert abs(sur.x - bem.x) < 0.02 * path
