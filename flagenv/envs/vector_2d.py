"""Batched implementation of the 2-D tasks at surrogate fidelity, for

    gymnasium.make_vec("flagenv/Navigate-v0", num_envs=1024, vectorization_mode="vector_entry_point")

It steps all envs at once with the arithmetic of the single env
(``pose.SwimmerPoseEnv._advance``: per-row lag, the surrogate's velocities,
exact arcs, the flow, hard contact), and gives the same trajectories
as ``num_envs`` single envs seeded ``seed, seed + 1, ...`` (the resets are
the single env's own ``_task_reset`` on a template).
A step is one numba kernel, ``kernels_2d.step_batch`` (the advance, the
reward, termination and truncation, the info columns and the observations,
in place on the state), then the resets in Python.
Autoreset is Gymnasium's ``NEXT_STEP``: the step after an episode ends
resets that env, ignores its action and returns its first observation
with reward 0.  ``max_episode_steps`` is applied inside, as ``TimeLimit``
(truncated at the limit even when the episode also terminated there).
``reset(seed, options)`` takes the single env's options (``target``,
``start_pose``) and ``SyncVectorEnv``'s ``reset_mask``.

``info`` holds arrays over the envs (each with its ``_key`` mask):
``is_success``, ``wall_contact``, ``n_contacts`` (contacts in the step;
the per-contact records of the single env are not kept), ``U``, ``V``,
``Omega``, ``power`` and the reward terms.  Fidelity ``bem`` is not
batched: use ``vectorization_mode="sync"``.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels_2d as K
from .base import V_OBS_MAX, V_REF, EnvSolverError
from .kernels_2d import decode_continuous, decode_discrete, model_args, obs_rows, step_batch, step_params, task_params
from .navigate import NavigateEnv
from .pose import D_REF_2D, OMEGA_REF
from .transit import TransitEnv
from .vector import BatchedTaskEnv, seed_list

TASKS_2D = {"navigate": NavigateEnv, "transit": TransitEnv}


class SwimmerPoseVectorEnv(BatchedTaskEnv):
    """``num_envs`` copies of ``"navigate"`` or ``"transit"``, batched (the
    frame, seeding and closing are ``vector.BatchedTaskEnv``'s)."""

    TASKS = TASKS_2D
    BATCHED = ("surrogate",)
    UNBATCHED_HINT = "use vectorization_mode='sync' for 'bem'"

    def __init__(self, task: str, num_envs: int, max_episode_steps: int | None = None, **kwargs):
        if kwargs.get("action_mode", "height") != "height":
            raise ValueError(f"action_mode={kwargs['action_mode']!r}: the batched 2-D vector entry point steps "
                             "action_mode='height' only; for 'stiffness' use vectorization_mode='sync' (or "
                             "'async'), which steps the single env")
        t = self._setup(task, num_envs, max_episode_steps, kwargs)
        n = self.num_envs
        z = lambda: np.zeros(n)  # noqa: E731
        self.x, self.y, self.theta = z(), z(), z()
        self.cth, self.sth = z(), z()  # cos θ, sin θ (set with the observations: obs_rows, step_batch)
        self.tx, self.ty = z(), z()
        self.Ht, self.Hb, self.ct, self.cb = z(), z(), z(), z()
        self.vU, self.vV, self.vW = z(), z(), z()
        self.n_steps = np.zeros(n, np.int64)
        self.hold = np.zeros(n, np.int64)
        self.d = z()
        self._margs = model_args(t.model)
        self._prm = step_params(t)
        self._tp = task_params(t, self.max_episode_steps, D_REF_2D, V_REF, OMEGA_REF, V_OBS_MAX)
        self._levels = np.asarray(t._levels, np.float64) if t.action_type == "discrete" else np.zeros(0)
        self._cmd = np.zeros((2, n))  # the step's decoded row commands [λ]
        self._scratch = np.zeros((11, n))  # step_batch's new state before it is committed

    # -- reset ----------------------------------------------------------------------
    def reset(self, *, seed=None, options: dict | None = None):
        """Reset every env (or those of ``options["reset_mask"]``, a bool
        array over the envs, as ``SyncVectorEnv``) with seeds ``seed,
        seed + 1, ...`` (or a list).  The other ``options`` go to every reset
        env as the single env's ``reset(options=...)``: ``target``
        (Navigate) and ``start_pose``."""
        n = self.num_envs
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) with a True entry")
        for i, s in enumerate(seed_list(seed, n)):
            if mask is not None and not mask[i]:
                continue
            self._seed(i, s)
            self._reset_one(i, opts)
        return self._obs(), self._reset_info()

    def _reset_one(self, i: int, options: dict | None = None) -> None:
        """Env ``i``'s reset, as ``SwimmerPoseEnv.reset``: the task's draw (on
        the env's own generator), then ``options["start_pose"]`` or the
        constructor's ``start_pose``."""
        t = self.template
        opts = options or {}
        self._seed(i, None)
        t._task_reset(self._rngs[i], opts)
        if opts.get("start_pose") is not None:
            t.x, t.y, t.theta = t.check_pose(opts["start_pose"], "options['start_pose']")
        elif t.start_pose is not None:
            t.x, t.y, t.theta = t.start_pose
        self.x[i], self.y[i], self.theta[i] = t.x, t.y, t.theta
        self.tx[i], self.ty[i] = t.target
        self.Ht[i] = self.Hb[i] = self.ct[i] = self.cb[i] = 0.0
        self.vU[i] = self.vV[i] = self.vW[i] = 0.0
        self.n_steps[i] = 0
        self.hold[i] = 0
        self.d[i] = math.hypot(t.target[0] - t.x, t.target[1] - t.y)
        self._needs_reset[i] = False

    def _reset_info(self) -> dict:
        return {}

    # -- step ---------------------------------------------------------------------------
    def _decode(self, actions) -> None:
        """The row commands [λ] of ``actions`` into ``self._cmd`` (2, n); the
        action is refused before any state changes."""
        t = self.template
        a = np.asarray(actions)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions of shape {a.shape} are not in {self.action_space}")
        if t.action_type == "discrete":
            if a.dtype.kind not in "iu" or not decode_discrete(a, self._levels, self._cmd[0], self._cmd[1]):
                raise ValueError(f"actions are not in {self.action_space}")
        elif not decode_continuous(a.astype(np.float64, copy=False), t.H_max, self._cmd[0], self._cmd[1]):
            raise ValueError(f"actions are not in {self.action_space}: values must lie in [-1, 1]")

    def step(self, actions):
        """One step of every env: one ``kernels_2d.step_batch`` call (advance,
        commit, reward, termination, observations), then the resets of the
        envs whose episode ended in the previous step (NEXT_STEP autoreset:
        their action is ignored, their reward is 0)."""
        n = self.num_envs
        self._decode(actions)
        resetting = self._needs_reset
        obs = np.empty((n, self.single_observation_space.shape[0]), np.float32)
        fo, bo, nc = np.empty((10, n)), np.empty((4, n), bool), np.empty(n, np.int64)
        if step_batch(resetting, self._cmd[0], self._cmd[1], self.x, self.y, self.theta, self.cth, self.sth, self.Ht,
                      self.Hb, self.ct, self.cb, self.vU, self.vV, self.vW, self.n_steps, self.hold, self.d, self.tx,
                      self.ty, *self._margs[:8], self._prm, self._tp, self._scratch, obs, fo, bo, nc):
            raise EnvSolverError("surrogate gave an unphysical batched step", {"task": self.task})
        if self.max_episode_steps is not None:
            # truncated as TimeLimit sets it: at the step limit, whether or not the episode also terminated
            bo[K.BO_TRUNCATED] |= ~resetting & (self.n_steps >= self.max_episode_steps)
        idx = np.flatnonzero(resetting)
        for i in idx:
            self._reset_one(i)
        if idx.size:
            self._obs_into(obs, idx)
        terminated, truncated = bo[K.BO_TERMINATED], bo[K.BO_TRUNCATED]
        self._needs_reset = terminated | truncated
        m = np.ones(n, bool)
        info = {"is_success": bo[K.BO_SUCCESS], "wall_contact": bo[K.BO_CONTACT], "n_contacts": nc,
                "U": fo[K.FO_U], "V": fo[K.FO_V], "Omega": fo[K.FO_OMEGA], "power": fo[K.FO_POWER],
                "reward_progress": fo[K.FO_PROGRESS], "reward_power": fo[K.FO_RPOWER],
                "reward_switch": fo[K.FO_SWITCH], "reward_wall": fo[K.FO_WALL], "reward_bonus": fo[K.FO_BONUS]}
        info.update({"_" + k: m for k in list(info)})
        return obs, fo[K.FO_REWARD], terminated, truncated, info

    def _obs_into(self, o: np.ndarray, idx: np.ndarray) -> None:
        obs_rows(o, idx, self.x, self.y, self.theta, self.cth, self.sth, self.tx, self.ty, self.vU, self.vV, self.vW,
                 self.Ht, self.Hb, self.ct, self.cb, self.hold, self._tp)

    def _obs(self) -> np.ndarray:
        o = np.empty((self.num_envs, self.single_observation_space.shape[0]), np.float32)
        self._obs_into(o, np.arange(self.num_envs))
        return o


def make_navigate_vector(num_envs: int = 1, **kwargs) -> SwimmerPoseVectorEnv:
    return SwimmerPoseVectorEnv("navigate", num_envs, **kwargs)


def make_transit_vector(num_envs: int = 1, **kwargs) -> SwimmerPoseVectorEnv:
    return SwimmerPoseVectorEnv("transit", num_envs, **kwargs)


__all__ = ["SwimmerPoseVectorEnv", "make_navigate_vector", "make_transit_vector"]
