"""``agents.steer_baselines.StiffnessPivotSteerer``: its design table against
the channel stiffness model, its guards, one short deterministic episode."""
import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents.steer_baselines import StiffnessPivotSteerer
from flagenv.fidelity.channel_stiffness import ENV_FM_LEVELS, ChannelStiffnessModel


@pytest.fixture(scope="module")
def model():
    return ChannelStiffnessModel.load()


@pytest.fixture(scope="module")
def env():
    e = gym.make("flagenv/Navigate-v0", action_mode="stiffness")
    yield e
    e.close()


def _cm(model, i, j):
    """Body-frame U [λ/T], Ω [rad/T] on the axis (η = 0, θ = 0) at levels (upper i, lower j)."""
    r = model.cycle_mean(ENV_FM_LEVELS[i], ENV_FM_LEVELS[j], 0.0, 0.0)
    return float(r["U"]), float(r["Omega"])


def test_design_table_signs_and_magnitudes(model):
    """Softening the lower row turns clockwise (Ω < 0), its mirror counter-clockwise; the pivot pair
    turns with a smaller U than the strongest turn; the (0, j) turns' |Ω| are the model's."""
    U_p, O_p = _cm(model, *StiffnessPivotSteerer.PIVOT)
    U_s, O_s = _cm(model, 0, 3)
    assert O_p < 0 and O_s < 0
    assert _cm(model, 3, 2)[1] == pytest.approx(-O_p, rel=1e-6, abs=1e-9)  # mirror symmetry on the axis
    assert 0 < U_p < 0.5 * U_s
    assert O_p / U_p < O_s / U_s  # tighter circle: curvature |Ω|/U larger
    for j, w in enumerate(StiffnessPivotSteerer.TURN_OMEGA, start=1):
        U, O = _cm(model, 0, j)
        assert O < 0 and abs(O) == pytest.approx(w, abs=5e-5)
    assert abs(_cm(model, 0, 0)[1]) < 1e-9  # equal rows on the axis: straight
    U22, U33 = _cm(model, 2, 2)[0], _cm(model, 3, 3)[0]
    assert U22 > 0 > U33  # the hold brakes both ways


def test_rejects_height_mode():
    e = gym.make("flagenv/Navigate-v0")
    with pytest.raises(ValueError):
        StiffnessPivotSteerer(e)
    e.close()


def test_turn_direction_and_hold(env):
    ctrl = StiffnessPivotSteerer(env)
    ctrl.reset(0)
    obs = np.zeros(13, dtype=np.float32)
    obs[2] = 1.0  # heading +x on the axis
    obs[0], obs[1] = 0.0, 1.0  # target to the left (counter-clockwise): soften the upper row
    i, j = ctrl.act(env, obs)
    assert i > j
    obs[1] = -1.0  # target to the right: soften the lower row
    i, j = ctrl.act(env, obs)
    assert j > i
    obs[0], obs[1] = -0.05, 0.0  # inside the hold disc, target behind: back up
    assert tuple(ctrl.act(env, obs)) == (3, 3)


def _episode(env, seed, n=40):
    ctrl = StiffnessPivotSteerer(env)
    obs, _ = env.reset(seed=seed)
    ctrl.reset(seed)
    acts, total = [], 0.0
    for _ in range(n):
        a = ctrl.act(env, obs)
        acts.append(tuple(int(v) for v in a))
        obs, r, term, trunc, _ = env.step(a)
        total += r
        if term or trunc:
            break
    return acts, total


def test_short_episode_deterministic_and_progresses(env):
    a1, r1 = _episode(env, 3)
    a2, r2 = _episode(env, 3)
    assert a1 == a2 and r1 == r2
    assert r1 > 0  # it closes on the target (reward_progress dominates)
