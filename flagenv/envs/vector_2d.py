"""Batched numpy implementation of the 2-D tasks at surrogate fidelity, for

    gymnasium.make_vec("flagenv/Navigate-v0", num_envs=1024, vectorization_mode="vector_entry_point")

It steps all envs at once with the arithmetic of the single env
(``pose.SwimmerPoseEnv._advance``: per-row lag, the surrogate's velocities,
exact arcs, the flow, hard contact; one numba kernel, ``kernels_2d``), and gives the same
trajectories as ``num_envs`` single envs seeded ``seed, seed + 1, ...``
(the resets are the single env's own ``_task_reset`` on a template).
Autoreset is Gymnasium's ``NEXT_STEP``: the step after an episode ends
resets that env, ignores its action and returns its first observation
with reward 0.  ``max_episode_steps`` is applied inside, as ``TimeLimit``.

``info`` holds arrays over the envs (each with its ``_key`` mask):
``is_success``, ``wall_contact``, ``n_contacts`` (contacts in the step;
the per-contact records of the single env are not kept), ``U``, ``V``,
``Omega``, ``power`` and the reward terms.  Fidelity ``bem`` is not
batched: use ``vectorization_mode="sync"``.
"""
from __future__ import annotations

import math

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .base import V_OBS_MAX, V_REF, EnvSolverError
from .kernels_2d import advance_batch, model_args, obs_batch
from .navigate import NavigateEnv
from .pose import D_REF_2D, OMEGA_REF
from .transit import TransitEnv
from .vector import SwimmerChannelVectorEnv

TASKS_2D = {"navigate": NavigateEnv, "transit": TransitEnv}


class SwimmerPoseVectorEnv(SwimmerChannelVectorEnv):
    """``num_envs`` copies of ``"navigate"`` or ``"transit"``, batched.  It
    takes ``reset`` and ``close_extras`` from the 1-D vector env; its state,
    step and observations are its own (the 1-D ``__init__`` is not run)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": [], "render_fps": 15}

    def __init__(self, task: str, num_envs: int, max_episode_steps: int | None = None, **kwargs):
        if task not in TASKS_2D:
            raise ValueError(f"task={task!r} is not one of {sorted(TASKS_2D)}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be a positive integer")
        if kwargs.get("fidelity", "surrogate") != "surrogate":
            raise ValueError(f"fidelity={kwargs['fidelity']!r}: the vector entry point batches 'surrogate' only; "
                             "use vectorization_mode='sync' for 'bem'")
        if kwargs.get("render_mode") is not None:
            raise ValueError("the batched vector env does not render; use vectorization_mode='sync' to render")
        n = int(num_envs)
        self.task, self.num_envs, self.template = task, n, TASKS_2D[task](**kwargs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        t = self.template
        self.single_observation_space, self.single_action_space = t.observation_space, t.action_space
        self.observation_space, self.action_space = (batch_space(sp, n) for sp in (t.observation_space,
                                                                                   t.action_space))
        self.spec = self.render_mode = None
        self.closed = False
        self._rngs = [None] * n
        z = lambda: np.zeros(n)  # noqa: E731
        self.x, self.y, self.theta = z(), z(), z()
        self.tx, self.ty = z(), z()
        self.Ht, self.Hb, self.ct, self.cb = z(), z(), z(), z()
        self.vU, self.vV, self.vW = z(), z(), z()
        self.n_steps = np.zeros(n, np.int64)
        self.hold = np.zeros(n, np.int64)
        self.d = z()
        self._needs_reset = np.ones(n, bool)
        self._margs = model_args(t.model)

    # -- reset ----------------------------------------------------------------------
    def _reset_one(self, i: int) -> None:
        t = self.template
        if self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random()
        t._task_reset(self._rngs[i], {})
        if t.start_pose is not None:
            t.x, t.y, t.theta = t.start_pose
        self.x[i], self.y[i], self.theta[i] = t.x, t.y, t.theta
        self.tx[i], self.ty[i] = t.target
        self.Ht[i] = self.Hb[i] = self.ct[i] = self.cb[i] = 0.0
        self.vU[i] = self.vV[i] = self.vW[i] = 0.0
        self.n_steps[i] = 0
        self.hold[i] = 0
        self.d[i] = math.hypot(t.target[0] - t.x, t.target[1] - t.y)
        self._needs_reset[i] = False

    # reset(seed, options): the 1-D vector env's (seeds seed, seed + 1, ..., then _reset_one per env)

    def _reset_info(self) -> dict:
        return {}

    # -- step ---------------------------------------------------------------------------
    def _decode(self, actions):
        t = self.template
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions of shape {a.shape} are not in {self.action_space}")
        if t.action_type == "discrete":
            if a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= t.n_levels:
                raise ValueError(f"actions are not in {self.action_space}")
            lv = np.asarray(t._levels)
            return lv[a[:, 0]], lv[a[:, 1]]
        a = a.astype(np.float64)
        if not (np.all(a >= -1.0) and np.all(a <= 1.0)):
            raise ValueError(f"actions are not in {self.action_space}: values must lie in [-1, 1]")
        return 0.5 * (a[:, 0] + 1.0) * t.H_max, 0.5 * (a[:, 1] + 1.0) * t.H_max

    def step(self, actions):
        t = self.template
        n = self.num_envs
        resetting = self._needs_reset.copy()
        ct, cb = self._decode(actions)
        ct = np.where(resetting, 0.0, ct)
        cb = np.where(resetting, 0.0, cb)
        x, y, th = self.x.copy(), self.y.copy(), self.theta.copy()
        x0 = x.copy()
        Ht, Hb = self.Ht.copy(), self.Hb.copy()
        fl = t.flow
        U, V, Om, E, n_contacts, side, end = advance_batch(
            x, y, th, Ht, Hb, np.ascontiguousarray(ct, float), np.ascontiguousarray(cb, float), t.n_substeps, t.dt,
            t.switch_model == "lag", t._lag_decay, t._rate_dH, *self._margs,
            0.0 if fl is None else fl.u_c, 0.0 if fl is None else fl.B, 0.5 * t.W, t.r_contact, 0.5 * t.body_length,
            t.length)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))) or \
                max(np.abs(U).max(), np.abs(V).max(), np.abs(Om).max() * t.body_length) > V_OBS_MAX:
            raise EnvSolverError("surrogate gave an unphysical batched step", {"task": self.task})
        # commit (resetting envs keep their reset state)
        keep = ~resetting
        dcmd = np.abs(ct - self.ct) + np.abs(cb - self.cb)
        self.x = np.where(keep, x, self.x)
        self.y = np.where(keep, y, self.y)
        self.theta = np.where(keep, th, self.theta)
        self.Ht = np.where(keep, Ht, self.Ht)
        self.Hb = np.where(keep, Hb, self.Hb)
        self.ct = np.where(keep, ct, self.ct)
        self.cb = np.where(keep, cb, self.cb)
        self.vU, self.vV, self.vW = np.where(keep, U, 0.0), np.where(keep, V, 0.0), np.where(keep, Om, 0.0)
        self.n_steps += keep
        contact = n_contacts > 0
        r_power = -t.w_power * E / t._P_ref
        r_switch = -t.w_switch * dcmd / t.H_max
        if self.task == "navigate":
            d = np.hypot(self.tx - self.x, self.ty - self.y)
            hold_prev = self.hold
            hold = np.where(d <= t.tolerance, hold_prev + 1, 0)
            success = hold >= t.hold_steps
            phi = np.where(success, 0.0, t.hold_bonus * hold)
            r_prog = t.w_progress * (self.d - d)
            r_wall = np.where(contact, -t.w_wall, 0.0)
            r_bonus = t.gamma * phi - t.hold_bonus * hold_prev + np.where(success, t.success_bonus, 0.0)
            self.hold = np.where(keep, hold, self.hold)
            self.d = np.where(keep, d, self.d)
            terminated = success
        else:
            success = self.x >= t.x_goal
            failed = side & t.terminate_on_contact & ~success
            r_prog = t.w_progress * (self.x - np.where(keep, x0, self.x))
            r_wall = np.where(side, -t.contact_penalty, 0.0) - np.where(end, t.w_wall, 0.0)
            r_bonus = np.where(success, t.success_bonus, 0.0)
            terminated = success | failed
        reward = r_prog + r_power + r_switch + r_wall + r_bonus
        reward = np.where(resetting, 0.0, reward)
        terminated = terminated & keep
        truncated = np.zeros(n, bool)
        if self.max_episode_steps is not None:
            truncated = keep & ~terminated & (self.n_steps >= self.max_episode_steps)
        for i in np.flatnonzero(resetting):
            self._reset_one(i)
        self._needs_reset = terminated | truncated
        m = np.ones(n, bool)
        info = {"is_success": success & keep, "wall_contact": contact & keep, "n_contacts": n_contacts * keep,
                "U": self.vU, "V": self.vV, "Omega": self.vW, "power": np.where(keep, E / t.step_beats, 0.0),
                "reward_progress": np.where(keep, r_prog, 0.0), "reward_power": np.where(keep, r_power, 0.0),
                "reward_switch": np.where(keep, r_switch, 0.0), "reward_wall": np.where(keep, r_wall, 0.0),
                "reward_bonus": np.where(keep, r_bonus, 0.0)}
        info.update({"_" + k: m for k in list(info)})
        return self._obs(), reward, terminated, truncated, info

    def _obs(self) -> np.ndarray:
        t = self.template
        o = np.empty((self.num_envs, self.single_observation_space.shape[0]), np.float32)
        obs_batch(o, self.x, self.y, self.theta, self.tx, self.ty, self.vU, self.vV, self.vW, self.Ht, self.Hb,
                  self.ct, self.cb, t.W, t.H_max, D_REF_2D, V_REF, OMEGA_REF)
        k = 12
        if t.observe_flow:
            o[:, k] = (t.flow.u(self.y) if t.flow is not None else 0.0) / V_REF
            k += 1
        if self.task == "navigate":
            o[:, k] = np.minimum(1.0, self.hold / t.hold_steps)
        else:
            o[:, k] = np.clip(self.x / t.length, 0.0, 1.0)
        return o


def make_navigate_vector(num_envs: int = 1, **kwargs) -> SwimmerPoseVectorEnv:
    return SwimmerPoseVectorEnv("navigate", num_envs, **kwargs)


def make_transit_vector(num_envs: int = 1, **kwargs) -> SwimmerPoseVectorEnv:
    return SwimmerPoseVectorEnv("transit", num_envs, **kwargs)


__all__ = ["SwimmerPoseVectorEnv", "make_navigate_vector", "make_transit_vector"]
