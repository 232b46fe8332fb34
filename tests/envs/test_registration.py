import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from flagenv.envs import ENV_IDS


def test_ids_registered_with_time_limits():
    assert len(ENV_IDS) == 4
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.namespace == "flagenv"
        assert spec.max_episode_steps is not None and spec.max_episode_steps > 0
        assert spec.vector_entry_point is not None


def test_register_is_idempotent():
    from flagenv.envs import register_envs

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()


@pytest.mark.parametrize("kwargs", [{}, {"beats_per_step": 0.5}, {"drift_speed": 0.01, "observe_drift": True}])
def test_gymnasium_check_env_no_warnings(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_gymnasium_check_env_render(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
    env.close()


def test_sb3_check_env_no_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    env.close()


@pytest.mark.parametrize("fidelity", ["rft", pytest.param("bem", marks=pytest.mark.slow)])
def test_check_env_on_solver_rungs(fidelity):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make("flagenv/ReachContinuous-v0", fidelity=fidelity)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env, warn=True)
