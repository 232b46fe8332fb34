"""The batched vector entry point (flagenv/envs/vector.py) against single envs."""
import gymnasium as gym
import numpy as np
import pytest

N = 6


def serial_rollout(env_id, actions, seed, **kwargs):
    """n single envs under NEXT_STEP autoreset, the vector env's convention."""
    envs = [gym.make(env_id, **kwargs) for _ in range(N)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    done = [False] * N
    out_obs, out_r, out_term, out_trunc = [np.stack(obs)], [], [], []
    for a in actions:
        o, r, te, tr = [], [], [], []
        for i, e in enumerate(envs):
            if done[i]:
                oi, _ = e.reset()
                ri, tei, tri = 0.0, False, False
            else:
                oi, ri, tei, tri, _ = e.step(a[i])
            done[i] = tei or tri
            o.append(oi), r.append(ri), te.append(tei), tr.append(tri)
        out_obs.append(np.stack(o)), out_r.append(r), out_term.append(te), out_trunc.append(tr)
    return np.array(out_obs), np.array(out_r), np.array(out_term), np.array(out_trunc)


def vector_rollout(env_id, actions, seed, **kwargs):
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
    obs, _ = venv.reset(seed=seed)
    out_obs, out_r, out_term, out_trunc = [obs], [], [], []
    for a in actions:
        obs, r, te, tr, info = venv.step(a)
        if "reward_progress" in info:  # absent when every env was reset in this step (as in SyncVectorEnv)
            assert np.allclose(r, sum(info[k] for k in ("reward_progress", "reward_power", "reward_switch",
                                                        "reward_bonus")), atol=1e-12)
        out_obs.append(obs), out_r.append(r), out_term.append(te), out_trunc.append(tr)
    venv.close()
    return np.array(out_obs), np.array(out_r), np.array(out_term), np.array(out_trunc)


@pytest.mark.parametrize("env_id, kwargs", [
    ("flagenv/Reach-v0", {"max_episode_steps": 40, "hold_beats": 3}),
    ("flagenv/ReachContinuous-v0", {"max_episode_steps": 25, "beats_per_step": 0.3, "switch_model": "rate"}),
    ("flagenv/Shuttle-v0", {"max_episode_steps": 50, "channel_length": 2.0, "drift_speed": 0.01,
                            "observe_drift": True}),
    ("flagenv/ShuttleContinuous-v0", {"beats_per_step": 0.5}),
])
def test_vector_matches_serial(env_id, kwargs):
    space = gym.make(env_id).action_space
    space.seed(0)
    # biased toward the extremes, so that episodes end and autoreset is exercised
    actions = []
    for k in range(120):
        if isinstance(space, gym.spaces.Discrete):
            actions.append(np.array([(4 if (k // 15 + i) % 2 else 0) if k % 3 else space.sample()
                                     for i in range(N)]))
        else:
            actions.append(np.stack([space.sample() for _ in range(N)]))
    max_steps = kwargs.pop("max_episode_steps", None)
    if max_steps is not None:
        vkw = dict(kwargs, max_episode_steps=max_steps)
        skw = dict(kwargs, max_episode_steps=max_steps)
    else:
        vkw = skw = kwargs
    so, sr, ste, str_ = serial_rollout(env_id, actions, 100, **skw)
    vo, vr, vte, vtr = vector_rollout(env_id, actions, 100, **vkw)
    np.testing.assert_allclose(vo, so, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(vr, sr, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(vte, ste)
    np.testing.assert_array_equal(vtr, str_)
    assert vtr.any() or vte.any() or max_steps is None


def test_vector_spaces_and_bad_actions():
    venv = gym.make_vec("flagenv/Reach-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert venv.num_envs == 4
    assert venv.observation_space.shape == (4, 5)
    assert venv.single_action_space == gym.spaces.Discrete(5)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="outside"):
        venv.step(np.array([0, 1, 2, 9]))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.array([0, 1]))


def test_vector_refuses_solver_fidelities():
    with pytest.raises(ValueError, match="surrogate"):
        gym.make_vec("flagenv/Reach-v0", num_envs=2, vectorization_mode="vector_entry_point", fidelity="rft")


def test_async_vector_env():
    venv = gym.make_vec("flagenv/Shuttle-v0", num_envs=2, vectorization_mode="async")
    obs, _ = venv.reset(seed=0)
    for _ in range(5):
        obs, r, te, tr, info = venv.step(np.array([4, 0]))
    assert obs.shape == (2, 5) and np.all(np.isfinite(obs))
    venv.close()


def test_sb3_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # "module:id" makes each worker import flagenv (and so register the ids) itself
    venv = make_vec_env("flagenv:flagenv/ReachContinuous-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    obs = venv.reset()
    for _ in range(5):
        obs, r, done, info = venv.step(np.zeros((2, 1), np.float32))
    assert obs.shape == (2, 5) and np.all(np.isfinite(obs))
    venv.close()


def assert_same_info(vi, si, path=""):
    """Two vector infos with the same keys, masks, dtypes and values."""
    assert sorted(vi) == sorted(si), (path, sorted(set(vi) ^ set(si)))
    for k, s in si.items():
        v = vi[k]
        if isinstance(s, dict):
            assert isinstance(v, dict), path + k
            assert_same_info(v, s, path + k + ".")
            continue
        assert isinstance(v, np.ndarray) and v.shape == s.shape and v.dtype == s.dtype, (path + k, v, s)
        if s.dtype.kind == "f":
            np.testing.assert_allclose(v, s, rtol=1e-9, atol=1e-12, err_msg=path + k)
        else:
            np.testing.assert_array_equal(v, s, err_msg=path + k)


def steer(obs, k):
    """Env 0 heads for its station and hovers there (successes, deliveries);
    the others switch between the extremes (time limits, wall contacts)."""
    a = np.where((k // 7 + np.arange(len(obs))) % 2, 4, 0)
    d = obs[0, 0]
    a[0] = 4 if d > 0.01 else 0 if d < -0.01 else 2
    return a


@pytest.mark.parametrize("env_id, kwargs", [
    ("flagenv/Reach-v0", {"max_episode_steps": 40, "hold_beats": 3, "channel_length": 2.0}),
    ("flagenv/Shuttle-v0", {"max_episode_steps": 60, "channel_length": 1.6, "station_margin": 0.1}),
])
def test_vector_info_has_the_serial_keys_in_the_vector_layout(env_id, kwargs):
    """Step and reset info equal SyncVectorEnv's over the serial envs: the
    same keys, `_key` masks (autoreset steps included), dtypes and values."""
    sync = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(N)])
    venv = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
    so, si = sync.reset(seed=3)
    vo, vi = venv.reset(seed=3)
    assert_same_info(vi, si)
    assert {"H", "_H", "fidelity", "_fidelity"} <= set(vi)
    seen = {"autoreset": False, "event": False}
    for k in range(150):
        a = steer(so, k)
        so, sr, ste, strc, si = sync.step(a)
        vo, vr, vte, vtr, vi = venv.step(a)
        np.testing.assert_allclose(vo, so, rtol=1e-6, atol=1e-6)
        assert_same_info(vi, si)
        if "_t" not in vi:  # every env was reset in this step: reset keys only, in both
            assert not (vte | vtr).any() and "_x" in vi
            seen["autoreset"] = True
            continue
        assert ("is_success" if "Reach" in env_id else "deliveries") in vi and "solver" in vi
        seen["autoreset"] |= not vi["_t"].all()
        seen["event"] |= bool(vi["is_success"].any()) if "Reach" in env_id else "delivery" in list(vi["event"])
    assert seen["autoreset"] and seen["event"], seen
    sync.close()
    venv.close()
