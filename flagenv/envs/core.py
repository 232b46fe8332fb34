"""The pieces every flagenv env shares, 1-D and 2-D alike: argument
validation, the solver-failure error, the clocks, rendering and closing.

``EnvCore`` is the base of ``SwimmerChannelEnv`` (base.py: Reach, Shuttle)
and ``SwimmerPoseEnv`` (pose.py: Navigate, Transit).  Each of them composes
the same three layers: the actuator layer (``actuators.Actuators``), a
physics model (``models.SwimmerModel``) and the task (the subclass's
hooks).  Seeding is Gymnasium's (``reset(seed=...)`` seeds ``np_random``;
the vector envs give env i the seed ``seed + i``, ``seed_list``).
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from ..fidelity.surrogate import OutOfGridError
from ..physics.errors import NearContactError, SolverError

GAMMA = 0.99  # default discount of shaping potentials: the PPO gamma of flagenv/Reach-v0 (agents/hyperparams/ppo.yml)
V_REF = 0.05  # [λ/T] scale of the velocity observations
V_OBS_MAX = 1.0  # [λ/T] bound of the observed velocity: the wave speed c = λ/T
# the failures of a model inside ``step`` that become EnvSolverError (with the state to reproduce them)
SOLVER_FAILURES = (SolverError, NearContactError, OutOfGridError, FloatingPointError)


class EnvSolverError(RuntimeError):
    """The physics failed inside ``step``.  ``state`` holds everything needed
    to reproduce it: the env's arguments, x, t, H, H_cmd, the step count and
    the original exception (also chained as ``__cause__``)."""

    def __init__(self, message: str, state: dict):
        super().__init__(f"{message}; state={state}")
        self.state = state


def same(a, b) -> bool:
    """Whether an argument equals its default (tuples and lists alike)."""
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return list(a) == list(b)
    return type(a) is type(b) and a == b if a is not None and b is not None else a is b


def check_real(name, v, lo=None, hi=None, lo_open=False) -> float:
    """``v`` as a finite float in [lo, hi] (or (lo, hi] with ``lo_open``); a one-line ValueError otherwise."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{name}={v!r} must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and v > hi:
        raise ValueError(f"{name}={v!r} must be <= {hi}")
    return v


def check_choice(name: str, v, choices: tuple):
    """``v`` if it is one of ``choices``, else a one-line ValueError."""
    if v not in choices:
        raise ValueError(f"{name}={v!r} is not one of {choices}")
    return v


def check_levels(name: str, n) -> int:
    """A number of discrete levels: an integer >= 2."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"{name}={n!r} must be an integer >= 2")
    return int(n)


def check_nonnegative(**values) -> None:
    """Each keyword a finite number >= 0 (the tasks' own weights and times)."""
    for name, v in values.items():
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name}={v!r} must be a finite number >= 0")


def clock(beats_per_step: float, solver_dt: float):
    """The two clocks: (n_substeps, dt [T]) of a control step of ``beats_per_step``
    beats in solver steps of at most ``solver_dt``."""
    n = max(1, math.ceil(beats_per_step / solver_dt - 1e-9))
    return n, beats_per_step / n


class EnvCore(gym.Env, EzPickle):
    """The shared base of the 1-D and the 2-D envs: render modes, the
    renderer's life cycle (``_make_renderer`` is the family's hook)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 15}
    _renderer = None

    def _check_render_mode(self, render_mode) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode

    def _make_renderer(self):
        raise NotImplementedError

    def _finish_step(self, st: dict, step_info: dict):
        """The end of every ``step``, after the physics and the task's update:
        the task's reward terms (``_reward``), termination, the info (the
        family's ``step_info``, the terms, the task's ``_info``), the human
        render; returns the Gymnasium 5-tuple (truncation is the TimeLimit's)."""
        terms = self._reward(st)
        reward = float(sum(terms.values()))
        terminated = self._is_terminated()
        step_info.update(terms)  # in place: the step's info, then the terms, then the task's
        step_info.update(self._info(st))
        self._last = st
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, False, step_info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            self._renderer = self._make_renderer()
        frame = self._renderer.frame()
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


__all__ = ["EnvCore", "EnvSolverError", "SOLVER_FAILURES", "check_real", "check_choice", "check_levels",
           "check_nonnegative", "clock", "same", "GAMMA", "V_REF", "V_OBS_MAX"]
