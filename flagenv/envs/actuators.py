"""The actuator layer of every flagenv task: what an action commands, and how
the hairs' actuators follow the command.

An ``Actuators`` object is built once per env from its arguments and answers:

* the action space and the decoding of an action into commands
  (``decode``, batched ``decode_batch``), refusing an action outside the
  space with a ValueError;
* the level tables of the discrete actions (``H_levels`` [λ], ``S_levels``,
  S = ln Fm_ref);
* the actuators' own dynamics over one solver step of ``dt`` [T]: the
  height H [λ] follows its command as a first-order lag, H ← H_cmd + (H −
  H_cmd) exp(−dt / switch_time), or rate-limited at H_max / switch_time per
  beat (``height_step``); the material's rigidity S follows its command as a
  first-order lag of time constant ``stiffness_time`` (``stiffness_step``,
  with the lag's exact mean over the step);
* the fixed-material rule of the stiffness modes, Fm = Fm_ref (H / H_ref)³
  (the bending stiffness EI is the material's; ``lnFm``);
* the command bookkeeping: the switching cost of the reward
  (``switch_penalty``), the commanded quantities in the observation
  (``command_obs`` and its bounds) and the state at reset (``H0``, ``S0``).

**Modes and rows.**  ``mode`` is what the agent commands: ``"height"``
(the hairs' height), ``"stiffness"`` (the material's rigidity at the fixed
height ``H_fixed``) or ``"both"``.  ``rows=1`` ties the two rows of
mastigonemes to one command (the 1-D tasks: the swimmer on the channel's
axis with equal rows); ``rows=2`` commands each row apart (the 2-D tasks:
upper row first, then the lower).  The action's components are the
commanded heights (one per row), then the commanded rigidities (one per
row); a discrete action is one level index per component (``Discrete`` for
one component, ``MultiDiscrete`` for several), a continuous one a value in
[−1, 1] per component, mapped linearly onto the command's range (the
height's [H_lo, H_max], ln Fm over ``Fm_range``).

Commands come as ``(H_cmd, S_cmd)``: floats for ``rows=1``, (upper, lower)
tuples for ``rows=2``; ``S_cmd`` is None in height mode.
"""
from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from .core import check_choice

ACTION_MODES = ("height", "stiffness", "both")
ACTION_TYPES = ("discrete", "continuous")
SWITCH_MODELS = ("lag", "rate")


def _one_index(action, sp) -> int:
    """The level index of an action of the Discrete space ``sp``: an integer,
    or an integer array of shape () or (1,); ValueError otherwise."""
    if isinstance(action, np.ndarray):
        if action.shape not in ((), (1,)) or action.dtype.kind not in "iu":
            raise ValueError(f"action {action!r} is not in {sp}: expected one integer")
        action = action.reshape(-1)[0]
    if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
        raise ValueError(f"action {action!r} is not in {sp}: expected an integer")
    a = int(action)
    if not 0 <= a < sp.n:
        raise ValueError(f"action {a} is not in {sp} (levels 0..{sp.n - 1})")
    return a


def _two_indices(action, sp, n0: int, n1: int) -> tuple:
    """The two level indices of an action of the MultiDiscrete([n0, n1])
    space ``sp``: an integer array of shape (2,); ValueError otherwise."""
    a = np.asarray(action)
    if a.shape != (2,) or a.dtype.kind not in "iu":
        raise ValueError(f"action {action!r} is not in {sp}: expected 2 integers")
    i, j = int(a[0]), int(a[1])
    if not (0 <= i < n0 and 0 <= j < n1):
        raise ValueError(f"action {action!r} is not in {sp}")
    return i, j


def _two_fractions(action, sp) -> tuple:
    """The two components of an action of the Box(-1, 1, (2,)) space ``sp``
    mapped onto [0, 1]; ValueError for another shape or a value outside
    [-1, 1] (NaN included)."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (2,):
        raise ValueError(f"action {action!r} is not in {sp}: expected shape (2,)")
    if not (np.all(a >= -1.0) and np.all(a <= 1.0)):  # also rejects NaN
        raise ValueError(f"action {action!r} is not in {sp}: values must lie in [-1, 1]")
    return 0.5 * (float(a[0]) + 1.0), 0.5 * (float(a[1]) + 1.0)


class Actuators:
    """The commands and the actuators of one env (module docstring).

    ``H_max`` [λ]: the tallest commanded height; ``H_min`` [λ]: the lowest
    ("both"; 0 in height mode); ``H_fixed`` [λ]: the height of "stiffness";
    ``H_ref`` [λ]: the height at which Fm_ref is the hairs' Fm;
    ``Fm_range``: (Fm_min, Fm_max) of the rigidity command (log scale);
    ``dt`` [T]: the solver step; ``switch_time``, ``stiffness_time`` [T]."""

    def __init__(self, *, mode: str, action_type: str, rows: int, n_levels: int, H_max: float, dt: float,
                 switch_time: float, switch_model: str, H_min: float = 0.0, H_fixed: float | None = None,
                 H_ref: float | None = None, Fm_range: tuple | None = None, n_stiffness_levels: int | None = None,
                 stiffness_time: float = 1.0):
        self._init_kwargs = dict(mode=mode, action_type=action_type, rows=rows, n_levels=n_levels, H_max=H_max, dt=dt,
                                 switch_time=switch_time, switch_model=switch_model, H_min=H_min, H_fixed=H_fixed,
                                 H_ref=H_ref, Fm_range=Fm_range, n_stiffness_levels=n_stiffness_levels,
                                 stiffness_time=stiffness_time)
        check_choice("action_mode", mode, ACTION_MODES)
        check_choice("action_type", action_type, ACTION_TYPES)
        check_choice("switch_model", switch_model, SWITCH_MODELS)
        if rows not in (1, 2):
            raise ValueError(f"rows={rows!r}: 1 (tied rows) or 2 (per row)")
        self.mode, self.action_type, self.rows = mode, action_type, int(rows)
        self.discrete = action_type == "discrete"
        self.commands_height = mode in ("height", "both")
        self.commands_stiffness = mode in ("stiffness", "both")
        self.n_levels = int(n_levels)
        self.H_max = float(H_max)
        self.H_lo = float(H_min) if mode == "both" else 0.0  # [λ] the height command's low end
        self.H_min = float(H_min)
        self.H_span = self.H_max - self.H_lo  # [λ]
        self.H_fixed = None if H_fixed is None else float(H_fixed)
        self.H_ref = None if H_ref is None else float(H_ref)
        self.dt = float(dt)
        self.switch_time, self.switch_model = float(switch_time), switch_model
        self.lag = switch_model == "lag"
        self.lag_decay = math.exp(-self.dt / self.switch_time)
        self.rate_dH = self.H_max * self.dt / self.switch_time  # [λ] per solver step (rate limit)
        n = self.n_levels
        self.H_levels = [self.H_lo + (self.H_max - self.H_lo) * i / (n - 1) for i in range(n)]
        n_comp = self.rows * (self.commands_height + self.commands_stiffness)
        if self.commands_stiffness:
            F_lo, F_hi = Fm_range
            self.S_lo, self.S_hi = math.log(F_lo), math.log(F_hi)  # ln Fm command range (at H_ref)
            self.S_span = self.S_hi - self.S_lo
            self.n_stiffness_levels = ns = int(n_stiffness_levels)
            self.S_levels = [self.S_lo + self.S_span * i / (ns - 1) for i in range(ns)]
            self.stiffness_time = float(stiffness_time)
            self.S_decay = math.exp(-self.dt / self.stiffness_time)
            # the mean of the material's lag over a step, S_cmd + (S - S_cmd) * S_mean (exact for the lag)
            self.S_mean = self.stiffness_time * (1.0 - self.S_decay) / self.dt
        nvec = ([n] * self.rows if self.commands_height else []) + \
            ([self.n_stiffness_levels] * self.rows if self.commands_stiffness else [])
        self.nvec = nvec
        self.n_components = n_comp
        if self.discrete:
            self.action_space = spaces.Discrete(nvec[0]) if n_comp == 1 else spaces.MultiDiscrete(nvec)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(n_comp,), dtype=np.float32)
        # the state at reset: level 0 of every command (the lowest height, the stiffest material)
        self.H0 = self.H_fixed if mode == "stiffness" else self.H_lo
        self.S0 = self.S_lo if self.commands_stiffness else None
        # the envs' hot paths: ``decode``, ``command_obs`` and ``switch_penalty`` specialised to this
        # configuration (the same arithmetic as the general methods, which tests/envs/test_actuators.py
        # holds them to)
        self.decode = self._fast_decode()
        self.command_obs = self._fast_command_obs()
        self.switch_penalty = self._fast_switch_penalty()

    def __reduce__(self):  # the specialised hot paths are closures: pickle the arguments
        return _rebuild, (self._init_kwargs,)

    # -- actions -------------------------------------------------------------------
    def _components(self, action) -> list:
        """The action's components as level indices (discrete) or floats in
        [−1, 1] (continuous); ValueError for an action outside the space."""
        sp = self.action_space
        if self.discrete:
            if self.n_components == 1:
                return [_one_index(action, sp)]
            a = np.asarray(action)
            k = self.n_components
            if a.shape != (k,) or a.dtype.kind not in "iu":
                raise ValueError(f"action {action!r} is not in {sp}: expected {k} integers")
            idx = [int(v) for v in a]
            if not all(0 <= i < m for i, m in zip(idx, self.nvec)):
                raise ValueError(f"action {action!r} is not in {sp} (levels 0..{np.asarray(self.nvec) - 1})")
            return idx
        a = np.asarray(action, dtype=np.float64)
        k = self.n_components
        if a.shape != (k,) and not (k == 1 and a.shape == ()):
            raise ValueError(f"action {action!r} is not in {sp}: expected shape ({k},)")
        vals = [float(v) for v in a.reshape(-1)]
        if not all(-1.0 <= v <= 1.0 for v in vals):  # also rejects NaN
            raise ValueError(f"action {action!r} is not in {sp}: values must lie in [-1, 1]")
        return vals

    def decode(self, action):
        """(H_cmd, S_cmd) for ``action`` (module docstring); the general form
        (an instance's ``decode`` is ``_fast_decode``'s specialisation)."""
        comp = self._components(action)
        r = self.rows
        if self.commands_height:
            hc = comp[:r]
            if self.discrete:
                H = [self.H_levels[i] for i in hc]
            else:
                H = [self.H_lo + 0.5 * (v + 1.0) * self.H_span for v in hc]
            comp = comp[r:]
        else:
            H = [self.H_fixed] * r
        S = None
        if self.commands_stiffness:
            S = [self.S_levels[i] for i in comp] if self.discrete else \
                [self.S_lo + 0.5 * (v + 1.0) * self.S_span for v in comp]
        if r == 1:
            return H[0], (None if S is None else S[0])
        return tuple(H), (None if S is None else tuple(S))

    def decode_batch(self, actions, n: int):
        """``decode`` for ``n`` envs at once (``rows=1``): arrays (H_cmd, S_cmd
        or None); ValueError before any state changes."""
        if self.rows != 1:
            raise NotImplementedError("decode_batch decodes tied rows (rows=1); the 2-D vector env decodes "
                                      "in its kernel (kernels_2d.decode_discrete / decode_continuous)")
        a = np.asarray(actions)
        k = self.n_components
        sp = self.action_space
        if self.discrete:
            shape = (n,) if k == 1 else (n, k)
            if a.shape != shape or a.dtype.kind not in "iu":
                raise ValueError(f"actions must be an integer array of shape {shape}, got {a.dtype} {a.shape}")
            hi = sp.n if k == 1 else np.asarray(sp.nvec)
            if np.any(a < 0) or np.any(a >= hi):
                raise ValueError(f"actions outside {sp}: {a[(a < 0) | (a >= hi)]}")
            cols = [a] if k == 1 else [a[:, i] for i in range(k)]
        else:
            a = np.asarray(a, dtype=np.float64)
            if a.shape != (n, k):
                raise ValueError(f"actions must have shape ({n}, {k}), got {a.shape}")
            if not np.all((a >= -1.0) & (a <= 1.0)):
                raise ValueError(f"actions outside {sp} (values must lie in [-1, 1])")
            cols = [a[:, i] for i in range(k)]
        if self.commands_height:
            c = cols.pop(0)
            H = np.asarray(self.H_levels)[c] if self.discrete else self.H_lo + 0.5 * (c + 1.0) * self.H_span
        else:
            H = np.full(n, self.H_fixed)
        S = None
        if self.commands_stiffness:
            c = cols.pop(0)
            S = np.asarray(self.S_levels)[c] if self.discrete else self.S_lo + 0.5 * (c + 1.0) * self.S_span
        return H, S

    # -- the actuators' dynamics over one solver step ----------------------------------------
    def height_step(self, H: float, H_cmd: float) -> float:
        """The height [λ] after one solver step toward ``H_cmd``."""
        if self.lag:
            return H_cmd + (H - H_cmd) * self.lag_decay
        d = H_cmd - H
        r = self.rate_dH
        return H_cmd if abs(d) <= r else H + math.copysign(r, d)

    def height_step_batch(self, H: np.ndarray, H_cmd: np.ndarray) -> np.ndarray:
        """``height_step`` over arrays."""
        if self.lag:
            return H_cmd + (H - H_cmd) * self.lag_decay
        d = H_cmd - H
        r = self.rate_dH
        return np.where(np.abs(d) <= r, H_cmd, H + np.copysign(r, d))

    def lnFm(self, H: float, S: float) -> float:
        """ln of the material's Fm at height H [λ] (S = ln Fm_ref): S in
        "stiffness" (the command is the Fm at the fixed height), else
        S + 3 ln(H / H_ref), −inf for no hairs."""
        if self.mode == "stiffness":
            return S
        return S + 3.0 * math.log(H / self.H_ref) if H > 0 else -math.inf

    def Fm_material(self, H, S):
        """The material's Fm at height H [λ]: Fm_ref (H / H_ref)³, Fm_ref = e^S (scalars or arrays)."""
        return (math.exp(S) if isinstance(S, float) else np.exp(S)) * (H / self.H_ref) ** 3

    # -- bookkeeping -----------------------------------------------------------------
    def switch_cost(self, H_cmd, H_prev, S_cmd=None, S_prev=None) -> float:
        """The switching term's |Δ command| before its weight, tied rows:
        |ΔH_cmd| / (H_max − H_lo) for a commanded height, plus |ΔS_cmd| / the
        ln Fm range for a commanded rigidity."""
        if not self.commands_stiffness:
            return abs(H_cmd - H_prev) / self.H_span
        cost = abs(S_cmd - S_prev) / self.S_span
        if self.commands_height:
            cost += abs(H_cmd - H_prev) / self.H_span
        return cost

    def switch_penalty(self, w: float, H_cmd, H_prev, S_cmd=None, S_prev=None) -> float:  # _fast_switch_penalty
        """The reward's switching term, −w × the change of the commands:
        tied rows −w · ``switch_cost``; per row −w · Σ_rows |ΔH_cmd| / H_max
        (the sum over the rows before the division, as the 2-D tasks have
        always summed it) for commanded heights, −w · Σ_rows |ΔS_cmd| / (ln
        Fm range) for commanded rigidities (the sum of both in "both")."""
        if self.rows == 1:
            return -w * self.switch_cost(H_cmd, H_prev, S_cmd, S_prev)
        cost = 0.0
        if self.commands_stiffness:  # per row: Σ_rows |ΔS_cmd| / the ln Fm range, as the heights'
            cost = (abs(S_cmd[0] - S_prev[0]) + abs(S_cmd[1] - S_prev[1])) / self.S_span
            if not self.commands_height:
                return -w * cost
        return -w * ((abs(H_cmd[0] - H_prev[0]) + abs(H_cmd[1] - H_prev[1])) / self.H_span + cost)

    def command_obs(self, H, H_cmd, S=None, S_cmd=None) -> list:  # specialised per instance: _fast_command_obs
        """The commanded quantities in the observation, each on [0, 1] over
        its range: the actual heights (per row), their commands, then the
        actual rigidities and their commands (those that are commanded)."""
        o = []
        if self.commands_height:
            lo, sp = self.H_lo, self.H_span
            if self.rows == 1:
                o += [(H - lo) / sp, (H_cmd - lo) / sp]
            else:
                o += [(H[0] - lo) / sp, (H[1] - lo) / sp, (H_cmd[0] - lo) / sp, (H_cmd[1] - lo) / sp]
        if self.commands_stiffness:
            lo, sp = self.S_lo, self.S_span
            if self.rows == 1:
                o += [(S - lo) / sp, (S_cmd - lo) / sp]
            else:
                o += [(S[0] - lo) / sp, (S[1] - lo) / sp, (S_cmd[0] - lo) / sp, (S_cmd[1] - lo) / sp]
        return o

    # -- the specialisations ---------------------------------------------------------------
    def _fast_decode(self):
        sp, mode = self.action_space, self.mode
        H_levels, H_lo, H_span, H_fixed = self.H_levels, self.H_lo, self.H_span, self.H_fixed
        S_levels = getattr(self, "S_levels", None)
        S_lo, S_span = getattr(self, "S_lo", None), getattr(self, "S_span", None)
        if self.rows == 1 and self.n_components == 1:
            height = mode == "height"
            if self.discrete:
                def decode(action):
                    a = _one_index(action, sp)
                    return (H_levels[a], None) if height else (H_fixed, S_levels[a])
                return decode

            def decode(action):
                a = np.asarray(action, dtype=np.float64)
                if a.shape not in ((1,), ()):
                    raise ValueError(f"action {action!r} is not in {sp}: expected shape (1,)")
                v = float(a.reshape(-1)[0])
                if not (-1.0 <= v <= 1.0):  # also rejects NaN
                    raise ValueError(f"action {action!r} is not in {sp}: values must lie in [-1, 1]")
                return (H_lo + 0.5 * (v + 1.0) * H_span, None) if height else (H_fixed, S_lo + 0.5 * (v + 1.0) * S_span)
            return decode
        if self.rows == 2 and mode == "stiffness":
            n0, n1 = self.nvec
            H2 = (H_fixed, H_fixed)
            if self.discrete:
                def decode(action):
                    i, j = _two_indices(action, sp, n0, n1)
                    return H2, (S_levels[i], S_levels[j])
                return decode

            def decode(action):
                f0, f1 = _two_fractions(action, sp)
                return H2, (S_lo + f0 * S_span, S_lo + f1 * S_span)
            return decode
        if (self.rows == 2 and mode == "height") or (self.rows == 1 and mode == "both"):
            per_row = self.rows == 2  # (H_top, H_bottom) or (H, S)
            n0, n1 = self.nvec
            if self.discrete:
                L1 = H_levels if per_row else S_levels

                def decode(action):
                    i, j = _two_indices(action, sp, n0, n1)
                    return ((H_levels[i], L1[j]), None) if per_row else (H_levels[i], L1[j])
                return decode

            def decode(action):
                f0, f1 = _two_fractions(action, sp)
                h = H_lo + f0 * H_span
                if per_row:
                    return (h, H_lo + f1 * H_span), None
                return h, S_lo + f1 * S_span
            return decode
        return self.decode  # the general form

    def _fast_command_obs(self):
        Hl, Hs = self.H_lo, self.H_span
        Sl, Ss = getattr(self, "S_lo", None), getattr(self, "S_span", None)
        # height mode: H_lo = 0, and x - 0.0 is x to the bit, so the subtraction is left out
        if self.rows == 1:
            if self.mode == "height":
                return lambda H, H_cmd, S=None, S_cmd=None: [H / Hs, H_cmd / Hs]
            if self.mode == "stiffness":
                return lambda H, H_cmd, S, S_cmd: [(S - Sl) / Ss, (S_cmd - Sl) / Ss]
            return lambda H, H_cmd, S, S_cmd: [(H - Hl) / Hs, (H_cmd - Hl) / Hs, (S - Sl) / Ss, (S_cmd - Sl) / Ss]
        if self.mode == "height":
            return lambda H, H_cmd, S=None, S_cmd=None: [H[0] / Hs, H[1] / Hs, H_cmd[0] / Hs, H_cmd[1] / Hs]
        if self.mode == "stiffness":
            return lambda H, H_cmd, S, S_cmd: [(S[0] - Sl) / Ss, (S[1] - Sl) / Ss, (S_cmd[0] - Sl) / Ss,
                                               (S_cmd[1] - Sl) / Ss]
        return self.command_obs

    def _fast_switch_penalty(self):
        Hs, Ss = self.H_span, getattr(self, "S_span", None)
        if self.rows == 1:
            if self.mode == "height":
                return lambda w, H, Hp, S=None, Sp=None: -w * (abs(H - Hp) / Hs)
            if self.mode == "stiffness":
                return lambda w, H, Hp, S, Sp: -w * (abs(S - Sp) / Ss)
            return lambda w, H, Hp, S, Sp: -w * (abs(S - Sp) / Ss + abs(H - Hp) / Hs)
        if self.mode == "height":
            return lambda w, H, Hp, S=None, Sp=None: -w * (abs(H[0] - Hp[0]) + abs(H[1] - Hp[1])) / Hs
        if self.mode == "stiffness":
            return lambda w, H, Hp, S, Sp: -w * ((abs(S[0] - Sp[0]) + abs(S[1] - Sp[1])) / Ss)
        return self.switch_penalty

    def command_obs_bounds(self):
        """(lo, hi) of ``command_obs``."""
        n = 2 * self.n_components
        return [0.0] * n, [1.0] * n


def _rebuild(kwargs: dict) -> Actuators:
    return Actuators(**kwargs)


__all__ = ["Actuators", "ACTION_MODES", "ACTION_TYPES", "SWITCH_MODELS"]
