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
