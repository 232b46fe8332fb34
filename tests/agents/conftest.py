import gymnasium as gym
import pytest

import flagenv  # noqa: F401

# the agents' Reach configuration (agents/hyperparams/ppo.yml): hold bonus off
REACH_KW = {"hold_bonus": 0.0}


@pytest.fixture
def reach():
    env = gym.make("flagenv/Reach-v0", **REACH_KW)
    yield env
    env.close()
