"""Transit (flagenv/envs/transit.py): crossing the goal line, failing on a
side wall, the flow against it."""
import math

import gymnasium as gym
import numpy as np
import pytest

from flagenv.envs.register_2d import register_2d
from flagenv.envs.transit import TransitEnv

register_2d()


def test_registered_transit_flows_against_and_observes_it():
    env = gym.make("flagenv/Transit-v0").unwrapped
    obs, info = env.reset(seed=0)
    assert env.flow_speed == -0.01 and env.observe_flow and obs.shape == (14,)
    assert info["pose"][0] == pytest.approx(env.start_x)
    assert obs[12] < 0  # the local flow runs toward -x


def test_crossing_the_goal_line_is_a_success():
    env = TransitEnv(success_bonus=5.0)
    env.reset(seed=0, options={"start_pose": (env.x_goal - 0.01, 0.0, 0.0)})
    env.H_top = env.H_bot = env.cmd_top = env.cmd_bot = env.H_max  # tall rows: swims +x body, faster than the flow
    _, r, term, _, info = env.step(np.array([2, 2]))
    assert term and info["is_success"] and info["reward_bonus"] == 5.0
    assert info["reward_progress"] == pytest.approx(env.w_progress * (env.x - (env.x_goal - 0.01)))


def test_touching_a_side_wall_ends_the_episode():
    env = TransitEnv(contact_penalty=5.0)
    ey = env.extents(math.pi / 3)[1]
    env.reset(seed=0, options={"start_pose": (2.0, -(0.5 * env.W - ey - 0.005), -math.pi / 3)})
    env.H_top = env.H_bot = env.cmd_top = env.cmd_bot = env.H_max
    for _ in range(20):
        _, r, term, _, info = env.step(np.array([2, 2]))
        if term:
            break
    assert term and info["failed"] and not info["is_success"] and info["side_contact"]
    assert info["reward_wall"] == -5.0 and info["contacts"][0]["wall"] == "bottom"
    keep = TransitEnv(terminate_on_contact=False)
    keep.reset(seed=0, options={"start_pose": (2.0, -(0.5 * env.W - ey - 0.005), -math.pi / 3)})
    keep.H_top = keep.H_bot = keep.cmd_top = keep.cmd_bot = keep.H_max
    _, _, term, _, info = keep.step(np.array([2, 2]))
    assert not term and info["side_contact"]


def test_against_the_flow_the_axis_is_slower():
    """With rows held tall and straight, the flow u_c (1 - (2y/W)^2) costs
    more ground on the axis than near the wall."""
    gains = []
    for y in (0.0, 0.6):
        env = TransitEnv(flow_speed=-0.02, walls="free")
        env.reset(seed=0, options={"start_pose": (1.0, y, 0.0)})
        env.H_top = env.H_bot = env.cmd_top = env.cmd_bot = env.H_max
        x0 = env.x
        env.step(np.array([2, 2]))
        gains.append(env.x - x0)
    assert gains[0] < gains[1] and gains[1] > 0
    assert gains[1] - gains[0] == pytest.approx(2.0 * 0.02 * 0.36, rel=0.02)  # 2 beats x (u(0.6) - u(0))


def test_start_x_must_leave_room():
    with pytest.raises(ValueError, match="start_x=5.5"):
        TransitEnv(start_x=5.5)
