"""Hand-written baselines of the 2-D steering tasks (Navigate, Transit).

Same interface as ``agents.baselines``: ``reset(seed)`` at the start of an
episode, ``action = ctrl.act(env, obs)``.

* ``PursuitSteerer`` -- turn toward the target, then go: the pursuit rule
  that ``flagenv render`` drives the 2-D ids with
  (``flagenv.envs.scripted.scripted_action``, policy "bang-bang"), called
  here, not copied.  From the observation's body-frame target (obs[0],
  obs[1]) it takes the bearing
  β = atan2(across, along); with |β| < 0.3 rad it commands both rows tall
  (the swimmer goes +x body at ≈ 0.035 λ/T), else one row only (the lower
  row alone turns it counter-clockwise, the upper clockwise, Ω ≈ ∓0.018
  rad/T at the channel centre).  It never stops, so in Navigate it
  overshoots the tolerance disc unless the hold is short; for Transit the
  target is the goal line's centre (ℓ − goal_margin, 0).
* ``RandomPolicy`` -- ``agents.baselines.RandomPolicy`` (uniform samples of
  the action space, seeded per episode).
"""
from __future__ import annotations

from flagenv.envs.scripted import scripted_action

from .baselines import RandomPolicy


class PursuitSteerer:
    """Turn toward the target, then go (the module docstring)."""

    name = "pursuit"

    def __init__(self, env=None):
        pass

    def reset(self, seed=None):
        pass

    def act(self, env, obs):
        return scripted_action("bang-bang", env, obs)


def steer_baselines(env) -> dict:
    """The 2-D tasks' baselines by name: pursuit and random."""
    return {"pursuit": PursuitSteerer(env), "random": RandomPolicy(env)}


__all__ = ["PursuitSteerer", "RandomPolicy", "steer_baselines"]
