"""Batched numpy implementation of the tasks at surrogate fidelity, for

    gymnasium.make_vec("flagenv/Reach-v0", num_envs=1024, vectorization_mode="vector_entry_point")

It steps all envs at once with the same arithmetic as the single env
(``base.SwimmerChannelEnv._advance``), and gives the same trajectories as
``num_envs`` single envs seeded ``seed, seed + 1, ...`` (the
``SyncVectorEnv`` convention).  Autoreset follows Gymnasium's default
``NEXT_STEP`` mode: the step after an episode ends resets that env, ignores
its action and returns its first observation with reward 0.  The time limit
(``max_episode_steps``) is applied inside, as ``TimeLimit`` would.

``info`` has the serial env's keys in Gymnasium's vector-info layout (as
``SyncVectorEnv`` builds it with ``VectorEnv._add_info``): one array of
length num_envs per key, a boolean mask ``_key`` beside it, and ``solver``
as a nested dict of the same form.  An env reset in this step (autoreset)
carries its reset info (x, target, H, fidelity) and has its step keys
masked off (0, False or None under the mask).  Reach adds is_success,
distance and hold_steps; Shuttle carrying, deliveries and event.

Worker processes (``AsyncVectorEnv``, stable-baselines3's ``SubprocVecEnv``)
need the ids registered in each worker: give the id as
``"flagenv:flagenv/Reach-v0"`` so that Gymnasium imports flagenv there, e.g.
``make_vec_env("flagenv:flagenv/Reach-v0", n_envs=8, vec_env_cls=SubprocVecEnv)``.

Batched fidelities: ``"surrogate"`` (action_mode "height") and the reduced
models of the stiffness modes, ``"transient"`` and ``"quasistatic"``
(action_mode "stiffness" and "both"; the hidden hair state φ = ln Fm_eff is
one array over the envs, ``flagenv.fidelity.transient``).  The solver rungs
(``rft``, ``bem``, ``fsi``) run one solve per hair state and gain nothing
from batching -- use ``vectorization_mode="sync"`` or ``"async"`` for them.
"""
from __future__ import annotations

import math

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .backends import phase_key
from .base import D_REF, V_OBS_MAX, V_REF, EnvSolverError
from .reach import ReachEnv, draw_start
from .shuttle import ShuttleEnv

TASKS = {"reach": ReachEnv, "shuttle": ShuttleEnv}
BATCHED = ("surrogate", "transient", "quasistatic")


def seed_list(seed, n: int) -> list:
    """One seed per env from ``reset(seed=...)``: None for every env, an int S
    as S, S + 1, ..., S + n − 1 (as Gymnasium's vector envs do), or a list of n."""
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"reset got {len(seeds)} seeds for {n} envs")
    return seeds


class BatchedTaskEnv(VectorEnv):
    """The frame both batched vector envs share (this module's 1-D one and
    ``vector_2d``'s): the arguments' checks, a template single env that
    validates the rest and gives the spaces, one random generator per env
    (seeded as ``seed_list`` says), NEXT_STEP autoreset and the time limit
    inside.  A family sets ``TASKS`` (name -> single-env class), ``BATCHED``
    (the fidelities it batches) and ``UNBATCHED_HINT``."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": [], "render_fps": 15}
    TASKS: dict = {}
    BATCHED: tuple = ()
    UNBATCHED_HINT = "use vectorization_mode='sync' or 'async'"

    def _setup(self, task: str, num_envs: int, max_episode_steps, kwargs: dict):
        if task not in self.TASKS:
            raise ValueError(f"task={task!r} is not one of {sorted(self.TASKS)}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} must be a positive integer")
        if kwargs.get("fidelity") not in (None,) + self.BATCHED:
            raise ValueError(f"the vector entry point batches fidelity {self.BATCHED} only (got "
                             f"{kwargs['fidelity']!r}); {self.UNBATCHED_HINT}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("the batched vector env does not render; use vectorization_mode='sync' to render")
        self.task = task
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.template = t = self.TASKS[task](**kwargs)  # validates the arguments, builds spaces and stations
        self.single_observation_space, self.single_action_space = t.observation_space, t.action_space
        self.observation_space = batch_space(t.observation_space, n)
        self.action_space = batch_space(t.action_space, n)
        self.spec = None
        self.render_mode = None
        self.closed = False
        self._rngs = [None] * n
        self._needs_reset = np.ones(n, dtype=bool)
        return t

    def _seed(self, i: int, seed) -> None:
        """Env ``i``'s generator: a new one from ``seed``, or a fresh one the first time."""
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)

    def close_extras(self, **kwargs):
        self.template.close()


class SwimmerChannelVectorEnv(BatchedTaskEnv):
    """``num_envs`` copies of a task (``"reach"`` or ``"shuttle"``), batched."""

    TASKS = TASKS
    BATCHED = BATCHED
    UNBATCHED_HINT = "use vectorization_mode='sync' or 'async' for the solver rungs"

    def __init__(self, task: str, num_envs: int, max_episode_steps: int | None = None, **kwargs):
        t = self._setup(task, num_envs, max_episode_steps, kwargs)
        self.config = t.config
        self.backend = t.backend
        n = self.num_envs
        self.x = np.zeros(n)
        self.target = np.zeros(n)
        self.H = np.zeros(n)
        self.H_cmd = np.zeros(n)
        self.v_last = np.zeros(n)
        self.n_steps = np.zeros(n, dtype=np.int64)
        self.drift_phase = np.zeros(n)
        self.hold = np.zeros(n, dtype=np.int64)
        self.carrying = np.zeros(n, dtype=bool)
        self.deliveries = np.zeros(n, dtype=np.int64)
        self._whole_beats = abs(t.step_beats - round(t.step_beats)) < 1e-12
        self._keys = [phase_key(j * t.dt, t.dt) for j in range(t.n_substeps)]
        self._flex = t._flex
        self.act = t.act  # the single env's actuator layer, used batched
        if self._flex:
            self.S = np.zeros(n)  # the material's ln Fm_ref
            self.S_cmd = np.zeros(n)
            self.phi = np.zeros(n)  # the hairs' hidden state ln Fm_eff

    # -- reset ---------------------------------------------------------------
    def _reset_one(self, i: int) -> None:
        t = self.template
        self._seed(i, None)
        rng = self._rngs[i]
        self.n_steps[i] = 0
        self.v_last[i] = 0.0
        self.H[i] = self.H_cmd[i] = 0.0
        if self._flex:  # level 0 of every command, the hairs settled at it (SwimmerChannelEnv._reset_flex)
            H0 = self.act.H0
            self.H[i] = self.H_cmd[i] = H0
            self.S[i] = self.S_cmd[i] = t.S_lo
            self.phi[i] = self.backend.hair.target(t._lnFm(H0, t.S_lo))
        self.drift_phase[i] = float(rng.uniform(0.0, 2.0 * math.pi)) if self.config["drift_speed"] else 0.0
        tol = self.config["tolerance"]
        if self.task == "reach":
            self.target[i] = float(t.stations[int(rng.integers(t.n_stations))])
            self.hold[i] = 0
        else:
            self.target[i] = t.station_A
            self.carrying[i] = False
            self.deliveries[i] = 0
        self.x[i] = draw_start(rng, t.x_lo, t.x_hi, float(self.target[i]), 2.0 * tol)
        self._needs_reset[i] = False

    def reset(self, *, seed=None, options=None):
        for i, s in enumerate(seed_list(seed, self.num_envs)):
            self._seed(i, s)
            self._reset_one(i)
        return self._obs(), self._reset_info()

    # -- step ----------------------------------------------------------------
    def _drift_mean(self, t0, dt):
        s = self.config["drift_speed"]
        if s == 0.0:
            return 0.0
        om = 2.0 * math.pi / self.config["drift_period"]
        ph = self.drift_phase
        return s * (np.cos(om * t0 + ph) - np.cos(om * (t0 + dt) + ph)) / (om * dt)

    def step(self, actions):
        t = self.template
        c = self.config
        n = self.num_envs
        resetting = self._needs_reset.copy()
        flex = self._flex
        H_cmd, S_cmd = self.act.decode_batch(actions, n)
        if flex:
            H_cmd = np.where(resetting, self.H_cmd, H_cmd)
            S_cmd = np.where(resetting, self.S_cmd, S_cmd)
            S = self.S.copy()
            phi = self.phi.copy()
            both = c["action_mode"] == "both"
            lnHref = math.log(t.H_ref)
        else:
            H_cmd = np.where(resetting, 0.0, H_cmd)
        x0 = self.x.copy()
        H = self.H.copy()
        dt = t.dt
        T_step = t.step_beats
        t0 = self.n_steps * T_step
        x = x0.copy()
        E = np.zeros(n)
        swim = np.zeros(n)
        drift = np.zeros(n)
        wall = np.zeros(n, dtype=bool)
        lag = c["switch_model"] == "lag"
        has_drift = c["drift_speed"] != 0.0
        for j in range(t.n_substeps):
            if flex:
                U, P, phi, H, S = self._flex_substep(j, t0, H, H_cmd, S, S_cmd, phi, both, lnHref, lag)
            else:
                H1 = self.act.height_step_batch(H, H_cmd)
                Hm = 0.5 * (H + H1)
                if self._whole_beats:
                    U, P = self.backend.rates_batch(Hm, self._keys[j])
                else:
                    U = np.empty(n)
                    P = np.empty(n)
                    keys = [phase_key(float(tt), dt) for tt in (t0 + j * dt)]
                    for key in set(keys):
                        m = np.fromiter((k == key for k in keys), dtype=bool, count=n)
                        U[m], P[m] = self.backend.rates_batch(Hm[m], key)
                H = H1
            if has_drift:
                ud = self._drift_mean(t0 + j * dt, dt)
                x += (U + ud) * dt
                drift += ud * dt
            else:
                x += U * dt
            swim += U * dt
            E += P * dt
            if x.min() < t.x_lo or x.max() > t.x_hi:
                out = (x < t.x_lo) | (x > t.x_hi)
                wall |= out
                np.clip(x, t.x_lo, t.x_hi, out=x)
        vel = (x - x0) / T_step
        bad = ~(np.isfinite(x) & np.isfinite(E)) | (np.abs(vel) > V_OBS_MAX)
        if np.any(bad & ~resetting):
            i = int(np.argmax(bad & ~resetting))
            raise EnvSolverError("surrogate gave an unphysical step", {
                "env_index": i, "x": float(x0[i]), "H": float(self.H[i]), "H_cmd": float(H_cmd[i]),
                "n_steps": int(self.n_steps[i]), "kwargs": dict(t._ezpickle_kwargs)})
        live = ~resetting
        target_prev = self.target.copy()
        H_cmd_prev = self.H_cmd.copy()
        if flex:
            S_cmd_prev = self.S_cmd.copy()
            self.S = np.where(live, S, self.S)
            self.S_cmd = np.where(live, S_cmd, self.S_cmd)
            self.phi = np.where(live, phi, self.phi)
        self.x = np.where(live, x, self.x)
        self.H = np.where(live, H, self.H)
        self.H_cmd = np.where(live, H_cmd, self.H_cmd)
        self.v_last = np.where(live, vel, self.v_last)
        self.n_steps = self.n_steps + live
        tol = c["tolerance"]
        zero = np.zeros(n)
        if self.task == "reach":
            inzone = np.abs(self.x - self.target) <= tol
            hold_prev = self.hold
            self.hold = np.where(live, np.where(inzone, self.hold + 1, 0), self.hold)
            success = live & (self.hold >= t.hold_steps)
            # γ Φ(s') − Φ(s), Φ = hold_bonus · hold count, Φ = 0 at success (ReachEnv._reward)
            bonus = (np.where(success, 0.0, t.gamma * t.hold_bonus * self.hold) - t.hold_bonus * hold_prev
                     + np.where(success, t.success_bonus, 0.0))
            terminated = success
        else:
            arrived = live & (np.abs(self.x - self.target) <= tol)
            deliver = arrived & self.carrying
            pickup = arrived & ~self.carrying
            self.deliveries = self.deliveries + deliver
            self.carrying = self.carrying ^ arrived
            self.target = np.where(self.carrying, t.station_B, t.station_A)
            bonus = np.where(deliver, t.delivery_bonus, 0.0) + np.where(pickup, t.pickup_bonus, 0.0)
            terminated = np.zeros(n, dtype=bool)
        terms = {
            "reward_progress": np.where(live, c["w_progress"] * (np.abs(target_prev - x0) - np.abs(target_prev - x)),
                                        zero),
            "reward_power": np.where(live, -c["w_power"] * E / t._P_ref, zero),
            "reward_switch": np.where(live, self.act.switch_penalty(c["w_switch"], H_cmd, H_cmd_prev, S_cmd,
                                                                    S_cmd_prev if flex else None), zero),
            "reward_bonus": np.where(live, bonus, zero),
        }
        reward = terms["reward_progress"] + terms["reward_power"] + terms["reward_switch"] + terms["reward_bonus"]
        if self.max_episode_steps is not None:
            truncated = live & (self.n_steps >= self.max_episode_steps)
        else:
            truncated = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(resetting):
            self._reset_one(int(i))
        self._needs_reset = terminated | truncated
        info = self._reset_info()
        if live.any():  # the serial env's step keys, for the envs that stepped (the others were reset)
            if self.task == "reach":
                task = {"distance": np.where(live, np.abs(self.target - self.x), 0.0),
                        "hold_steps": np.where(live, self.hold, 0), "is_success": success}
            else:
                event = np.full(n, None, dtype=object)
                event[live] = ""
                event[deliver] = "delivery"
                event[pickup] = "pickup"
                task = {"carrying": self.carrying & live, "deliveries": np.where(live, self.deliveries, 0),
                        "event": event}
            step = {"t": np.where(live, self.n_steps * T_step, 0.0), "velocity": np.where(live, vel, 0.0),
                    "U": np.where(live, swim / T_step, 0.0), "drift": np.where(live, drift / T_step, 0.0),
                    "power": np.where(live, E / T_step, 0.0), "energy": np.where(live, E, 0.0),
                    "H_cmd": np.where(live, self.H_cmd, 0.0), "wall_contact": wall & live, **terms, **task}
            if flex:
                Fm = np.exp(self.S) * (self.H / t.H_ref) ** 3
                step.update({"Fm": np.where(live, Fm, 0.0), "Fm_ref": np.where(live, np.exp(self.S), 0.0),
                             "Fm_ref_cmd": np.where(live, np.exp(self.S_cmd), 0.0),
                             "model": _constant(self.backend.model, live)})
                step["hidden"] = {"Fm_eff": np.where(live, np.exp(self.phi), 0.0), "_Fm_eff": live.copy()}
            for k, v in step.items():
                info[k], info["_" + k] = v, live.copy()
            solver = {**self.backend.diagnostics(), "substeps": t.n_substeps, "dt": t.dt}
            info["solver"] = {}
            for k, v in solver.items():
                info["solver"][k], info["solver"]["_" + k] = _constant(v, live), live.copy()
            info["_solver"] = live.copy()
        return self._obs(), reward, terminated, truncated, info

    def _reset_info(self) -> dict:
        """The serial env's reset info (x, target, H, fidelity), in Gymnasium's
        vector-info layout: one array per key and a boolean mask ``_key``."""
        n = self.num_envs
        every = np.ones(n, dtype=bool)
        info = {"x": self.x.copy(), "target": self.target.copy(), "H": self.H.copy(),
                "fidelity": _constant(self.template.fidelity, every)}
        if self._flex:
            info["Fm"] = np.exp(self.S) * (self.H / self.template.H_ref) ** 3
            info["model"] = _constant(self.backend.model, every)
        for k in list(info):
            info["_" + k] = every.copy()
        return info

    def _obs(self) -> np.ndarray:
        t = self.template
        c = self.config
        cols = [(self.target - self.x) / D_REF, self.v_last / V_REF]
        cols += self.act.command_obs(self.H, self.H_cmd, self.S, self.S_cmd) if self._flex else \
            self.act.command_obs(self.H, self.H_cmd)
        if t.observe_phase:
            ph = 2.0 * math.pi * ((self.n_steps * t.step_beats) % 1.0)
            cols += [np.cos(ph), np.sin(ph)]
        if c["observe_drift"]:
            tt = self.n_steps * t.step_beats
            cols.append(c["drift_speed"] * np.sin(2.0 * math.pi * tt / c["drift_period"] + self.drift_phase) / V_REF)
        if self.task == "reach":
            cols.append(np.minimum(1.0, self.hold / t.hold_steps))
        else:
            cols.append(self.carrying.astype(np.float64))
        return np.stack(cols, axis=1).astype(np.float32)

    def _flex_substep(self, j, t0, H, H_cmd, S, S_cmd, phi, both, lnHref, lag):
        """One substep of the stiffness modes for every env (the arithmetic of
        ``SwimmerChannelEnv._advance_flex``): returns (U, P, φ, H, S) at its end."""
        t = self.template
        dt = t.dt
        H1 = self.act.height_step_batch(H, H_cmd) if both else H
        S1 = S_cmd + (S - S_cmd) * t._S_decay
        Hm = 0.5 * (H + H1)
        Sm = S_cmd + (S - S_cmd) * t._S_mean  # the lag's mean over the substep
        if both:
            with np.errstate(divide="ignore"):
                lnFm = Sm + 3.0 * (np.log(Hm) - lnHref)  # -inf at H = 0: floored by the backend
        else:
            lnFm = Sm
        if self._whole_beats:
            U, P, phi1 = self.backend.substep_batch(phi, Hm, lnFm, self._keys[j], dt)
        else:
            n = self.num_envs
            U, P, phi1 = np.empty(n), np.empty(n), np.empty(n)
            keys = [phase_key(float(tt), dt) for tt in (t0 + j * dt)]
            for key in set(keys):
                m = np.fromiter((k == key for k in keys), dtype=bool, count=n)
                U[m], P[m], phi1[m] = self.backend.substep_batch(phi[m], Hm[m], lnFm[m], key, dt)
        return U, P, phi1, H1, S1

def _constant(value, mask: np.ndarray) -> np.ndarray:
    """``value`` where ``mask``, else 0 (None for objects), in the array type
    ``VectorEnv._add_info`` gives it."""
    if type(value) in (int, float, bool) or isinstance(value, np.number):
        out = np.zeros(mask.shape, dtype=type(value))
    else:
        out = np.full(mask.shape, None, dtype=object)
    out[mask] = value
    return out


def make_reach_vector(num_envs: int = 1, **kwargs) -> SwimmerChannelVectorEnv:
    return SwimmerChannelVectorEnv("reach", num_envs, **kwargs)


def make_shuttle_vector(num_envs: int = 1, **kwargs) -> SwimmerChannelVectorEnv:
    return SwimmerChannelVectorEnv("shuttle", num_envs, **kwargs)


__all__ = ["BatchedTaskEnv", "SwimmerChannelVectorEnv", "make_reach_vector", "make_shuttle_vector"]
