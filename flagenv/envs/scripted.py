"""Hand-written actions for any flagenv task (not trained agents): what
``flagenv render --policy`` plays, and what the 2-D pursuit baseline
(``agents.steer_baselines.PursuitSteerer``) calls.

- "random": a sample of the action space;
- "hold-max" / "hold-min": the largest / smallest command;
- "bang-bang": on the 1-D tasks, extend (swim +x) when the target lies
  ahead and retract otherwise; on the 2-D tasks, pursuit (turn toward the
  target with one row, go with both once it lies within 0.3 rad of the
  heading).
"""
from __future__ import annotations

import math

import numpy as np

POLICIES = ("bang-bang", "random", "hold-max", "hold-min")


def scripted_action(name, env, obs):
    """A hand-written action ``name`` for ``env`` at ``obs`` (module docstring)."""
    space = env.action_space
    if hasattr(space, "nvec"):  # MultiDiscrete (the 2-D tasks' rows, or "both")
        hi, lo = np.asarray(space.nvec) - 1, np.zeros_like(space.nvec)
    else:
        hi = space.n - 1 if hasattr(space, "n") else np.ones(space.shape, np.float32)
        lo = 0 if hasattr(space, "n") else -np.ones(space.shape, np.float32)
    if name == "random":
        return space.sample()
    if name == "hold-max":
        return hi
    if name == "hold-min":
        return lo
    from .registration import ENV_IDS_2D

    if env.spec is not None and env.spec.id in ENV_IDS_2D:
        # 2-D: pursuit.  Turn toward the target with one row (the lower row alone turns the swimmer
        # counter-clockwise), and go with both rows tall once it lies within 0.3 rad of the heading.
        bearing = math.atan2(obs[1], obs[0])  # the target in the body frame
        if abs(bearing) < 0.3:
            return np.array([hi[0], hi[1]], dtype=np.asarray(hi).dtype)
        return np.array([lo[0], hi[1]] if bearing > 0 else [hi[0], lo[1]], dtype=np.asarray(hi).dtype)
    # bang-bang toward the target: extend (swim +x) when it lies ahead, retract otherwise
    return hi if obs[0] > 0 else lo
