"""The 2-D scene of the steering tasks: a swimmer with a pose (x, y, θ) in a
channel of length ℓ = ``channel_length`` and width W = ``channel_width``,
steered by switching its two rows of mastigonemes apart.

Frames and units: lengths in λ, times in T.  Lab frame: x along the channel
(0 to ℓ), y across it (walls at y = ±W/2).  The pose is the body centre
(x, y) and the angle θ of the body's x axis (the direction the wave runs)
from the lab's x axis.  The upper row (``H_top``) is on the body's +y side.

**Two clocks** (as the 1-D envs, ``base.py``).  A control step lasts
``beats_per_step`` beats; inside it ``n_substeps`` solver steps of
dt = beats_per_step / n_substeps ≤ ``solver_dt`` [T].  Per solver step:

1. each row's height moves toward its command, as a first-order lag
   H ← H_cmd + (H − H_cmd) exp(−dt / switch_time) or rate-limited at
   H_max / switch_time per beat (``switch_model``);
2. the model (a ``models.SwimmerModel`` of rows=2, from ``models.pose_model``:
   ``steer_model``'s for the height mode) gives the cycle-averaged body-frame
   velocities (U, V, Ω) and power P at the substep's mean row heights and
   the pose at the substep's start (the channel solves behind it have the
   ``closed`` far field: the channel's ends are walls, no net flux);
3. the pose moves by the exact rigid-body motion of constant body-frame
   velocities over dt (a circular arc of radius |U|/|Ω| when V = 0), plus the
   background flow (``flow.py``: advection u(y) dt along x and rotation
   θ̇ = −(γ̇/2)(1 − B cos 2θ));
4. hard contact: the body is a rectangle of length L and half-thickness
   r_c = A + H_max (the envelope of the tallest hairs), whose half-extent
   across the channel is e_y(θ) = (L/2)|sin θ| + r_c|cos θ|.  If the centre
   leaves |y| ≤ W/2 − e_y(θ), it is put back on that line: the swimmer slides
   along the wall (the normal motion is removed, the tangential kept, the
   rotation is not blocked).  The channel's ends (x = 0, ℓ) are hard stops
   the same way with e_x(θ) = (L/2)|cos θ| + r_c|sin θ|.  Each contact is
   reported in ``info["contacts"]`` (wall "top"/"bottom"/"left"/"right",
   time, position).

The velocities are cycle averages: the beat's intra-cycle wobble is not
integrated (steps of whole beats are the model's natural clock).

The env core (``core.EnvCore``) and the actuator layer
(``actuators.Actuators``, rows=2: each row its own command) are the 1-D
tasks' as well.  The task subclasses (``navigate.py``, ``transit.py``) supply the hooks
``_task_reset``, ``_task_update``, ``_task_obs``, ``_task_obs_bounds``,
``_reward``, ``_is_terminated``, ``_info`` and ``_task_kwargs``, as the 1-D
tasks do.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np
import gymnasium as gym
from gymnasium import spaces
from gymnasium.utils import EzPickle

from .actuators import ACTION_MODES, ACTION_TYPES, SWITCH_MODELS, Actuators
from .backends import phase_key
from .core import (GAMMA, SOLVER_FAILURES, V_OBS_MAX, V_REF, EnvCore, EnvSolverError, check_choice, check_levels,
                   check_real, clock)
from .flow import PoiseuilleFlow
from .kernels_2d import advance_one, advance_one_stiff
from .models import BOTH_2D_MESSAGE, pose_model
from .steer_model import WALL_MODELS

FIDELITIES_2D = ("surrogate", "bem")  # action_mode "height" (rigid rows)
STIFFNESS_FIDELITIES_2D = ("quasistatic", "fsi")  # action_mode "stiffness" (elastic rows at H = 1/8)
DEFAULT_FIDELITY_2D = {"height": "surrogate", "stiffness": "quasistatic"}
# the stiffness mode's own arguments and their defaults (recorded by EzPickle in that mode only)
STIFFNESS_DEFAULTS_2D = {"Fm_range": (0.01, 10.0), "n_stiffness_levels": None, "stiffness_time": 1.0,
                         "stiffness_model": None, "fsi_options": None}
N_STIFFNESS_LEVELS_2D = 5  # the 1-D stiffness mode's five levels 0.01 … 10 (log-spaced), the channel model's
D_REF_2D = 1.0  # [λ] scale of the target's body-frame coordinates (one body length)
OMEGA_REF = 0.05  # [rad/T] scale of the observed turning rate (the one-row swimmer turns at ~0.034 rad/T)
TRAIL_MAX = 4000  # poses kept for the rendered trail


class SwimmerPoseEnv(EnvCore):
    """Base class of the 2-D tasks; see ``NavigateEnv`` and ``TransitEnv``."""

    def __init__(
        self,
        *,
        action_type: str = "discrete",
        n_levels: int = 3,
        H_max: float = 0.125,
        fidelity: str | None = None,
        walls: str = "map",
        channel_length: float = 6.0,
        channel_width: float = 2.0,
        beats_per_step: float = 2.0,
        solver_dt: float = 1.0,
        switch_time: float = 1.0,
        switch_model: str = "lag",
        flow_speed: float = 0.0,
        flow_alignment: float = 0.0,
        observe_flow: bool = False,
        w_progress: float = 10.0,
        w_power: float = 0.001,
        w_switch: float = 0.01,
        w_wall: float = 0.1,
        gamma: float = GAMMA,
        start_pose: tuple | None = None,
        bem_dH: float = 0.125 / 8,
        bem_dy: float = 0.05,
        bem_dtheta: float = 0.05,
        map_path: str | None = None,
        free_path: str | None = None,
        render_mode: str | None = None,
        action_mode: str = "height",
        Fm_range: tuple = STIFFNESS_DEFAULTS_2D["Fm_range"],
        n_stiffness_levels: int | None = None,
        stiffness_time: float = 1.0,
        stiffness_model: str | None = None,
        fsi_options: dict | None = None,
    ):
        check_choice("action_mode", action_mode, ACTION_MODES)
        if action_mode == "both":
            raise ValueError(BOTH_2D_MESSAGE)
        stiff = action_mode == "stiffness"
        if fidelity is None:  # the default rung of the action mode
            fidelity = DEFAULT_FIDELITY_2D[action_mode]
        stiff_kw = dict(Fm_range=Fm_range, n_stiffness_levels=n_stiffness_levels, stiffness_time=stiffness_time,
                        stiffness_model=stiffness_model, fsi_options=fsi_options)
        if not stiff and any(v != STIFFNESS_DEFAULTS_2D[k] for k, v in stiff_kw.items()):
            raise ValueError(f"{[k for k, v in stiff_kw.items() if v != STIFFNESS_DEFAULTS_2D[k]]} are arguments of "
                             "action_mode='stiffness'")
        # EzPickle records action_mode and the stiffness arguments only in that mode (the height mode pickles as
        # before)
        mode_kw = {"action_mode": action_mode, **stiff_kw} if stiff else {}
        EzPickle.__init__(
            self, action_type=action_type, n_levels=n_levels, H_max=H_max, fidelity=fidelity, walls=walls,
            channel_length=channel_length, channel_width=channel_width, beats_per_step=beats_per_step,
            solver_dt=solver_dt, switch_time=switch_time, switch_model=switch_model, flow_speed=flow_speed,
            flow_alignment=flow_alignment, observe_flow=observe_flow, w_progress=w_progress, w_power=w_power,
            w_switch=w_switch, w_wall=w_wall, gamma=gamma, start_pose=start_pose, bem_dH=bem_dH, bem_dy=bem_dy,
            bem_dtheta=bem_dtheta, map_path=map_path, free_path=free_path, render_mode=render_mode,
            **mode_kw, **self._task_kwargs(),
        )
        check_choice("action_type", action_type, ACTION_TYPES)
        if fidelity not in (STIFFNESS_FIDELITIES_2D if stiff else FIDELITIES_2D):
            pose_model(action_mode, fidelity)  # raises the one-line error naming the mode's fidelities
        check_choice("walls", walls, WALL_MODELS)
        check_choice("switch_model", switch_model, SWITCH_MODELS)
        self.n_levels = check_levels("n_levels", n_levels)
        self._check_render_mode(render_mode)
        self.action_type, self.fidelity, self.walls = action_type, fidelity, walls
        self.H_max = check_real("H_max", H_max, 0.0, 0.25, lo_open=True)
        self.length = check_real("channel_length", channel_length, 0.0, 1000.0, lo_open=True)
        self.W = check_real("channel_width", channel_width, 0.0, 100.0, lo_open=True)
        self.step_beats = check_real("beats_per_step", beats_per_step, 0.0, 100.0, lo_open=True)
        solver_dt = check_real("solver_dt", solver_dt, 0.0, 100.0, lo_open=True)
        self.switch_time = check_real("switch_time", switch_time, 0.0, 1e6, lo_open=True)
        self.switch_model = switch_model
        self.flow_speed = check_real("flow_speed", flow_speed, -0.5, 0.5)
        self.flow_alignment = check_real("flow_alignment", flow_alignment, 0.0, 1.0)
        if self.flow_alignment >= 1.0:
            raise ValueError(f"flow_alignment={flow_alignment!r} must be < 1 (Bretherton's B of a finite body)")
        self.observe_flow = bool(observe_flow)
        self.w_progress = check_real("w_progress", w_progress, 0.0)
        self.w_power = check_real("w_power", w_power, 0.0)
        self.w_switch = check_real("w_switch", w_switch, 0.0)
        self.w_wall = check_real("w_wall", w_wall, 0.0)
        self.gamma = check_real("gamma", gamma, 0.0, 1.0, lo_open=True)
        # the model: a rows=2 SwimmerModel (models.py) for the action mode and the fidelity
        self.action_mode = action_mode
        self._stiff = stiff
        mkw = {"stiffness_model": stiffness_model} if stiff else {}
        if fsi_options is not None:
            if not isinstance(fsi_options, dict):
                raise ValueError(f"fsi_options={fsi_options!r} must be a dict (FlexibleFSI keywords, steps_per_cycle, "
                                 "the mesh, pose_bucket, cache_dir)")
            if fidelity != "fsi":
                raise ValueError(f"fsi_options given with fidelity={fidelity!r}: they are fidelity 'fsi''s")
            fo = dict(fsi_options)
            mkw.update({k: fo.pop(k) for k in ("pose_bucket", "cache_dir") if k in fo}, fsi_options=fo)
        self.model = pose_model(action_mode, fidelity, walls=walls, channel_width=self.W, map_path=map_path,
                                free_path=free_path, bem_dH=bem_dH, bem_dy=bem_dy, bem_dtheta=bem_dtheta, **mkw)
        lo, hi = self.model.H_range
        if stiff:
            if abs(self.H_max - hi) > 1e-12:
                raise ValueError(f"H_max={self.H_max!r}: action_mode='stiffness' switches rigidities at the channel "
                                 f"stiffness model's one hair height H = {hi} λ; pass H_max={hi}")
            Fm_range = self._check_Fm_range(Fm_range)
            ns = N_STIFFNESS_LEVELS_2D if n_stiffness_levels is None else n_stiffness_levels
            n_stiffness_levels = check_levels("n_stiffness_levels", ns)
            stiffness_time = check_real("stiffness_time", stiffness_time, 0.0, 1e6, lo_open=True)
            self.Fm_range, self.stiffness_time = Fm_range, stiffness_time
        elif self.H_max > hi + 1e-12:
            raise ValueError(f"H_max={self.H_max!r} is above the tables' rows ({hi} λ)")
        fixed = self.model.fixed
        self.body_length = float(fixed["L"])  # [λ]
        self.r_contact = float(fixed["A"]) + self.H_max  # [λ] half-thickness of the hairs' envelope
        self.r_turn = math.hypot(0.5 * self.body_length, self.r_contact)  # [λ] largest half-extent over θ
        if self.W <= 2.0 * self.r_turn:
            raise ValueError(f"channel_width={self.W!r} is too narrow for the swimmer: turning it (L={self.body_length}"
                             f" λ, envelope A + H_max = {self.r_contact:.3g} λ) needs W > {2 * self.r_turn:.3f} λ")
        if self.length <= 2.0 * self.r_turn + 0.5:
            raise ValueError(f"channel_length={self.length!r} leaves no room to swim: it needs > "
                             f"{2 * self.r_turn + 0.5:.3f} λ")
        self.n_substeps, self.dt = clock(self.step_beats, solver_dt)  # dt [T]
        # the actuator layer (actuators.py): each row its own command
        flex_act = dict(H_fixed=self.H_max, H_ref=self.H_max, Fm_range=Fm_range,
                        n_stiffness_levels=n_stiffness_levels, stiffness_time=stiffness_time) if stiff else {}
        self.act = Actuators(mode=action_mode, action_type=action_type, rows=2, n_levels=self.n_levels,
                             H_max=self.H_max, dt=self.dt, switch_time=self.switch_time, switch_model=switch_model,
                             **flex_act)
        self._lag_decay = self.act.lag_decay
        self._rate_dH = self.act.rate_dH  # [λ] per substep
        self.flow = PoiseuilleFlow(self.flow_speed, self.W, self.flow_alignment) if self.flow_speed else None
        self._check_headway()
        self._P_ref = self.model.velocity(0.0, 0.0, 0.0, 0.0)[3]  # [μλ²/T²] smooth flagellum on the axis
        self.start_pose = None if start_pose is None else self.check_pose(start_pose, "start_pose")
        self.action_space = self.act.action_space
        self._cmd_obs = self.act.command_obs
        if action_type == "discrete":
            self._levels = self.act.H_levels
        lo, hi = self._obs_bounds()
        self.observation_space = spaces.Box(np.asarray(lo, np.float32), np.asarray(hi, np.float32), dtype=np.float32)
        self._kernel = None
        if fidelity == "surrogate" and (self.model.map is None or self.model.full):  # a window map: Python
            from .kernels_2d import model_args, step_params

            self._kernel = (model_args(self.model)[:8], step_params(self), np.zeros((self.n_substeps, 4)))
        self._stiff_kernel = None
        if stiff and fidelity == "quasistatic" and (self.model.map is None or self.model.full) and \
                self.model.csm.kind == "hybrid":
            from .kernels_2d import model_args, step_params, stiffness_args

            self._stiff_kernel = (model_args(self.model.rigid)[:8], step_params(self), self.act.S_decay,
                                  self.act.S_mean, stiffness_args(self.model.csm), np.zeros((self.n_substeps, 4)))
        self._renderer = None
        self.x = self.y = self.theta = 0.0
        self.H_top = self.H_bot = self.cmd_top = self.cmd_bot = 0.0
        # the rows' material ln Fm and its commands (action_mode "stiffness"; None otherwise)
        self.S_top = self.S_bot = self.Scmd_top = self.Scmd_bot = None
        if stiff:
            self.S_lo, self.S_hi = self.act.S_lo, self.act.S_hi
            self._S_decay, self._S_mean = self.act.S_decay, self.act.S_mean
        self.target = (0.0, 0.0)
        self.n_steps = 0
        self.v_last = (0.0, 0.0, 0.0)
        self.trail: deque = deque(maxlen=TRAIL_MAX)
        self._last = None

    # -- configuration and bad input -------------------------------------------
    def _task_kwargs(self) -> dict:
        return {}

    def _task_obs_bounds(self):
        """The task's own observation entries: one on [0, 1] (Navigate's hold, Transit's progress)."""
        return [0.0], [1.0]

    def _check_Fm_range(self, Fm_range) -> tuple:
        """The rigidity command's (Fm_min, Fm_max) inside the model's Fm range."""
        if not (isinstance(Fm_range, (tuple, list)) and len(Fm_range) == 2):
            raise ValueError(f"Fm_range={Fm_range!r} must be a pair (Fm_min, Fm_max)")
        lo = check_real("Fm_range[0]", Fm_range[0], 0.0, lo_open=True)
        hi = check_real("Fm_range[1]", Fm_range[1], 0.0, lo_open=True)
        m_lo, m_hi = self.model.Fm_range
        if not lo < hi:
            raise ValueError(f"Fm_range={Fm_range!r} must have Fm_min < Fm_max")
        if lo < m_lo * (1 - 1e-9) or hi > m_hi * (1 + 1e-9):
            raise ValueError(f"Fm_range={Fm_range!r}: the rigidity command must lie in the channel stiffness model's "
                             f"Fm range [{m_lo:g}, {m_hi:g}]")
        return (lo, hi)

    def _check_headway(self) -> None:
        """Refuse a flow the swimmer cannot make headway against anywhere it
        can be: |u(y)| ≥ its best speed U_max at every reachable y (the slowest
        flow is at the wall contact line |y| = W/2 − r_c).  A flow faster than
        U_max on the axis only is allowed (the swimmer can still gain ground
        near the walls) and warned about once."""
        if self.flow is None:
            return
        U_max = self.model.U_max()
        self.U_max = U_max
        y_edge = 0.5 * self.W - self.r_contact
        u_edge = abs(float(self.flow.u(y_edge)))
        if u_edge >= U_max:
            raise ValueError(f"flow_speed={self.flow_speed!r} λ/T is too fast: the flow at the closest approach to "
                             f"the walls ({u_edge:.4f} λ/T) beats the swimmer's best speed U_max = {U_max:.4f} λ/T, "
                             "so it can make no headway anywhere")
        if abs(self.flow_speed) >= U_max:
            gym.logger.warn(f"flow_speed={self.flow_speed!r} λ/T beats the swimmer's best speed {U_max:.4f} λ/T on "
                            "the channel's axis: headway is possible only near the walls")

    def check_pose(self, pose, name: str = "start_pose") -> tuple:
        """(x, y, θ) as floats, refusing a pose whose body crosses a wall."""
        if not (isinstance(pose, (tuple, list, np.ndarray)) and len(pose) == 3):
            raise ValueError(f"{name}={pose!r} must be (x [λ], y [λ], theta [rad])")
        x, y, th = (check_real(f"{name}[{i}]", v) for i, v in enumerate(pose))
        ex, ey = self.extents(th)
        if abs(y) > 0.5 * self.W - ey + 1e-12:
            raise ValueError(f"{name}={tuple(pose)!r} crosses a side wall: at theta={th:.3g} rad the body reaches "
                             f"|y| <= {ey:.3f} λ from its centre, so |y| must be <= {0.5 * self.W - ey:.3f} λ "
                             f"(W = {self.W} λ)")
        if not (ex - 1e-12 <= x <= self.length - ex + 1e-12):
            raise ValueError(f"{name}={tuple(pose)!r} crosses an end of the channel: x must lie in "
                             f"[{ex:.3f}, {self.length - ex:.3f}] λ at theta={th:.3g} rad")
        return (x, y, th)

    def check_target(self, target, name: str = "target") -> tuple:
        """(x*, y*) inside the region the swimmer's centre can reach."""
        if not (isinstance(target, (tuple, list, np.ndarray)) and len(target) == 2):
            raise ValueError(f"{name}={target!r} must be (x [λ], y [λ])")
        x, y = (check_real(f"{name}[{i}]", v) for i, v in enumerate(target))
        ymax = 0.5 * self.W - self.r_contact
        xlo, xhi = self.x_range()
        if abs(y) > ymax or not (xlo <= x <= xhi):
            raise ValueError(f"{name}={tuple(target)!r} is outside the channel: the swimmer's centre reaches "
                             f"x in [{xlo:.3f}, {xhi:.3f}] λ and |y| <= {ymax:.3f} λ (W = {self.W} λ, "
                             f"channel_length = {self.length} λ)")
        return (x, y)

    def extents(self, theta: float):
        """Half-extents (e_x, e_y) [λ] of the body's rectangle at angle θ."""
        c, s = abs(math.cos(theta)), abs(math.sin(theta))
        hl, r = 0.5 * self.body_length, self.r_contact
        return hl * c + r * s, hl * s + r * c

    def x_range(self):
        """The centre's x range [λ] at θ = 0."""
        return 0.5 * self.body_length, self.length - 0.5 * self.body_length

    def _obs_bounds(self):
        d = math.hypot(self.length, self.W) / D_REF_2D
        v = V_OBS_MAX / V_REF
        clo, chi = self.act.command_obs_bounds()
        lo = [-d, -d, -1.0, -1.0, -1.0, -v, -v, -v] + clo
        hi = [d, d, 1.0, 1.0, 1.0, v, v, v] + chi
        if self.observe_flow:
            lo.append(-v)
            hi.append(v)
        tlo, thi = self._task_obs_bounds()
        return lo + tlo, hi + thi

    # -- task hooks: a task defines _task_obs_bounds() -> (lo, hi), _task_reset(rng, options) (target and
    # pose), _task_update(st) (after the physics moved the pose), _task_obs() -> list, _reward(st) -> dict of
    # terms, _is_terminated() -> bool and _info(st) -> dict (NavigateEnv, TransitEnv)

    # -- actions ---------------------------------------------------------------
    def decode_action(self, action):
        """(H_top_cmd, H_bottom_cmd) [λ]; ValueError for an action outside the space (``Actuators.decode``)."""
        return self.act.decode(action)[0]

    def _hair(self, H: float, H_cmd: float) -> float:
        return self.act.height_step(H, H_cmd)

    def _switch_term(self, st: dict) -> float:
        """The reward's switching term, −w_switch · Σ_rows |Δcmd| / H_max, or in
        the stiffness mode −w_switch · Σ_rows |Δ ln Fm_cmd| / ln(Fm_max / Fm_min)
        (``Actuators.switch_penalty``)."""
        if self._stiff:
            return self.act.switch_penalty(self.w_switch, st["commands"], st["commands_prev"], st["Fm_commands_ln"],
                                           st["Fm_commands_ln_prev"])
        return self.act.switch_penalty(self.w_switch, st["commands"], st["commands_prev"])

    # -- physics -----------------------------------------------------------------
    def _advance(self, cmd_top: float, cmd_bot: float) -> dict:
        """One control step; returns the step record.  At surrogate fidelity
        the arithmetic below runs compiled (``kernels_2d.advance_one``, the
        same as the vector env's kernel); ``_advance_py`` is it in Python
        (the bem fidelity's path, and the reference in the tests)."""
        if self._kernel is None:
            return self._advance_py(cmd_top, cmd_bot)
        margs, prm, rec = self._kernel
        x0, y0, th0 = self.x, self.y, self.theta
        x, y, th, ht, hb, U, V, Om, E = advance_one(x0, y0, th0, self.H_top, self.H_bot, cmd_top, cmd_bot,
                                                    *margs, prm, rec)
        contacts = self._contacts(rec)
        T = self.step_beats
        return {"x0": x0, "y0": y0, "theta0": th0, "x": x, "y": y, "theta": th, "H_top": ht, "H_bottom": hb,
                "U": U, "V": V, "Omega": Om, "energy": E, "power": E / T, "contacts": contacts,
                "in_map_window": 1.0 if self.model.full else 0.0, "dt": T}

    def _contacts(self, rec) -> list:
        """The contacts of a kernel's step record ``rec`` (per substep: code, x, y, θ)."""
        contacts = []
        if rec[:, 0].any():
            t0 = self.n_steps * self.step_beats
            for j in range(self.n_substeps):
                code = int(rec[j, 0])
                for bit, wall in ((1, "top"), (2, "bottom"), (4, "left"), (8, "right")):
                    if code & bit:
                        contacts.append({"wall": wall, "t": t0 + (j + 1) * self.dt, "x": float(rec[j, 1]),
                                         "y": float(rec[j, 2]), "theta": float(rec[j, 3])})
        return contacts

    def _advance_stiff(self, S_cmd: tuple) -> dict:
        """One control step of the stiffness mode: compiled
        (``kernels_2d.advance_one_stiff``) where the model allows it, else
        ``_advance_py`` (the reference, the same arithmetic in Python)."""
        if self._stiff_kernel is None:
            return self._advance_py(self.H_top, self.H_bot, S_cmd)
        margs, prm, sdec, smean, sargs, rec = self._stiff_kernel
        x0, y0, th0 = self.x, self.y, self.theta
        x, y, th, St, Sb, mt, mb, U, V, Om, E = advance_one_stiff(x0, y0, th0, self.S_top, self.S_bot, S_cmd[0],
                                                                  S_cmd[1], *margs, prm, sdec, smean, *sargs, rec)
        self.model.phi = (mt, mb)  # the quasi-static hairs: at the last substep's mean material
        T = self.step_beats
        return {"x0": x0, "y0": y0, "theta0": th0, "x": x, "y": y, "theta": th, "H_top": self.H_top,
                "H_bottom": self.H_bot, "U": U, "V": V, "Omega": Om, "energy": E, "power": E / T,
                "contacts": self._contacts(rec), "in_map_window": 1.0 if self.model.full else 0.0, "dt": T,
                "S_top": St, "S_bottom": Sb}

    def _advance_py(self, cmd_top: float, cmd_bot: float, S_cmd: tuple | None = None) -> dict:
        """``_advance`` in Python, on the model's ``substep`` (``models.SwimmerModel``).
        ``S_cmd``: the rows' commanded ln Fm (action_mode "stiffness"): each
        row's material follows its command as a first-order lag of
        ``stiffness_time`` and the model is read at the substep's mean
        material (the heights stay at H_fixed)."""
        x, y, th = self.x, self.y, self.theta
        x0, y0, th0 = x, y, th
        ht, hb = self.H_top, self.H_bot
        stiff = S_cmd is not None
        if stiff:
            st_, sb_ = self.S_top, self.S_bot
            ct_, cb_ = S_cmd
            S_decay, S_mean = self._S_decay, self._S_mean
        dt = self.dt
        t0 = self.n_steps * self.step_beats
        sub, in_win = self.model.substep, self.model.in_window
        keys = [phase_key(t0 + j * dt, dt) for j in range(self.n_substeps)]
        begin = getattr(self.model, "begin_step", None)
        if begin is not None:  # a model that holds the pose over the control step (fsi_pose_model)
            begin((y, th))
        flow = self.flow
        halfW, r, hl = 0.5 * self.W, self.r_contact, 0.5 * self.body_length
        E = 0.0
        sU = sV = sW = 0.0
        contacts = None
        in_window = 0
        for j in range(self.n_substeps):
            if stiff:  # the materials' lags; the heights are fixed
                ht1, hb1 = ht, hb
                U, V, Om, P = sub((ht, hb), (ct_ + (st_ - ct_) * S_mean, cb_ + (sb_ - cb_) * S_mean), (y, th),
                                  keys[j], dt)
                st_, sb_ = ct_ + (st_ - ct_) * S_decay, cb_ + (sb_ - cb_) * S_decay
            else:
                ht1, hb1 = self._hair(ht, cmd_top), self._hair(hb, cmd_bot)
                U, V, Om, P = sub((0.5 * (ht + ht1), 0.5 * (hb + hb1)), None, (y, th), keys[j], dt)
            win = in_win(y, th)
            ht, hb = ht1, hb1
            in_window += win
            sU += U
            sV += V
            sW += Om
            E += P * dt
            if flow is not None:
                uf, _, wf = flow.rate(y, th)
            else:
                uf = wf = 0.0
            a = (Om + wf) * dt  # [rad] turn over the substep
            if abs(a) > 1e-9:  # exact arc of constant body-frame velocities
                sa, ca = math.sin(a), math.cos(a)
                k = (Om + wf)
                bx, by = (U * sa - V * (1.0 - ca)) / k, (U * (1.0 - ca) + V * sa) / k
            else:
                bx, by = (U - 0.5 * V * a) * dt, (V + 0.5 * U * a) * dt
            c, s = math.cos(th), math.sin(th)
            x += c * bx - s * by + uf * dt
            y += s * bx + c * by
            th += a
            # hard contact: slide along the wall
            ca_, sa_ = abs(math.cos(th)), abs(math.sin(th))
            ey = hl * sa_ + r * ca_
            ex = hl * ca_ + r * sa_
            lim = halfW - ey
            wall = None
            if y > lim:
                y, wall = lim, "top"
            elif y < -lim:
                y, wall = -lim, "bottom"
            if wall is not None:
                contacts = contacts or []
                contacts.append({"wall": wall, "t": t0 + (j + 1) * dt, "x": x, "y": y, "theta": th})
            if x < ex:
                x = ex
                contacts = contacts or []
                contacts.append({"wall": "left", "t": t0 + (j + 1) * dt, "x": x, "y": y, "theta": th})
            elif x > self.length - ex:
                x = self.length - ex
                contacts = contacts or []
                contacts.append({"wall": "right", "t": t0 + (j + 1) * dt, "x": x, "y": y, "theta": th})
        n = self.n_substeps
        th = math.remainder(th, 2.0 * math.pi)
        T = self.step_beats
        st = {"x0": x0, "y0": y0, "theta0": th0, "x": x, "y": y, "theta": th, "H_top": ht, "H_bottom": hb,
              "U": sU / n, "V": sV / n, "Omega": sW / n, "energy": E, "power": E / T, "contacts": contacts or [],
              "in_map_window": in_window / n, "dt": T}
        if stiff:
            st["S_top"], st["S_bottom"] = st_, sb_
        return st

    # -- gymnasium API -----------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.n_steps = 0
        self.v_last = (0.0, 0.0, 0.0)
        self.H_top = self.H_bot = self.cmd_top = self.cmd_bot = 0.0
        if self._stiff:  # both rows at the fixed height, of the stiffest material (level 0), settled
            self.H_top = self.H_bot = self.cmd_top = self.cmd_bot = self.act.H0
            self.S_top = self.S_bot = self.Scmd_top = self.Scmd_bot = self.act.S0
        opts = dict(options or {})
        self._task_reset(self.np_random, opts)
        if "start_pose" in opts and opts["start_pose"] is not None:
            self.x, self.y, self.theta = self.check_pose(opts["start_pose"], "options['start_pose']")
        elif self.start_pose is not None:
            self.x, self.y, self.theta = self.start_pose
        self.trail.clear()
        self.trail.append((self.x, self.y))
        if self._stiff:
            self.model.start((self.H_top, self.H_bot), (self.S_top, self.S_bot), (self.y, self.theta))
        self._task_after_reset()
        self._last = None
        if self.render_mode == "human":
            self.render()
        return self._obs(), self._reset_info()

    def _task_after_reset(self) -> None:
        """Hook run after the start pose is final (task state that depends on it)."""

    def draw_pose(self, rng, x_range=None, y_frac: float = 1.0, theta=None, gap: float = 0.02):
        """A random pose clear of the walls: θ uniform in (−π, π] (or
        ``theta``), y uniform over ``y_frac`` of the band the body fits in at
        that θ (``gap`` λ off the walls), x uniform in ``x_range``."""
        th = float(rng.uniform(-math.pi, math.pi)) if theta is None else float(theta)
        ex, ey = self.extents(th)
        ymax = max(0.0, (0.5 * self.W - ey - gap) * y_frac)
        lo, hi = x_range if x_range is not None else (ex + gap, self.length - ex - gap)
        lo, hi = max(lo, ex + gap), min(hi, self.length - ex - gap)
        return float(rng.uniform(lo, hi)), float(rng.uniform(-ymax, ymax)), th

    def _reset_info(self) -> dict:
        info = {"pose": (self.x, self.y, self.theta), "target": self.target, "fidelity": self.fidelity}
        if self._stiff:
            info.update(self._stiff_info())
        return info

    def _stiff_info(self) -> dict:
        """The stiffness mode's info: the rows' material Fm (upper, lower) and
        their commands, the model and its hidden hair state."""
        return {"Fm": (math.exp(self.S_top), math.exp(self.S_bot)),
                "Fm_cmd": (math.exp(self.Scmd_top), math.exp(self.Scmd_bot)), "model": "channel_stiffness",
                "hidden": self.model.hidden()}

    def _state(self) -> dict:
        d = {"kwargs": dict(self._ezpickle_kwargs), "pose": (self.x, self.y, self.theta),
             "rows": (self.H_top, self.H_bot), "commands": (self.cmd_top, self.cmd_bot),
             "t": self.n_steps * self.step_beats, "n_steps": self.n_steps, "target": self.target}
        if self._stiff:
            d.update({"lnFm": (self.S_top, self.S_bot), "lnFm_cmd": (self.Scmd_top, self.Scmd_bot),
                      "hidden": self.model.get_hidden()})
        return d

    def step(self, action):
        """One control step.  Height mode: the rows' height commands; stiffness
        mode: their rigidity commands (ln Fm per row), the materials' lags and
        the model's hidden hair state, restored if the step fails."""
        stiff = self._stiff
        if stiff:
            (cmd_top, cmd_bot), S_cmd = self.act.decode(action)
            new = {"lnFm_cmd_new": S_cmd}
            hid = self.model.get_hidden()
        else:
            cmd_top, cmd_bot = self.act.decode(action)[0]
            new = {"commands_new": (cmd_top, cmd_bot)}
        try:
            st = self._advance_stiff(S_cmd) if stiff else self._advance(cmd_top, cmd_bot)
        except SOLVER_FAILURES as exc:
            if stiff:
                self.model.set_hidden(hid)  # the env stays at the start of the failed step
            raise EnvSolverError(f"{self.fidelity} model failed in step {self.n_steps}: {exc!r}",
                                 {**self._state(), **new, "error": repr(exc)}) from exc
        if not (math.isfinite(st["x"]) and math.isfinite(st["y"]) and math.isfinite(st["energy"])) or \
                max(abs(st["U"]), abs(st["V"]), abs(st["Omega"]) * self.body_length) > V_OBS_MAX:
            if stiff:
                self.model.set_hidden(hid)
            raise EnvSolverError(f"{self.fidelity} gave an unphysical step (U, V, Omega = {st['U']!r}, {st['V']!r}, "
                                 f"{st['Omega']!r})", {**self._state(), **new})
        st["commands_prev"] = (self.cmd_top, self.cmd_bot)
        st["commands"] = (cmd_top, cmd_bot)
        self.x, self.y, self.theta = st["x"], st["y"], st["theta"]
        if stiff:
            st["Fm_commands_ln_prev"] = (self.Scmd_top, self.Scmd_bot)
            st["Fm_commands_ln"] = S_cmd
            self.S_top, self.S_bot = st["S_top"], st["S_bottom"]
            self.Scmd_top, self.Scmd_bot = S_cmd
        else:
            self.H_top, self.H_bot = st["H_top"], st["H_bottom"]
            self.cmd_top, self.cmd_bot = cmd_top, cmd_bot
        self.v_last = (st["U"], st["V"], st["Omega"])
        self.n_steps += 1
        self.trail.append((self.x, self.y))
        self._task_update(st)
        return self._finish_step(st, {
            "pose": (self.x, self.y, self.theta), "target": self.target, "t": self.n_steps * self.step_beats,
            "U": st["U"], "V": st["V"], "Omega": st["Omega"], "power": st["power"], "energy": st["energy"],
            "rows": (self.H_top, self.H_bot), "commands": (cmd_top, cmd_bot), **(self._stiff_info() if stiff else {}),
            "wall_contact": bool(st["contacts"]), "contacts": st["contacts"], "in_map_window": st["in_map_window"],
            "fidelity": self.fidelity})

    def _obs(self) -> np.ndarray:
        c, s = math.cos(self.theta), math.sin(self.theta)
        dx, dy = self.target[0] - self.x, self.target[1] - self.y
        U, V, Om = self.v_last
        if self._stiff:  # the rows' material ln Fm and its commands, normalised on the command range
            cmd = self._cmd_obs(None, None, (self.S_top, self.S_bot), (self.Scmd_top, self.Scmd_bot))
        else:
            cmd = self._cmd_obs((self.H_top, self.H_bot), (self.cmd_top, self.cmd_bot))
        o = [(c * dx + s * dy) / D_REF_2D, (-s * dx + c * dy) / D_REF_2D, c, s, 2.0 * self.y / self.W,
             U / V_REF, V / V_REF, Om / OMEGA_REF] + cmd
        if self.observe_flow:
            o.append((float(self.flow.u(self.y)) if self.flow is not None else 0.0) / V_REF)
        o += self._task_obs()
        # in the space by construction: the target and the centre lie in the channel, |y| <= W/2 - r_c, the
        # rows in [0, H_max], the velocities checked in step
        return np.array(o, dtype=np.float32)

    # -- rendering -----------------------------------------------------------------
    def _make_renderer(self):
        from .render2d import PoseRenderer

        return PoseRenderer(self)


__all__ = ["SwimmerPoseEnv", "FIDELITIES_2D", "STIFFNESS_FIDELITIES_2D", "D_REF_2D", "OMEGA_REF"]
