"""The batched 2-D envs (flagenv/envs/vector_2d.py) against the single env."""
import gymnasium as gym
import numpy as np
import pytest

from flagenv.envs.register_2d import register_2d

register_2d()


@pytest.mark.parametrize("env_id", ["flagenv/Navigate-v0", "flagenv/NavigateContinuous-v0", "flagenv/Transit-v0"])
def test_vector_matches_single_envs(env_id):
    n, steps = 4, 120
    kw = {"channel_length": 4.0} if "Navigate" in env_id else {}
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    singles = [gym.make(env_id, **kw) for _ in range(n)]
    obs_v, _ = vec.reset(seed=10)
    obs_s = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_allclose(obs_v, np.stack(obs_s), rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(0)
    done = np.zeros(n, bool)
    for k in range(steps):
        if "Continuous" in env_id:
            acts = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        else:
            acts = rng.integers(0, 3, (n, 2))
        obs_v, r_v, te_v, tr_v, info = vec.step(acts)
        for i, e in enumerate(singles):
            if done[i]:
                continue
            o, r, te, tr, inf = e.step(acts[i])
            np.testing.assert_allclose(obs_v[i], o, rtol=1e-5, atol=1e-5, err_msg=f"env {i} step {k}")
            assert r_v[i] == pytest.approx(r, rel=1e-6, abs=1e-8)
            assert te_v[i] == te and tr_v[i] == tr
            assert info["wall_contact"][i] == inf["wall_contact"]
            if te or tr:
                done[i] = True
    vec.close()


def test_vector_refuses_bem_and_rendering():
    with pytest.raises(ValueError, match="surrogate"):
        gym.make_vec("flagenv/Navigate-v0", num_envs=2, vectorization_mode="vector_entry_point", fidelity="bem")
    with pytest.raises(ValueError, match="render"):
        gym.make_vec("flagenv/Navigate-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     render_mode="rgb_array")
