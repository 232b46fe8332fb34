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


def return_from(env, controller, target, x0) -> float:
    """The undiscounted return of ``controller`` on a Reach env reset and
    then placed at (target, start x)."""
    env.reset(seed=0)
    u = env.unwrapped
    u.target, u.x = target, x0
    R = 0.0
    while True:
        _, r, term, trunc, _ = env.step(controller.act(env))
        R += r
        if term or trunc:
            return R
