"""The hand-written stiffness steerer (agents/steer_baselines.py): its turns
have the sign the channel stiffness model gives, and it steers."""
import math

import gymnasium as gym
import numpy as np
import pytest

import flagenv  # noqa: F401
from agents.steer_baselines import StiffnessSteerer
from flagenv.fidelity.channel_stiffness import ENV_FM_LEVELS, load_default


@pytest.mark.parametrize("pose", [(0.0, 0.0), (0.4, 0.3), (-0.5, -0.6), (0.2, 2.0)])
def test_softening_a_row_turns_the_swimmer_away_from_that_row(pose):
    # the physics, from the model: a soft lower row turns it clockwise, a soft upper row counter-clockwise
    eta, theta = pose
    m = load_default()
    stiff, soft = ENV_FM_LEVELS[0], ENV_FM_LEVELS[StiffnessSteerer.TURN_LEVEL]
    assert m.cycle_mean(stiff, soft, eta, theta)["Omega"] < -5e-3
    assert m.cycle_mean(soft, stiff, eta, theta)["Omega"] > 5e-3


@pytest.mark.parametrize("env_id", ["flagenv/Navigate-v0", "flagenv/NavigateContinuous-v0"])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_steerer_turns_toward_a_target_on_either_side(env_id, side):
    env = gym.make(env_id, action_mode="stiffness")
    ctrl = StiffnessSteerer(env)
    obs, _ = env.reset(seed=0, options={"start_pose": (2.0, 0.0, 0.0), "target": (2.5, 0.6 * side)})
    ctrl.reset(0)
    a = ctrl.act(env, obs)
    obs, *_ = env.step(a)
    obs, *_ = env.step(ctrl.act(env, obs))
    th = env.unwrapped.theta
    assert side * th > 0.01  # turned toward the target's side
    # its command softens the row on the side away from the turn
    u = env.unwrapped
    Fm_top, Fm_bot = math.exp(u.Scmd_top), math.exp(u.Scmd_bot)
    assert (Fm_top > Fm_bot) == (side > 0)


def test_the_steerer_refuses_the_height_mode():
    with pytest.raises(ValueError, match="stiffness"):
        StiffnessSteerer(gym.make("flagenv/Navigate-v0"))
    with pytest.raises(ValueError, match="five rigidity levels"):
        StiffnessSteerer(gym.make("flagenv/Navigate-v0", action_mode="stiffness", n_stiffness_levels=3))


def test_the_steerer_reaches_and_holds_a_target():
    env = gym.make("flagenv/Navigate-v0", action_mode="stiffness")
    ctrl = StiffnessSteerer(env)
    obs, _ = env.reset(seed=0, options={"start_pose": (1.5, 0.0, 0.0), "target": (3.0, 0.3)})
    ctrl.reset(0)
    for _ in range(400):
        obs, r, term, trunc, info = env.step(ctrl.act(env, obs))
        if term:
            break
    assert term and info["is_success"]
