"""The 1-D scene (Reach, Shuttle): a swimmer on the axis of a straight
channel, steered by switching the height (or the stiffness) of its
mastigonemes, both rows tied to one command.

It is one family over the env core (``core.EnvCore``): the commands and the
actuators' lags are the actuator layer's (``actuators.Actuators``, rows=1),
the velocities the physics model's (``models.AxisModel`` over a backend of
``backends.py``); this module is the scene between them (the centre's
motion between the end walls, the drift) and the step's bookkeeping.

Two clocks (as in Gymnasium's MuJoCo ``frame_skip``): a control step lasts
``beats_per_step`` beat periods T; inside it the hair dynamics and the
swimmer are advanced in ``n_substeps`` solver steps of length
``dt = beats_per_step / n_substeps`` [T] (at most ``solver_dt``).

Per solver step [t, t + dt]:

1. the hair height H [λ] moves toward the command H_cmd, either as a
   first-order lag, H(t+dt) = H_cmd + (H - H_cmd) exp(-dt / switch_time), or
   rate-limited at H_max / switch_time per beat;
2. the model (``models.AxisModel``: on the axis V = Ω = 0) returns the mean
   velocity U [λ/T] and power P [μλ²/T²] over the phase interval at the
   substep's mean height (H(t) + H(t+dt)) / 2 (and, in the stiffness modes,
   the material's mean ln Fm, advancing the hairs' hidden state);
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
import time

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from .actuators import ACTION_MODES, ACTION_TYPES, SWITCH_MODELS, Actuators
from .backends import make_backend, make_flex_backend, phase_key
from .core import (GAMMA, SOLVER_FAILURES, V_OBS_MAX, V_REF, EnvCore, EnvSolverError, check_choice, check_levels,
                   check_real, clock, same)
from .models import AxisModel

FIDELITIES = ("surrogate", "rft", "bem", "fsi", "transient", "quasistatic")
HEIGHT_FIDELITIES = ("surrogate", "rft", "bem", "fsi")
FLEX_FIDELITIES = ("transient", "quasistatic", "fsi")  # action_mode "stiffness" / "both"
RIGID_FIDELITIES = ("surrogate", "rft", "bem")  # rigid hairs: no stiffness to switch
SOLVER_ERROR_MODES = ("raise", "truncate")
# the defaults of the stiffness modes' own arguments (EzPickle records only those changed, so that
# action_mode="height" envs pickle and report exactly as before)
FLEX_DEFAULTS = {"Fm_range": (0.01, 10.0), "n_stiffness_levels": None, "H_fixed": None, "H_ref": None,
                 "H_min": 0.0, "stiffness_time": 1.0, "stiffness_map": None, "transient_model": None,
                 "fsi_options": None, "on_solver_error": "raise"}
WALLS = ("none",)
# [λ] scale of the distance observation: five tolerance bands (0.05 λ each), so that the band is
# 0.2 in observation units and a plain MLP resolves it without VecNormalize (measured:
# scripts/bench_plain_sb3.py learns in fewer steps than with distance / channel_length).
D_REF = 0.25
WAVE_SPEED = 1.0  # c = λ/T in the package's units
_same, _check_real = same, check_real  # the names other modules and scripts import


class SwimmerChannelEnv(EnvCore):
    """Base class; see ``ReachEnv`` and ``ShuttleEnv`` for the documented tasks."""

    def __init__(
        self,
        *,
        action_mode: str = "height",
        action_type: str = "discrete",
        n_levels: int = 5,
        H_max: float = 0.125,
        fidelity: str | None = None,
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
        Fm_range: tuple = FLEX_DEFAULTS["Fm_range"],
        n_stiffness_levels: int | None = None,
        H_fixed: float | None = None,
        H_ref: float | None = None,
        H_min: float = 0.0,
        stiffness_time: float = 1.0,
        stiffness_map: str | None = None,
        transient_model: str | None = None,
        fsi_options: dict | None = None,
        on_solver_error: str = "raise",
    ):
        if fidelity is None:  # the default rung of the action mode
            fidelity = "surrogate" if action_mode == "height" else "transient"
        flex_kw = dict(Fm_range=Fm_range, n_stiffness_levels=n_stiffness_levels, H_fixed=H_fixed, H_ref=H_ref,
                       H_min=H_min, stiffness_time=stiffness_time, stiffness_map=stiffness_map,
                       transient_model=transient_model, fsi_options=fsi_options, on_solver_error=on_solver_error)
        changed = {k: v for k, v in flex_kw.items() if not same(v, FLEX_DEFAULTS[k])}
        EzPickle.__init__(
            self, action_mode=action_mode, action_type=action_type, n_levels=n_levels, H_max=H_max,
            fidelity=fidelity, Fm=Fm, channel_length=channel_length, beats_per_step=beats_per_step,
            solver_dt=solver_dt, switch_time=switch_time, switch_model=switch_model, tolerance=tolerance,
            w_progress=w_progress, w_power=w_power, w_switch=w_switch, gamma=gamma,
            drift_speed=drift_speed, drift_period=drift_period, observe_drift=observe_drift, walls=walls,
            hair_quantum=hair_quantum, surrogate_path=surrogate_path, render_mode=render_mode,
            render_flow=render_flow, **changed, **self._task_kwargs(),
        )
        self.config = configure(
            action_mode=action_mode, action_type=action_type, n_levels=n_levels, H_max=H_max, fidelity=fidelity,
            Fm=Fm, channel_length=channel_length, beats_per_step=beats_per_step, solver_dt=solver_dt,
            switch_time=switch_time, switch_model=switch_model, tolerance=tolerance, w_progress=w_progress,
            w_power=w_power, w_switch=w_switch, gamma=gamma, drift_speed=drift_speed, drift_period=drift_period,
            observe_drift=observe_drift, walls=walls, hair_quantum=hair_quantum, surrogate_path=surrogate_path,
            **flex_kw,
        )
        c = self.config
        self._check_render_mode(render_mode)
        self.fidelity = c["fidelity"]
        if render_flow and c["fidelity"] != "bem":
            raise ValueError(f"render_flow=True draws the flow from the boundary-element tractions and needs "
                             f"fidelity='bem' (got {c['fidelity']!r})")
        self.render_flow = bool(render_flow)
        self._flex = c["action_mode"] != "height"
        if self._flex:
            # fsi solves a lagging height on the hair_quantum grid; a fixed height (stiffness) as it is
            quantum = c["hair_quantum"] if c["action_mode"] == "both" else None
            self.backend = make_flex_backend(c["fidelity"], stiffness_map=stiffness_map, transient_model=transient_model,
                                             hair_quantum=quantum, fsi_options=c["fsi_options"],
                                             H_ref=c["H_ref"], surrogate_path=surrogate_path)
        else:
            self.backend = make_backend(c["fidelity"], Fm=c["Fm"], hair_quantum=c["hair_quantum"],
                                        surrogate_path=surrogate_path)
        self.model = AxisModel(self.backend)  # the physics-model interface (models.py) over the backend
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
        # the actuator layer (actuators.py): both rows tied to one command
        flex_act = {k: c[k] for k in ("H_min", "H_fixed", "H_ref", "Fm_range", "n_stiffness_levels",
                                      "stiffness_time")} if self._flex else {}
        self.act = Actuators(mode=c["action_mode"], action_type=c["action_type"], rows=1, n_levels=c["n_levels"],
                             H_max=self.H_max, dt=self.dt, switch_time=c["switch_time"],
                             switch_model=c["switch_model"], **flex_act)
        self.action_space = self.act.action_space
        self._penalty, self._w_switch, self._cmd_obs = self.act.switch_penalty, c["w_switch"], self.act.command_obs
        self._lag_decay = self.act.lag_decay
        self._rate_dH = self.act.rate_dH  # [λ] per substep
        self._P_ref = self.backend.cycle_average(0.0)[1]  # [μλ²/T²] smooth flagellum
        self._fns = None
        if self._flex:
            self._configure_flex()
        elif c["action_type"] == "discrete":
            self._levels = self.act.H_levels
        lo, hi = self._obs_bounds()
        self.observation_space = spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)
        self._renderer = None
        # state (set in reset)
        self.x = self.target = self.H = self.H_cmd = 0.0
        if not self._flex:
            self.S = self.S_cmd = None  # no rigidity command in height mode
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
        clo, chi = self.act.command_obs_bounds()  # (actual, commanded) per commanded quantity
        lo = [-d_max, -V_OBS_MAX / V_REF] + clo
        hi = [d_max, V_OBS_MAX / V_REF] + chi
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
    def decode_action(self, action):
        """Commanded hair height H_cmd [λ] for ``action`` (action_mode
        "height"), or (H_cmd [λ], S_cmd = ln Fm_cmd) for "stiffness" and
        "both"; raises ValueError for an action outside the space
        (``Actuators.decode``)."""
        H_cmd, S_cmd = self.act.decode(action)
        return (H_cmd, S_cmd) if self._flex else H_cmd

    def _hair_step(self, H: float, H_cmd: float) -> float:
        return self.act.height_step(H, H_cmd)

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

    def _phase_keys(self, n_step: int) -> list:
        """The phase intervals (``backends.phase_key``) of the substeps of
        control step ``n_step``."""
        t0 = n_step * self.step_beats
        return [phase_key(t0 + j * self.dt, self.dt) for j in range(self.n_substeps)]

    _flex_keys = _phase_keys  # the name agents/flex_oracle.py reads

    def _substep_fns(self, n_step: int):
        """The model's functions (H, lnFm) -> (U, P) for the substeps of
        control step ``n_step`` (``models.AxisModel.axis_fns``; cached when a
        control step is a whole number of beats, so that every step sees the
        same phases)."""
        if self._fns is not None:
            return self._fns
        fns = self.model.axis_fns(self._phase_keys(n_step), self.dt)
        if abs(self.step_beats - round(self.step_beats)) < 1e-12:
            self._fns = fns
        return fns

    def _advance(self, H_cmd: float, S_cmd: float | None = None) -> dict:
        """Advance one control step; returns the step record.  Per substep:
        the actuators (``Actuators``: the height's lag or rate limit, the
        material's lag in the stiffness modes), the model's (U, P) at the
        substep's mean height and material (on the axis V = Ω = 0), then the
        swimmer between the end walls."""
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
        act = self.act
        flex = self._flex
        moves_H = act.commands_height
        lag = act.lag
        decay = act.lag_decay
        if flex:
            S = self.S
            S_decay, S_mean = act.S_decay, act.S_mean
            lnFm = act.lnFm
        has_drift = self.config["drift_speed"] != 0.0
        x_lo, x_hi = self.x_lo, self.x_hi
        for j in range(self.n_substeps):
            if not moves_H:
                H1 = H
            else:
                H1 = H_cmd + (H - H_cmd) * decay if lag else act.height_step(H, H_cmd)
            if flex:
                Hm = 0.5 * (H + H1)
                U, P = fns[j](Hm, lnFm(Hm, S_cmd + (S - S_cmd) * S_mean))
                S = S_cmd + (S - S_cmd) * S_decay
            else:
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
        st = {"x0": x0, "x": x, "H": H, "H_cmd": H_cmd, "energy": E, "power": E / T_step,
              "velocity": (x - x0) / T_step, "U_swim": swim / T_step, "drift": drift / T_step, "wall": wall,
              "dt": T_step}
        if flex:
            st["S"], st["S_cmd"] = S, S_cmd
        return st

    # -- action modes "stiffness" and "both" ---------------------------------
    # Two clocks act on the hairs, kept apart: the env's actuators (the height
    # H follows H_cmd with switch_time, the material's rigidity S = ln Fm_ref
    # follows S_cmd with stiffness_time, both first-order lags) and the
    # hairs' physical answer to the material they are made of, which is the
    # backend's (``backends.TableHairBackend``, ``FSILoopBackend``).  Fixed
    # material: Fm = Fm_ref (H / H_ref)^3 (EI is the material's).
    def _configure_flex(self) -> None:
        c = self.config
        a = self.act  # the commands' ranges, levels and lags (names kept for the agents and tests)
        self.H_ref, self.H_fixed, self.H_min = a.H_ref, a.H_fixed, a.H_min
        self.S_lo, self.S_hi, self._S_span = a.S_lo, a.S_hi, a.S_span  # ln Fm command range (at H_ref)
        self._S_decay, self._S_mean = a.S_decay, a.S_mean
        self._check_flex_ranges()
        if c["action_mode"] == "stiffness" and c["fidelity"] != "fsi":
            self.backend.fix_height(self.H_fixed)
        self._S_levels = a.S_levels
        if c["action_mode"] == "both":
            self._H_levels = a.H_levels
        self._H_span = a.H_span
        self._started = False
        self.S = self.S_cmd = self.S_lo
        self.flex_steps = 0
        self.flex_wall_s = 0.0
        self.solver_failures = 0

    def _check_flex_ranges(self) -> None:
        """The command ranges against what the backend can answer (one-line
        ValueErrors naming the parameter and its range)."""
        c = self.config
        F_lo, F_hi = c["Fm_range"]
        both = c["action_mode"] == "both"
        H_top = self.H_max if both else self.H_fixed
        Fm_top = F_hi * (H_top / self.H_ref) ** 3  # the floppiest hair the commands make
        b = self.backend
        if c["fidelity"] == "fsi":
            if both and not self.H_min >= c["hair_quantum"]:
                raise ValueError(f"H_min={self.H_min!r}: fidelity 'fsi' needs hairs at every commanded height, "
                                 f"H >= hair_quantum = {c['hair_quantum']} λ")
            return
        tb = b.table
        src = tb.provenance.get("build_command") or "the stiffness map"
        T_lo, T_hi = b.Fm_range
        HT_lo, HT_hi = b.H_range
        if not (T_lo * (1 - 1e-9) <= F_lo and F_hi <= T_hi * (1 + 1e-9)):
            raise ValueError(f"Fm_range=({F_lo:g}, {F_hi:g}): the Fm command must lie in the stiffness map's range "
                             f"[{T_lo:g}, {T_hi:g}] (built by {src})")
        if Fm_top > T_hi * (1 + 1e-9):
            raise ValueError(f"Fm_range=({F_lo:g}, {F_hi:g}) at H_ref={self.H_ref:g} gives Fm={Fm_top:g} at H={H_top:g}, "
                             f"outside the stiffness map's Fm range [{T_lo:g}, {T_hi:g}]")
        H_lo = self.H_min if both else self.H_fixed
        name = "H_max" if both else "H_fixed"
        if not (HT_lo <= H_lo and H_top <= HT_hi):
            raise ValueError(f"{name}={H_top:g}: the commanded heights [{H_lo:g}, {H_top:g}] must lie in the stiffness "
                             f"map's H range [{HT_lo:g}, {HT_hi:g}]")

    def _Fm_material(self, H: float, S: float) -> float:
        """The material's Fm at height H [λ]: Fm_ref (H/H_ref)^3, Fm_ref = e^S."""
        return self.act.Fm_material(H, S)

    def _lnFm(self, H: float, S: float) -> float:
        """ln of the material's Fm at height H (−inf for no hairs)."""
        return self.act.lnFm(H, S)

    def _reset_flex(self) -> None:
        """Level 0 of every command (the lowest height, the stiffest
        material), the hairs settled at it (the backend's settled gait)."""
        self.H = self.H_cmd = self.act.H0
        self.S = self.S_cmd = self.act.S0
        self.model.start(self.H, self._lnFm(self.H, self.S), (0.0, 0.0))
        self._started = True

    def _switch_cost(self, st: dict) -> float:
        """The switching term's |Δ command| (before the weight): |ΔH_cmd| / H_max
        in height mode; in the stiffness modes the change of the commanded
        ln Fm over its range, plus the height's over its range in "both"."""
        return self.act.switch_cost(st["H_cmd"], st["H_cmd_prev"], st.get("S_cmd"), st.get("S_cmd_prev"))

    def _switch_term(self, st: dict) -> float:
        """The reward's switching term, −w_switch · ``_switch_cost`` (``Actuators.switch_penalty``)."""
        if self._flex:
            return self._penalty(self._w_switch, st["H_cmd"], st["H_cmd_prev"], st["S_cmd"], st["S_cmd_prev"])
        return self._penalty(self._w_switch, st["H_cmd"], st["H_cmd_prev"])

    def _solver_failure(self, exc, H_cmd, S_cmd):
        """A solver failure inside ``step``: EnvSolverError with the state to
        reproduce it (the env's arguments and state at the start of the
        step, and for ``fsi`` the FSIState then, under ``state["fsi_state"]``),
        or with ``on_solver_error="truncate"`` the end of the episode
        (truncated, the failure and its state in ``info["solver_failure"]``)."""
        b = self.backend
        state = {**self._state(), "H_cmd_new": H_cmd, "Fm_ref_cmd_new": math.exp(S_cmd), "error": repr(exc)}
        err = EnvSolverError(f"{self.fidelity} solver failed in step {self.n_steps}: {exc!r}", state)
        if b.fidelity == "fsi":
            err.state["fsi_state"] = b.failure_state()
            b.set_hidden(b.failure_state())  # the env stays at the start of the failed step
        self.solver_failures += 1
        if self.config["on_solver_error"] == "raise":
            raise err from exc
        info = {"x": self.x, "target": self.target, "t": self.n_steps * self.step_beats, "H": self.H,
                "H_cmd": self.H_cmd, "fidelity": self.fidelity, "model": b.model,
                "solver_failure": {"error": repr(exc), "state": err.state}}
        return self._obs(), 0.0, False, True, info


    # -- pickling: EzPickle re-creates the env from its arguments; the dynamic
    # state (position, hairs, clocks, task, random generator) rides along so
    # that a pickled env continues its trajectory exactly.
    _DYNAMIC = ("x", "target", "H", "H_cmd", "n_steps", "v_last", "_drift_phase", "_last", "_np_random",
                "_np_random_seed")
    _TASK_DYNAMIC: tuple = ()

    def __getstate__(self):
        keys = self._DYNAMIC + self._TASK_DYNAMIC
        d = {"ezpickle": EzPickle.__getstate__(self),
             "dynamic": {k: self.__dict__[k] for k in keys if k in self.__dict__}}
        if self._flex:  # the material's rigidity and the hairs' hidden state
            d["flex"] = {"S": self.S, "S_cmd": self.S_cmd, "_started": self._started,
                         "hidden": self.model.get_hidden() if self._started else None}
        return d

    def __setstate__(self, d):
        EzPickle.__setstate__(self, d["ezpickle"])
        self.__dict__.update(d["dynamic"])
        if "flex" in d:
            f = d["flex"]
            self.S, self.S_cmd, self._started = f["S"], f["S_cmd"], f["_started"]
            if f["hidden"] is not None:
                self.model.set_hidden(f["hidden"])

    def solver_stats(self) -> dict:
        """The backend's work counters over the env's life (cycles solved,
        cache hits, solver wall time); not in ``info`` because they depend on
        what the cache already held.  In the stiffness modes also the env
        steps taken, their wall time and steps per second (physics only:
        the backend's substeps and the task bookkeeping, not the reset), and
        the solver failures that ended an episode."""
        if not self._flex:
            return self.backend.stats()
        return {**self.backend.stats(), "env_steps": self.flex_steps, "step_wall_s": self.flex_wall_s,
                "steps_per_s": self.flex_steps / self.flex_wall_s if self.flex_wall_s > 0 else None,
                "solver_failures": self.solver_failures}

    def _state(self) -> dict:
        st = {"kwargs": dict(self._ezpickle_kwargs), "x": self.x, "t": self.n_steps * self.step_beats,
              "H": self.H, "H_cmd": self.H_cmd, "n_steps": self.n_steps, "target": self.target}
        if self._flex:
            st.update({"Fm_ref": math.exp(self.S), "Fm_ref_cmd": math.exp(self.S_cmd),
                       "hidden": self.model.hidden() if self._started else None})
        return st

    # -- gymnasium API -----------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.n_steps = 0
        self.v_last = 0.0
        self.H = self.H_cmd = 0.0
        if self._flex:
            self._reset_flex()
        self._drift_phase = float(rng.uniform(0.0, 2.0 * math.pi)) if self.config["drift_speed"] else 0.0
        self._task_reset(rng)
        self._last = None
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._reset_info()

    def _reset_info(self) -> dict:
        info = {"x": self.x, "target": self.target, "H": self.H, "fidelity": self.fidelity}
        if self._flex:
            info.update({"Fm": self._Fm_material(self.H, self.S), "model": self.backend.model})
        return info

    def step(self, action):
        flex = self._flex
        H_cmd, S_cmd = self.act.decode(action)  # S_cmd: the stiffness modes' command (None in height mode)
        if flex:
            S_cmd_prev = self.S_cmd
            t_wall = time.perf_counter()
            if self.backend.fidelity == "fsi":
                self.backend.begin_step()
        H_cmd_prev = self.H_cmd
        try:
            st = self._advance(H_cmd, S_cmd) if flex else self._advance(H_cmd)
        except SOLVER_FAILURES as exc:
            if flex:
                return self._solver_failure(exc, H_cmd, S_cmd)
            raise EnvSolverError(f"{self.fidelity} solver failed in step {self.n_steps}: {exc!r}",
                                 {**self._state(), "H_cmd_new": H_cmd, "error": repr(exc)}) from exc
        if not (math.isfinite(st["x"]) and math.isfinite(st["energy"])) or abs(st["velocity"]) > V_OBS_MAX:
            new = {"H_cmd_new": H_cmd, "Fm_ref_cmd_new": math.exp(S_cmd)} if flex else {"H_cmd_new": H_cmd}
            raise EnvSolverError(f"{self.fidelity} gave an unphysical step (velocity {st['velocity']!r} λ/T, "
                                 f"energy {st['energy']!r})", {**self._state(), **new})
        st["H_cmd_prev"] = H_cmd_prev
        st["target_prev"] = self.target
        x_prev = self.x
        self.x, self.H, self.H_cmd = st["x"], st["H"], H_cmd
        if flex:
            st["S_cmd_prev"] = S_cmd_prev
            self.S, self.S_cmd = st["S"], S_cmd
            self.flex_wall_s += time.perf_counter() - t_wall
            self.flex_steps += 1
        self.v_last = st["velocity"]
        self.n_steps += 1
        self._task_update(x_prev)
        return self._finish_step(st, {
            "x": self.x, "target": self.target, "t": self.n_steps * self.step_beats, "velocity": st["velocity"],
            "U": st["U_swim"], "drift": st["drift"], "power": st["power"], "energy": st["energy"], "H": self.H,
            "H_cmd": self.H_cmd, **(self._flex_info() if flex else {}), "wall_contact": st["wall"],
            "fidelity": self.fidelity,
            "solver": {**self.model.diagnostics(), "substeps": self.n_substeps, "dt": self.dt}})

    def _flex_info(self) -> dict:
        """The stiffness modes' step info: the material's Fm at the hairs'
        height, its Fm_ref and command, the model and the hidden state."""
        b = self.backend
        return {"Fm": self._Fm_material(self.H, self.S), "Fm_ref": math.exp(self.S),
                "Fm_ref_cmd": math.exp(self.S_cmd), "model": b.model, "hidden": b.hidden()}

    def _obs(self) -> np.ndarray:
        o = [(self.target - self.x) / D_REF, self.v_last / V_REF] + self._cmd_obs(self.H, self.H_cmd, self.S, self.S_cmd)
        if self.observe_phase:
            ph = 2.0 * math.pi * ((self.n_steps * self.step_beats) % 1.0)
            o += [math.cos(ph), math.sin(ph)]
        if self.config["observe_drift"]:
            o.append(self.drift_at(self.n_steps * self.step_beats) / V_REF)
        o += self._task_obs()
        return np.array(o, dtype=np.float32)

    # -- rendering ---------------------------------------------------------
    def _make_renderer(self):
        from .rendering import ChannelRenderer

        return ChannelRenderer(self)


def configure(**kw) -> dict:
    """Validate the scene's arguments; returns the config dict (shared by the
    single and the vector envs)."""
    c = dict(kw)
    check_choice("action_mode", c["action_mode"], ACTION_MODES)
    flex = c["action_mode"] != "height"
    if c["action_mode"] == "both" and c["action_type"] not in ACTION_TYPES:
        raise ValueError(f"action_type={c['action_type']!r}: action_mode='both' takes 'discrete' (MultiDiscrete: "
                         "height level, stiffness level) or 'continuous' (Box(-1, 1, (2,))); a mix of a discrete and "
                         "a continuous command is not supported")
    check_choice("action_type", c["action_type"], ACTION_TYPES)
    check_choice("fidelity", c["fidelity"], FIDELITIES)
    if flex and c["fidelity"] in RIGID_FIDELITIES:
        raise ValueError(f"fidelity={c['fidelity']!r} has rigid hairs: action_mode={c['action_mode']!r} takes "
                         f"fidelity in {FLEX_FIDELITIES}")
    if not flex and c["fidelity"] not in HEIGHT_FIDELITIES:
        raise ValueError(f"fidelity={c['fidelity']!r} is a model of switching stiffness: action_mode='height' takes "
                         f"fidelity in {HEIGHT_FIDELITIES}")
    check_choice("on_solver_error", c["on_solver_error"], SOLVER_ERROR_MODES)
    if not flex and c["on_solver_error"] != "raise":
        raise ValueError(f"on_solver_error={c['on_solver_error']!r}: ending the episode on a solver failure is "
                         "offered in action_mode 'stiffness' and 'both'; action_mode='height' raises EnvSolverError")
    check_choice("switch_model", c["switch_model"], SWITCH_MODELS)
    if c["walls"] not in WALLS:
        raise ValueError(f"walls={c['walls']!r}: the 1-D tasks run on the channel's axis without side walls; "
                         f"available: {WALLS} (end walls are hard stops; the 2-D ids Navigate and Transit "
                         "model the side walls)")
    c["n_levels"] = check_levels("n_levels", c["n_levels"])
    c["Fm"] = check_real("Fm", c["Fm"], 0.0)
    c["H_max"] = check_real("H_max", c["H_max"], 0.0, 0.25, lo_open=True)
    c["channel_length"] = check_real("channel_length", c["channel_length"], 0.0, 1000.0, lo_open=True)
    c["beats_per_step"] = check_real("beats_per_step", c["beats_per_step"], 0.0, 100.0, lo_open=True)
    c["solver_dt"] = check_real("solver_dt", c["solver_dt"], 0.0, 100.0, lo_open=True)
    c["switch_time"] = check_real("switch_time", c["switch_time"], 0.0, 1e6, lo_open=True)
    c["tolerance"] = check_real("tolerance", c["tolerance"], 0.0, None, lo_open=True)
    for w in ("w_progress", "w_power", "w_switch"):
        c[w] = check_real(w, c[w], 0.0)
    c["gamma"] = check_real("gamma", c["gamma"], 0.0, 1.0, lo_open=True)
    c["drift_speed"] = check_real("drift_speed", c["drift_speed"], 0.0, 0.5)
    c["drift_period"] = check_real("drift_period", c["drift_period"], 0.0, None, lo_open=True)
    if c["hair_quantum"] is None:
        # solver nodes every tenth of a discrete level (levels are nodes), or H_max/40
        steps = 10 * (c["n_levels"] - 1) if c["action_type"] == "discrete" else 40
        c["hair_quantum"] = c["H_max"] / steps
    c["hair_quantum"] = check_real("hair_quantum", c["hair_quantum"], 0.0, 0.05, lo_open=True)
    c["observe_drift"] = bool(c["observe_drift"])
    if flex:
        _configure_flex_args(c)
    c["n_substeps"], c["dt"] = clock(c["beats_per_step"], c["solver_dt"])
    c["observe_phase"] = abs(c["beats_per_step"] - round(c["beats_per_step"])) > 1e-12
    return c


def _configure_flex_args(c: dict) -> None:
    """The stiffness modes' own arguments (``configure``)."""
    fr = c["Fm_range"]
    if not (isinstance(fr, (tuple, list)) and len(fr) == 2):
        raise ValueError(f"Fm_range={fr!r} must be a pair (Fm_min, Fm_max)")
    lo = check_real("Fm_range[0]", fr[0], 0.0, lo_open=True)
    hi = check_real("Fm_range[1]", fr[1], 0.0, lo_open=True)
    if not lo < hi:
        raise ValueError(f"Fm_range={fr!r} must have Fm_min < Fm_max")
    c["Fm_range"] = (lo, hi)
    if c["Fm"]:
        raise ValueError(f"Fm={c['Fm']!r}: in action_mode={c['action_mode']!r} the rigidity is the command "
                         "(Fm_range), not a fixed Fm")
    ns = c["n_levels"] if c["n_stiffness_levels"] is None else c["n_stiffness_levels"]
    c["n_stiffness_levels"] = check_levels("n_stiffness_levels", ns)
    c["H_fixed"] = c["H_max"] if c["H_fixed"] is None else check_real("H_fixed", c["H_fixed"], 0.0, 0.25,
                                                                         lo_open=True)
    c["H_ref"] = c["H_max"] if c["H_ref"] is None else check_real("H_ref", c["H_ref"], 0.0, 0.25, lo_open=True)
    if c["action_mode"] == "stiffness":
        c["H_ref"] = c["H_fixed"]  # the command is the Fm at the fixed height
    c["H_min"] = check_real("H_min", c["H_min"], 0.0, c["H_max"])
    if c["action_mode"] == "both" and not c["H_min"] < c["H_max"]:
        raise ValueError(f"H_min={c['H_min']!r} must be < H_max={c['H_max']!r}")
    c["stiffness_time"] = check_real("stiffness_time", c["stiffness_time"], 0.0, 1e6, lo_open=True)
    if c["fsi_options"] is not None and not isinstance(c["fsi_options"], dict):
        raise ValueError(f"fsi_options={c['fsi_options']!r} must be a dict (FlexibleFSI keywords, steps_per_cycle, "
                         "n_per_wavelength, n_per_hair, Nm)")
    if c["fidelity"] != "fsi" and c["fsi_options"]:
        raise ValueError(f"fsi_options is for fidelity='fsi' (got fidelity={c['fidelity']!r})")


__all__ = ["SwimmerChannelEnv", "EnvSolverError", "configure", "V_REF", "D_REF"]
