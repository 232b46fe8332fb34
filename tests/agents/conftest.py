import gymnasium as gym
import pytest

import flagenv  # noqa: F401

# the agents' Reach configuration (agents/hyperparams/ppo.yml env_kwargs): the env's defaults
REACH_KW = {}


@pytest.fixture
def reach():
    env = gym.make("flagenv/Reach-v0", **REACH_KW)
    yield env
    env.close()
