"""Navigate (flagenv/envs/navigate.py): the target, holding, rewards."""
import math

import gymnasium as gym
import numpy as np
import pytest

from flagenv.envs.navigate import NavigateEnv
from flagenv.envs.register_2d import register_2d

register_2d()


def test_random_targets_inside_and_start_away_from_them():
    env = NavigateEnv()
    for s in range(30):
        _, info = env.reset(seed=s)
        tx, ty = info["target"]
        env.check_target((tx, ty))
        env.check_pose(info["pose"])
        assert math.hypot(info["pose"][0] - tx, info["pose"][1] - ty) >= 3 * env.tolerance


def test_hold_at_the_target_is_a_success():
    env = NavigateEnv(hold_beats=4.0, beats_per_step=2.0, target=(3.0, 0.0), success_bonus=1.0, hold_bonus=0.1,
                      gamma=0.9)
    env.reset(seed=0, options={"start_pose": (3.0, 0.0, 0.0)})
    _, r1, term1, _, i1 = env.step(np.array([1, 1]))
    assert not term1 and i1["hold_count"] == 1 and i1["reward_bonus"] == pytest.approx(0.9 * 0.1)
    _, r2, term2, _, i2 = env.step(np.array([1, 1]))
    assert term2 and i2["is_success"] and i2["reward_bonus"] == pytest.approx(0.0 - 0.1 + 1.0)
    assert r2 == pytest.approx(sum(v for k, v in i2.items() if k.startswith("reward_")))


def test_progress_reward_is_the_distance_gained():
    env = gym.make("flagenv/Navigate-v0").unwrapped
    env.reset(seed=1)
    d0 = env.distance()
    _, _, _, _, info = env.step(np.array([2, 2]))
    assert info["reward_progress"] == pytest.approx(env.w_progress * (d0 - info["distance"]), rel=1e-12)
    assert info["reward_switch"] == pytest.approx(-env.w_switch * 2.0)  # both rows commanded 0 -> H_max
    assert info["reward_power"] < 0


def test_a_pursuit_steerer_reaches_a_target():
    """A hand-written steerer (turn toward the target with one row, then go
    with both) brings the swimmer within the tolerance: the task is
    solvable with these physics."""
    env = NavigateEnv(target=(4.0, 0.3), tolerance=0.2, hold_beats=2.0)
    obs, _ = env.reset(seed=0, options={"start_pose": (1.5, -0.3, 0.0)})
    for _ in range(400):
        along, across = obs[0], obs[1]
        ang = math.atan2(across, along)  # the target's bearing from the body's +x axis (tall rows swim +x)
        if abs(ang) < 0.3:
            a = np.array([2, 2])
        else:
            a = np.array([0, 2]) if ang > 0 else np.array([2, 0])  # the lower row alone turns it counter-clockwise
        obs, r, term, trunc, info = env.step(a)
        if term:
            break
    assert term and info["is_success"]


@pytest.mark.parametrize("env_id", ["flagenv/Navigate-v0", "flagenv/TransitContinuous-v0"])
def test_2d_ids_refuse_both_in_one_line_and_take_height_and_stiffness(env_id):
    # the channel stiffness model holds one hair height (1/8): heights and rigidities are not switched together
    with pytest.raises(ValueError, match="H = 1/8") as e:
        gym.make(env_id, action_mode="both")
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="not one of"):
        gym.make(env_id, action_mode="rigidity")
    for mode in ("height", "stiffness"):
        gym.make(env_id, action_mode=mode).close()
