"""The shared scene of every flagenv task: a swimmer in a straight channel,
steered by switching the height of its mastigonemes.

Two clocks (as in Gymnasium's MuJoCo ``frame_skip``): a control step lasts
``beats_per_step`` beat periods T; inside it the hair dynamics and the
swimmer are advanced in ``n_substeps`` solver steps of length
``dt = beats_per_step / n_substeps`` [T] (at most ``solver_dt``).

Per solver step [t, t + dt]:

1. the hair height H [λ] moves toward the command H_cmd, either as a
   first-order lag, H(t+dt) = H_cmd + (H - H_cmd) exp(-dt / switch_time), or
   rate-limited at H_max / switch_time per beat;
2. the backend (``backends.py``, the one solver interface) returns the mean
   velocity U [λ/T] and power P [μλ²/T²] over the phase interval at the
   substep's mean height (H(t) + H(t+dt)) / 2;
3. the swimmer's centre moves by (U + u_drift) dt, stopped by the end walls
   (hard stops at x = L/2 and channel_length - L/2; the swimmer's centre
   cannot leave them).  The background drift u_drift [λ/T] is a uniform
   flow along the channel, which a force-free Stokes swimmer simply rides.

The task subclasses (``reach.py``, ``shuttle.py``) supply the targets and the
hooks ``_task_reset``, ``_task_update``, ``_task_obs``, ``_reward``,
``_is_terminated`` and ``_info``.
"""
from __future__ import annotations

import math

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.utils import EzPickle

from ..physics.errors import NearContactError, SolverError
from ..fidelity.surrogate import OutOfGridError
from .backends import make_backend, phase_key

FIDELITIES = ("surrogate", "rft", "bem", "fsi")
ACTION_MODES = ("height", "stiffness", "both")
ACTION_TYPES = ("discrete", "continuous")
SWITCH_MODELS = ("lag", "rate")
WALLS = ("none",)
V_REF = 0.05  # [λ/T] scale of the velocity observations
# [λ] scale of the distance observation: five tolerance bands (0.05 λ each), so that the band is
# 0.2 in observation units and a plain MLP resolves it without VecNormalize (measured:
# scripts/bench_plain_sb3.py learns in fewer steps than with distance / channel_length).
D_REF = 0.25
V_OBS_MAX = 1.0  # [λ/T] bound of the observed velocity: the wave speed c = λ/T
WAVE_SPEED = 1.0  # c = λ/T in the package's units
GAMMA = 0.99  # default discount of shaping potentials: the PPO gamma of flagenv/Reach-v0 (agents/hyperparams/ppo.yml)


class EnvSolverError(RuntimeError):
    """The physics failed inside ``step``.  ``state`` holds everything needed
    to reproduce it: the env's arguments, x, t, H, H_cmd, the step count and
    the original exception (also chained as ``__cause__``)."""

    def __init__(self, message: str, state: dict):
        super().__init__(f"{message}; state={state}")
        self.state = state


def _check_real(name, v, lo=None, hi=None, lo_open=False):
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


class SwimmerChannelEnv(gym.Env, EzPickle):
    """Base class; see ``ReachEnv`` and ``ShuttleEnv`` for the documented tasks."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 15}

    def __init__(
        self,
        *,
        action_mode: str = "height",
        action_type: str = "discrete",
        n_levels: int = 5,
        H_max: float = 0.125,
        fidelity: str = "surrogate",
        Fm: float = 0.0,
        channel_length: float = 3.0,
        beats_per_step: float = 1.0,
        solver_dt: float = 0.25,
        switch_time: float = 1.0,
        switch_model: str = "lag",
        tolerance: float = 0.05,
        w_progress: float = 10.0,
        w_power: float = 0.001,
        w_switch: float = 0.01,
        gamma: float = GAMMA,
        drift_speed: float = 0.0,
        drift_period: float = 50.0,
        observe_drift: bool = False,
        walls: str = "none",
        hair_quantum: float | None = None,
        surrogate_path: str | None = None,
        render_mode: str | None = None,
        render_flow: bool = False,
    ):
        EzPickle.__init__(
            self, action_mode=action_mode, action_type=action_type, n_levels=n_levels, H_max=H_max,
            fidelity=fidelity, Fm=Fm, channel_length=channel_length, beats_per_step=beats_per_step,
            solver_dt=solver_dt, switch_time=switch_time, switch_model=switch_model, tolerance=tolerance,
            w_progress=w_progress, w_power=w_power, w_switch=w_switch, gamma=gamma,
            drift_speed=drift_speed, drift_period=drift_period, observe_drift=observe_drift, walls=walls,
            hair_quantum=hair_quantum, surrogate_path=surrogate_path, render_mode=render_mode,
            render_flow=render_flow, **self._task_kwargs(),
        )
        self.config = configure(
            action_mode=action_mode, action_type=action_type, n_levels=n_levels, H_max=H_max, fidelity=fidelity,
            Fm=Fm, channel_length=channel_length, beats_per_step=beats_per_step, solver_dt=solver_dt,
            switch_time=switch_time, switch_model=switch_model, tolerance=tolerance, w_progress=w_progress,
            w_power=w_power, w_switch=w_switch, gamma=gamma, drift_speed=drift_speed, drift_period=drift_period,
            observe_drift=observe_drift, walls=walls, hair_quantum=hair_quantum, surrogate_path=surrogate_path,
        )
        c = self.config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.fidelity = c["fidelity"]
        if render_flow and c["fidelity"] != "bem":
            raise ValueError(f"render_flow=True draws the flow from the boundary-element tractions and needs "
                             f"fidelity='bem' (got {c['fidelity']!r})")
        self.render_flow = bool(render_flow)
        self.backend = make_backend(c["fidelity"], Fm=c["Fm"], hair_quantum=c["hair_quantum"],
                                    surrogate_path=surrogate_path)
        self.body_length = float(self.backend.fixed["L"])  # [λ]
        self.x_lo = 0.5 * self.body_length  # [λ] the centre's range between the end walls
        self.x_hi = c["channel_length"] - 0.5 * self.body_length
        if self.x_hi - self.x_lo < 4 * c["tolerance"]:
            raise ValueError(f"channel_length={c['channel_length']} leaves no room to swim a body of "
                             f"L={self.body_length} λ")
        self.H_max = c["H_max"]
        self.gamma = c["gamma"]  # the learner's discount, for potential-based shaping terms
        self.n_substeps = c["n_substeps"]
        self.dt = c["dt"]  # [T] solver step
        self.step_beats = c["beats_per_step"]  # [T] control step
        self.observe_phase = c["observe_phase"]
        self._lag_decay = math.exp(-self.dt / c["switch_time"])
        self._rate_dH = self.H_max * self.dt / c["switch_time"]  # [λ] per substep
        self._P_ref = self.backend.cycle_average(0.0)[1]  # [μλ²/T²] smooth flagellum
        self._fns = None

        if c["action_type"] == "discrete":
            self.action_space = spaces.Discrete(c["n_levels"])
            self._levels = [self.H_max * i / (c["n_levels"] - 1) for i in range(c["n_levels"])]
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        lo, hi = self._obs_bounds()
        self.observation_space = spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)
        self._renderer = None
        # state (set in reset)
        self.x = self.target = self.H = self.H_cmd = 0.0
        self.n_steps = 0
        self.v_last = 0.0
        self._drift_phase = 0.0
        self._last = None

    # -- configuration hooks ---------------------------------------------
    def _task_kwargs(self) -> dict:
        """The task's own constructor arguments (for EzPickle)."""
        return {}

    def _obs_bounds(self):
        d_max = self.config["channel_length"] / D_REF
        lo = [-d_max, -V_OBS_MAX / V_REF, 0.0, 0.0]
        hi = [d_max, V_OBS_MAX / V_REF, 1.0, 1.0]
        if self.observe_phase:
            lo += [-1.0, -1.0]
            hi += [1.0, 1.0]
        if self.config["observe_drift"]:
            lo += [-V_OBS_MAX / V_REF]
            hi += [V_OBS_MAX / V_REF]
        tlo, thi = self._task_obs_bounds()
        return lo + tlo, hi + thi

    def _task_obs_bounds(self):
        return [], []

    # -- task hooks (overridden) -----------------------------------------
    def _task_reset(self, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def _task_update(self, x_prev: float) -> None:
        """Update the task state after the physics moved x."""

    def _task_obs(self) -> list:
        return []

    def _reward(self, step: dict) -> dict:
        raise NotImplementedError

    def _is_terminated(self) -> bool:
        return False

    def _info(self, step: dict) -> dict:
        return {}

    # -- physics -----------------------------------------------------------
    def decode_action(self, action) -> float:
        """Commanded hair height H_cmd [λ] for ``action``; raises ValueError
        for an action outside the space."""
        if self.config["action_type"] == "discrete":
            if isinstance(action, np.ndarray):
                if action.shape not in ((), (1,)) or action.dtype.kind not in "iu":
                    raise ValueError(f"action {action!r} is not in {self.action_space}: expected one integer")
                action = action.reshape(-1)[0]
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
                raise ValueError(f"action {action!r} is not in {self.action_space}: expected an integer")
            a = int(action)
            if not 0 <= a < self.action_space.n:
                raise ValueError(f"action {a} is not in {self.action_space} (levels 0..{self.action_space.n - 1})")
            return self._levels[a]
        a = np.asarray(action, dtype=np.float64)
        if a.shape not in ((1,), ()):
            raise ValueError(f"action {action!r} is not in {self.action_space}: expected shape (1,)")
        v = float(a.reshape(-1)[0])
        if not (-1.0 <= v <= 1.0):  # also rejects NaN
            raise ValueError(f"action {action!r} is not in {self.action_space}: values must lie in [-1, 1]")
        return 0.5 * (v + 1.0) * self.H_max

    def _hair_step(self, H: float, H_cmd: float) -> float:
        if self.config["switch_model"] == "lag":
            return H_cmd + (H - H_cmd) * self._lag_decay
        d = H_cmd - H
        r = self._rate_dH
        return H_cmd if abs(d) <= r else H + math.copysign(r, d)

    def drift_mean(self, t0: float, dt: float) -> float:
        """Mean drift velocity [λ/T] over [t0, t0+dt]:
        u_d(t) = drift_speed sin(2π t / drift_period + φ)."""
        s = self.config["drift_speed"]
        if s == 0.0:
            return 0.0
        Td = self.config["drift_period"]
        om = 2.0 * math.pi / Td
        ph = self._drift_phase
        return s * (math.cos(om * t0 + ph) - math.cos(om * (t0 + dt) + ph)) / (om * dt)

    def drift_at(self, t: float) -> float:
        """Drift velocity [λ/T] at time t [T] (what ``observe_drift`` shows)."""
        s = self.config["drift_speed"]
        if s == 0.0:
            return 0.0
        return s * math.sin(2.0 * math.pi * t / self.config["drift_period"] + self._drift_phase)

    def _substep_fns(self, n_step: int):
        """The backend's rate functions H -> (U, P) for the substeps of
        control step ``n_step`` (cached when a control step is a whole number
        of beats, so that every step sees the same phases)."""
        if self._fns is not None:
            return self._fns
        t0 = n_step * self.step_beats
        fns = [self.backend.rate_fn(phase_key(t0 + j * self.dt, self.dt)) for j in range(self.n_substeps)]
        if abs(self.step_beats - round(self.step_beats)) < 1e-12:
            self._fns = fns
        return fns

    def _advance(self, H_cmd: float) -> dict:
        """Advance one control step; returns the step record."""
        x0 = self.x
        H = self.H
        dt = self.dt
        t0 = self.n_steps * self.step_beats
        fns = self._substep_fns(self.n_steps)
        x = x0
        E = 0.0  # [μλ²/T] energy dissipated over the step
        swim = 0.0  # [λ] displacement by swimming
        drift = 0.0  # [λ] displacement by the drift
        wall = False
        lag = self.config["switch_model"] == "lag"
        decay = self._lag_decay
        has_drift = self.config["drift_speed"] != 0.0
        x_lo, x_hi = self.x_lo, self.x_hi
        for j in range(self.n_substeps):
            H1 = H_cmd + (H - H_cmd) * decay if lag else self._hair_step(H, H_cmd)
            U, P = fns[j](0.5 * (H + H1))
            H = H1
            if has_drift:
                ud = self.drift_mean(t0 + j * dt, dt)
                x += (U + ud) * dt
                drift += ud * dt
            else:
                x += U * dt
            swim += U * dt
            E += P * dt
            if x < x_lo:
                x, wall = x_lo, True
            elif x > x_hi:
                x, wall = x_hi, True
        T_step = self.step_beats
        return {"x0": x0, "x": x, "H": H, "H_cmd": H_cmd, "energy": E, "power": E / T_step,
                "velocity": (x - x0) / T_step, "U_swim": swim / T_step, "drift": drift / T_step, "wall": wall,
                "dt": T_step}

    # -- pickling: EzPickle re-creates the env from its arguments; the dynamic
    # state (position, hairs, clocks, task, random generator) rides along so
    # that a pickled env continues its trajectory exactly.
    _DYNAMIC = ("x", "target", "H", "H_cmd", "n_steps", "v_last", "_drift_phase", "_last", "_np_random",
                "_np_random_seed")
    _TASK_DYNAMIC: tuple = ()

    def __getstate__(self):
        keys = self._DYNAMIC + self._TASK_DYNAMIC
        return {"ezpickle": EzPickle.__getstate__(self),
                "dynamic": {k: self.__dict__[k] for k in keys if k in self.__dict__}}

    def __setstate__(self, d):
        EzPickle.__setstate__(self, d["ezpickle"])
        self.__dict__.update(d["dynamic"])

    def solver_stats(self) -> dict:
        """The backend's work counters over the env's life (cycles solved,
        cache hits, solver wall time); not in ``info`` because they depend on
        what the cache already held."""
        return self.backend.stats()

    def _state(self) -> dict:
        return {"kwargs": dict(self._ezpickle_kwargs), "x": self.x, "t": self.n_steps * self.step_beats,
                "H": self.H, "H_cmd": self.H_cmd, "n_steps": self.n_steps, "target": self.target}

    # -- gymnasium API -----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.n_steps = 0
        self.v_last = 0.0
        self.H = self.H_cmd = 0.0
        self._drift_phase = float(rng.uniform(0.0, 2.0 * math.pi)) if self.config["drift_speed"] else 0.0
        self._task_reset(rng)
        self._last = None
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._reset_info()

    def _reset_info(self) -> dict:
        return {"x": self.x, "target": self.target, "H": self.H, "fidelity": self.fidelity}

    def step(self, action):
        H_cmd = self.decode_action(action)
        H_cmd_prev = self.H_cmd
        try:
            st = self._advance(H_cmd)
        except (SolverError, NearContactError, OutOfGridError, FloatingPointError) as exc:
            raise EnvSolverError(f"{self.fidelity} solver failed in step {self.n_steps}: {exc!r}",
                                 {**self._state(), "H_cmd_new": H_cmd, "error": repr(exc)}) from exc
        if not (math.isfinite(st["x"]) and math.isfinite(st["energy"])) or abs(st["velocity"]) > V_OBS_MAX:
            raise EnvSolverError(f"{self.fidelity} gave an unphysical step (velocity {st['velocity']!r} λ/T, "
                                 f"energy {st['energy']!r})", {**self._state(), "H_cmd_new": H_cmd})
        st["H_cmd_prev"] = H_cmd_prev
        st["target_prev"] = self.target
        x_prev = self.x
        self.x, self.H, self.H_cmd = st["x"], st["H"], H_cmd
        self.v_last = st["velocity"]
        self.n_steps += 1
        self._task_update(x_prev)
        terms = self._reward(st)
        reward = float(sum(terms.values()))
        terminated = self._is_terminated()
        info = {
            "x": self.x, "target": self.target, "t": self.n_steps * self.step_beats, "velocity": st["velocity"],
            "U": st["U_swim"], "drift": st["drift"], "power": st["power"], "energy": st["energy"], "H": self.H,
            "H_cmd": self.H_cmd, "wall_contact": st["wall"], "fidelity": self.fidelity,
            "solver": {**self.backend.diagnostics(), "substeps": self.n_substeps, "dt": self.dt},
            **terms, **self._info(st),
        }
        self._last = st
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, terminated, False, info

    def _obs(self) -> np.ndarray:
        o = [(self.target - self.x) / D_REF, self.v_last / V_REF,
             self.H / self.H_max, self.H_cmd / self.H_max]
        if self.observe_phase:
            ph = 2.0 * math.pi * ((self.n_steps * self.step_beats) % 1.0)
            o += [math.cos(ph), math.sin(ph)]
        if self.config["observe_drift"]:
            o.append(self.drift_at(self.n_steps * self.step_beats) / V_REF)
        o += self._task_obs()
        return np.array(o, dtype=np.float32)

    # -- rendering ---------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .rendering import ChannelRenderer

        if self._renderer is None:
            self._renderer = ChannelRenderer(self)
        frame = self._renderer.frame()
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def configure(**kw) -> dict:
    """Validate the scene's arguments; returns the config dict (shared by the
    single and the vector envs)."""
    c = dict(kw)
    if c["action_mode"] not in ACTION_MODES:
        raise ValueError(f"action_mode={c['action_mode']!r} is not one of {ACTION_MODES}")
    if c["action_mode"] != "height":
        raise ValueError(
            f"action_mode={c['action_mode']!r} needs a stiffness-resolved cycle map and the hairs' relaxation "
            "transients, calibrated from FSI step responses; flagenv ships only a rigid-hair surrogate "
            "(built from RigidBEM over H), so only action_mode='height' is available. Build an FSI-derived "
            "table over (H, Fm) with scripts/build_surrogate.py once the FSI solver is ready."
        )
    if c["action_type"] not in ACTION_TYPES:
        raise ValueError(f"action_type={c['action_type']!r} is not one of {ACTION_TYPES}")
    if c["fidelity"] not in FIDELITIES:
        raise ValueError(f"fidelity={c['fidelity']!r} is not one of {FIDELITIES}")
    if c["switch_model"] not in SWITCH_MODELS:
        raise ValueError(f"switch_model={c['switch_model']!r} is not one of {SWITCH_MODELS}")
    if c["walls"] not in WALLS:
        raise ValueError(f"walls={c['walls']!r}: hydrodynamic channel walls are not modelled yet; "
                         f"available: {WALLS} (end walls are hard stops)")
    n = c["n_levels"]
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n_levels={n!r} must be an integer >= 2")
    c["n_levels"] = int(n)
    c["Fm"] = _check_real("Fm", c["Fm"], 0.0)
    c["H_max"] = _check_real("H_max", c["H_max"], 0.0, 0.25, lo_open=True)
    c["channel_length"] = _check_real("channel_length", c["channel_length"], 0.0, 1000.0, lo_open=True)
    c["beats_per_step"] = _check_real("beats_per_step", c["beats_per_step"], 0.0, 100.0, lo_open=True)
    c["solver_dt"] = _check_real("solver_dt", c["solver_dt"], 0.0, 100.0, lo_open=True)
    c["switch_time"] = _check_real("switch_time", c["switch_time"], 0.0, 1e6, lo_open=True)
    c["tolerance"] = _check_real("tolerance", c["tolerance"], 0.0, None, lo_open=True)
    for w in ("w_progress", "w_power", "w_switch"):
        c[w] = _check_real(w, c[w], 0.0)
    c["gamma"] = _check_real("gamma", c["gamma"], 0.0, 1.0, lo_open=True)
    c["drift_speed"] = _check_real("drift_speed", c["drift_speed"], 0.0, 0.5)
    c["drift_period"] = _check_real("drift_period", c["drift_period"], 0.0, None, lo_open=True)
    if c["hair_quantum"] is None:
        # solver nodes every tenth of a discrete level (levels are nodes), or H_max/40
        steps = 10 * (c["n_levels"] - 1) if c["action_type"] == "discrete" else 40
        c["hair_quantum"] = c["H_max"] / steps
    c["hair_quantum"] = _check_real("hair_quantum", c["hair_quantum"], 0.0, 0.05, lo_open=True)
    c["observe_drift"] = bool(c["observe_drift"])
    n_sub = max(1, math.ceil(c["beats_per_step"] / c["solver_dt"] - 1e-9))
    c["n_substeps"] = n_sub
    c["dt"] = c["beats_per_step"] / n_sub
    c["observe_phase"] = abs(c["beats_per_step"] - round(c["beats_per_step"])) > 1e-12
    return c


__all__ = ["SwimmerChannelEnv", "EnvSolverError", "configure", "V_REF", "D_REF"]
