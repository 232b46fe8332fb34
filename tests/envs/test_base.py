"""Behaviour shared by every task (flagenv/envs/base.py)."""
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flagenv.envs import EnvSolverError
from flagenv.physics.errors import SolverError

from .conftest import rollout, sample_actions

REWARD_KEYS = ("reward_progress", "reward_power", "reward_switch", "reward_bonus")


def test_same_seed_same_actions_identical(env_id):
    acts = sample_actions(gym.make(env_id).action_space, 120, seed=3)
    o1, r1, _ = rollout(gym.make(env_id), acts, seed=11)
    o2, r2, _ = rollout(gym.make(env_id), acts, seed=11)
    assert len(o1) == len(o2)
    for a, b in zip(o1, o2):
        np.testing.assert_array_equal(a, b)
    assert r1 == r2
    o3, _, _ = rollout(gym.make(env_id), acts, seed=12)
    assert not np.array_equal(o1[0], o3[0])


@pytest.mark.parametrize("kwargs", [{}, {"beats_per_step": 0.3, "switch_model": "rate"},
                                    {"drift_speed": 0.02, "drift_period": 7.0}])
def test_reward_is_sum_of_terms_and_velocity_is_dx_dt(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    acts = sample_actions(env.action_space, 200, seed=5)
    obs, _ = env.reset(seed=2)
    x = env.unwrapped.x
    for a in acts:
        obs, r, term, trunc, info = env.step(a)
        terms = [info[k] for k in REWARD_KEYS]
        assert r == pytest.approx(sum(terms), abs=1e-12)
        assert sorted(k for k in info if k.startswith("reward_")) == sorted(REWARD_KEYS)
        dt = env.unwrapped.step_beats
        assert info["velocity"] == pytest.approx((info["x"] - x) / dt, rel=1e-12, abs=1e-15)
        for k in ("x", "U", "power", "energy", "H", "H_cmd", "fidelity", "solver", "t"):
            assert k in info
        assert info["power"] > 0
        x = info["x"]
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        if term or trunc:
            break


def test_pickle_round_trip(env_id):
    env = gym.make(env_id, beats_per_step=0.5, switch_time=2.0)
    env.reset(seed=4)
    acts = sample_actions(env.action_space, 30, seed=1)
    for a in acts[:10]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in acts[10:]:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = clone.step(a)
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
    # EzPickle re-creates from the constructor arguments
    fresh = pickle.loads(pickle.dumps(env.unwrapped))
    assert fresh.config == env.unwrapped.config


@pytest.mark.parametrize("bad", [5, -1, 2.0, np.array([1, 2]), "1", None, True])
def test_discrete_action_outside_space_raises(bad):
    env = gym.make("flagenv/Reach-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in Discrete"):
        env.step(bad)


@pytest.mark.parametrize("bad", [np.array([1.5], np.float32), np.array([np.nan], np.float32),
                                 np.array([0.1, 0.2], np.float32), np.array([[0.1]]), 2.0])
def test_continuous_action_outside_space_raises(bad):
    env = gym.make("flagenv/ReachContinuous-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in Box"):
        env.step(bad)


def test_numpy_integer_actions_accepted():
    env = gym.make("flagenv/Reach-v0").unwrapped
    env.reset(seed=0)
    env.step(np.int64(3))
    env.step(np.array(2))
    env.step(np.array([1]))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), bps=st.sampled_from([0.25, 0.5, 1.0, 1.7, 3.0]),
       switch=st.floats(0.1, 20.0), drift=st.floats(0.0, 0.1), cont=st.booleans(), model=st.sampled_from(["lag", "rate"]))
def test_observations_finite_and_in_bounds(seed, bps, switch, drift, cont, model):
    env = gym.make("flagenv/ReachContinuous-v0" if cont else "flagenv/Shuttle-v0", beats_per_step=bps,
                   switch_time=switch, drift_speed=drift, observe_drift=drift > 0, switch_model=model)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(60):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and obs.dtype == np.float32
        assert env.observation_space.contains(obs)
        assert math.isfinite(r)
        if term or trunc:
            break


def test_phase_observed_only_for_fractional_steps():
    assert gym.make("flagenv/Reach-v0").observation_space.shape == (5,)
    assert gym.make("flagenv/Reach-v0", beats_per_step=2.0).observation_space.shape == (5,)
    env = gym.make("flagenv/Reach-v0", beats_per_step=0.25)
    assert env.observation_space.shape == (7,)
    obs, _ = env.reset(seed=0)
    phases = []
    for _ in range(4):
        obs, *_ = env.step(0)
        phases.append(math.atan2(obs[5], obs[4]) / (2 * math.pi) % 1.0)
    np.testing.assert_allclose(phases, [0.25, 0.5, 0.75, 0.0], atol=1e-6)


def test_drift_hidden_by_default_and_moves_swimmer():
    kw = dict(drift_speed=0.05, drift_period=40.0)
    env = gym.make("flagenv/Reach-v0", **kw)
    assert env.observation_space.shape == (5,)
    env_obs = gym.make("flagenv/Reach-v0", observe_drift=True, **kw)
    assert env_obs.observation_space.shape == (6,)
    still = gym.make("flagenv/Reach-v0")
    env.reset(seed=1)
    still.reset(seed=1)
    _, _, _, _, i1 = env.step(2)
    _, _, _, _, i0 = still.step(2)
    assert i1["drift"] != 0.0
    assert i1["velocity"] == pytest.approx(i1["U"] + i1["drift"], rel=1e-9)
    assert i1["power"] == pytest.approx(i0["power"], rel=1e-12)  # a uniform flow does no work on the swimmer


def test_end_walls_stop_the_swimmer():
    env = gym.make("flagenv/Reach-v0", channel_length=2.0).unwrapped
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, _, info = env.step(0)  # retracted: swims -x into the left stop
    assert info["x"] == env.x_lo and info["wall_contact"]
    assert info["velocity"] == 0.0


def test_hair_lag_and_rate_limit():
    lag = gym.make("flagenv/Reach-v0", switch_time=2.0, solver_dt=0.25).unwrapped
    lag.reset(seed=0)
    lag.step(4)
    assert lag.H == pytest.approx(lag.H_max * (1 - math.exp(-1.0 / 2.0)), rel=1e-12)
    rate = gym.make("flagenv/Reach-v0", switch_time=2.0, switch_model="rate").unwrapped
    rate.reset(seed=0)
    rate.step(4)
    assert rate.H == pytest.approx(0.5 * rate.H_max, rel=1e-12)
    rate.step(4)
    assert rate.H == rate.H_max


@pytest.mark.parametrize("mode", ["stiffness", "both"])
def test_stiffness_modes_name_the_missing_data_and_its_command(mode, tmp_path):
    """Until the (H, Fm) table ships, the default fidelity (transient) says
    which file is missing and which command builds it, in one line."""
    with pytest.raises(FileNotFoundError, match=r"stiffness map .*none\.json not found.*build_stiffness_map\.py") as e:
        gym.make("flagenv/Reach-v0", action_mode=mode, stiffness_map=str(tmp_path / "none.json"))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("kwargs, match", [
    ({"walls": "noslip"}, "walls"), ({"fidelity": "magic"}, "fidelity"), ({"H_max": 0.3}, "H_max"),
    ({"beats_per_step": float("nan")}, "beats_per_step"), ({"n_levels": 1}, "n_levels"),
    ({"switch_time": 0.0}, "switch_time"), ({"Fm": 2.0}, "Fm"), ({"fidelity": "fsi"}, "Fm"),
    ({"render_mode": "ascii"}, "render_mode"),
])
def test_bad_arguments_raise(kwargs, match):
    from flagenv.envs import ReachEnv

    with pytest.raises(ValueError, match=match):
        ReachEnv(**kwargs)


def test_solver_failure_raises_with_state(monkeypatch):
    """A solver rung that fails inside step raises EnvSolverError carrying
    what is needed to reproduce the failure."""
    import flagenv.fidelity.solve as solve

    env = gym.make("flagenv/Shuttle-v0", fidelity="rft").unwrapped
    env.reset(seed=7)
    env.step(0)

    class Broken:
        def cycle(self):
            raise SolverError("LU factorisation failed", t=0.25)

    monkeypatch.setattr(solve, "make_solver", lambda params, fidelity, **kw: Broken())
    with pytest.raises(EnvSolverError) as ei:
        env.step(3)
    s = ei.value.state
    assert s["n_steps"] == 1 and s["H_cmd_new"] == env._levels[3]
    assert s["x"] == env.x and "LU factorisation" in s["error"]
    assert s["kwargs"]["fidelity"] == "rft" and s["kwargs"]["action_type"] == "discrete"
    assert isinstance(ei.value.__cause__, SolverError)
    # the state recreates the env
    monkeypatch.undo()
    again = type(env)(**s["kwargs"])
    assert again.config == env.config
