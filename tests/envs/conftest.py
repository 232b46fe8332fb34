import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401  (registers the ids)
from flagenv.envs import ENV_IDS


def rollout(env, actions, seed):
    """Observations, rewards and infos of ``env`` under a fixed action list."""
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards, infos = [], []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return out, rewards, infos


@pytest.fixture(params=ENV_IDS)
def env_id(request):
    return request.param


def sample_actions(space, n, seed):
    space.seed(seed)
    return [space.sample() for _ in range(n)]


__all__ = ["rollout", "sample_actions", "gym", "np"]
