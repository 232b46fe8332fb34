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
* ``PivotSteerer`` -- the strong heuristic, from the observation only
  (``PivotSteerer`` below): aim at a point (Navigate: the target; Transit:
  a point on the channel's axis ``lookahead`` ahead), pivot in place when
  the bearing is large by alternating the two one-row gaits of one row,
  (0, 2) ↔ (0, 1) or (2, 0) ↔ (1, 0) (mean U ≈ 0: +0.0098 and −0.0104 λ/T;
  Ω ≈ ±0.012 rad/T), then steer gently with mixed levels (1, 2) / (2, 1)
  (U ≈ 0.020 λ/T, Ω ≈ ±0.011 rad/T), straight with both rows tall; inside
  Navigate's disc it holds with both rows at half height (U ≈ 0.0024 λ/T).
* ``LaneSteerer`` -- Transit only: the pivot steerer aimed at a lane
  y = ±``frac``·W/2 on the start's side instead of the axis (against a
  counter-flow, the Poiseuille flow u_c (1 − (2y/W)²) is slower there:
  at frac = 0.7 about half the axis's).
* ``StiffnessSteerer`` -- the 2-D tasks in ``action_mode="stiffness"``
  (rows of rigidity Fm at the fixed height 1/8, five levels 0.01 … 10):
  soften the row on the side *away* from the turn.  In the channel
  stiffness model a softer row swims as a lower rigid row, so a soft lower
  row turns the swimmer clockwise and a soft upper row counter-clockwise
  (on the axis, θ = 0: upper Fm = 0.01, lower 1.78: U ≈ 0.0155 λ/T,
  Ω ≈ −0.0147 rad/T; rows swapped, Ω ≈ +0.0147 rad/T; the softest level
  10 turns a little less, Ω ≈ ∓0.0140).  Large bearings: the strong turn
  (levels (3, 0) / (0, 3)); small ones: a gentle turn (Fm 0.32 on one row,
  Ω ≈ ±0.0063 rad/T); aligned: both rows stiff (U ≈ 0.035 λ/T).  Inside
  Navigate's disc it holds by alternating equal rows at Fm 0.32 (U ≈
  +0.016 λ/T) and 1.78 (U ≈ −0.0064 λ/T), one step in three on the first.
  The smallest turning circle is ≈ 1 λ across, so a target inside it is
  reached by circling.
* ``StiffnessPivotSteerer`` -- Navigate in ``action_mode="stiffness"``,
  the stiffness steerer with three changes: large bearings (> 0.8 rad)
  with the target nearer than 1.5 λ pivot on the pair (0.32, 1.78) (U ≈
  0.0052 λ/T, Ω ≈ ∓0.0084 rad/T, a circle ≈ 0.6 λ in radius instead of
  ≈ 1 λ); smaller bearings take the (stiff, j) pair whose Ω is nearest
  0.045·β rad/T; a wall guard on the body's rectangle (clearance below
  0.08 λ and a turn that would swing the body into the wall: go straight
  when heading away from it, else turn the nose off it); inside the disc
  it brakes toward the target with equal rows (0.32: U ≈ +0.016, 1.78:
  U ≈ −0.0064 λ/T).  Tuned on seeds 0–49.
* ``RandomPolicy`` -- ``agents.baselines.RandomPolicy`` (uniform samples of
  the action space, seeded per episode).
"""
from __future__ import annotations

import math

import numpy as np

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


class PivotSteerer:
    """Aim, pivot in place, steer gently (the module docstring); observation
    only: obs[0:2] the aim's body-frame offset [λ], obs[2:4] cos θ, sin θ,
    obs[4] y/(W/2), obs[-1] Navigate's hold fraction.  Levels are indices of
    the env's 3 levels (0, H_max/2, H_max).

    ``pivot`` [rad]: bearings above it pivot in place; ``fine`` [rad]: below
    it both rows tall; ``lookahead`` [λ]: Transit's aim on the axis;
    ``hold_radius`` (× tolerance): inside it Navigate holds."""

    name = "pivot"

    def __init__(self, env=None, pivot: float = 0.6, fine: float = 0.12, lookahead: float = 1.5,
                 hold_radius: float = 0.6):
        u = env.unwrapped if env is not None else None
        if u is not None and getattr(u, "n_levels", 3) != 3:
            raise ValueError("PivotSteerer uses the 3-level gaits (n_levels=3)")
        self.navigate = u is None or hasattr(u, "tolerance")
        self.tol = getattr(u, "tolerance", 0.2)  # [λ]
        self.half_w = 0.5 * getattr(u, "W", 2.0)  # [λ]
        self.pivot, self.fine, self.lookahead, self.hold_radius = pivot, fine, lookahead, hold_radius
        self.continuous = u is not None and u.action_type == "continuous"
        self._k = 0

    def reset(self, seed=None):
        self._k = 0

    def _action(self, i: int, j: int):
        if self.continuous:
            return np.array([i - 1.0, j - 1.0], dtype=np.float32)
        return np.array([i, j], dtype=np.int64)

    def aim(self, obs) -> tuple:
        """The aim's offset (along, across the body) [λ]."""
        if self.navigate:
            return float(obs[0]), float(obs[1])
        c, s = float(obs[2]), float(obs[3])
        dx, dy = self.lookahead, -float(obs[4]) * self.half_w  # [λ] lab frame: ahead on the axis
        return c * dx + s * dy, -s * dx + c * dy

    def act(self, env, obs):
        self._k += 1
        a, c = self.aim(obs)
        if self.navigate and math.hypot(a, c) < self.hold_radius * self.tol:
            return self._action(1, 1)  # hold: both rows at half height, U ≈ 0.0024 λ/T
        beta = math.atan2(c, a)  # [rad] bearing of the aim, counter-clockwise positive
        if abs(beta) > self.pivot:  # pivot in place: alternate the one-row gaits of one row
            tall = self._k % 2 == 0
            if beta > 0:  # counter-clockwise: the lower row
                return self._action(0, 2 if tall else 1)
            return self._action(2 if tall else 1, 0)
        if abs(beta) > self.fine:  # steer gently
            return self._action(1, 2) if beta > 0 else self._action(2, 1)
        return self._action(2, 2)


class LaneSteerer(PivotSteerer):
    """``PivotSteerer`` aimed at the lane y = side·``frac``·W/2, ``lookahead``
    ahead along the channel, side the sign of the start's y (Transit only;
    observation only: obs[4] = y/(W/2))."""

    def __init__(self, env=None, frac: float = 0.55, **kw):
        super().__init__(env, **kw)
        if self.navigate:
            raise ValueError("LaneSteerer steers Transit (Navigate has a target to aim at)")
        if not (isinstance(frac, (int, float)) and 0.0 <= frac < 1.0):
            raise ValueError(f"frac={frac!r} must lie in [0, 1): the lane is inside the channel")
        self.frac = float(frac)
        self.name = f"lane{self.frac:g}"
        self.side = None

    def reset(self, seed=None):
        super().reset(seed)
        self.side = None

    def aim(self, obs) -> tuple:
        y = float(obs[4])  # y / (W/2)
        if self.side is None:
            self.side = 1.0 if y >= 0.0 else -1.0
        c, s = float(obs[2]), float(obs[3])
        dx, dy = self.lookahead, (self.side * self.frac - y) * self.half_w  # [λ] lab frame
        return c * dx + s * dy, -s * dx + c * dy


class StiffnessSteerer(PivotSteerer):
    """Steer by rigidity (the module docstring), observation only: obs[0:2]
    the aim's body-frame offset [λ] (Transit: a point on the axis
    ``lookahead`` ahead, as ``PivotSteerer``), obs[-1] Navigate's hold
    fraction.  Level indices of the five rigidity levels Fm = 0.01, 0.056,
    0.32, 1.78, 10 (0 the stiffest), as (upper row, lower row).

    ``turn`` [rad]: bearings above it take the strong turn; ``fine`` [rad]:
    below it both rows stiff; ``hold_radius`` (× tolerance): inside it
    Navigate holds."""

    name = "stiffness"
    TURN_LEVEL = 3  # Fm = 1.78: the strongest turn of the five levels (the softest, 10, turns a little less)
    GENTLE_LEVEL = 2  # Fm = 0.32

    def __init__(self, env=None, turn: float = 0.6, fine: float = 0.15, lookahead: float = 1.5,
                 hold_radius: float = 0.6):
        u = env.unwrapped if env is not None else None
        if u is not None and getattr(u, "action_mode", "height") != "stiffness":
            raise ValueError("StiffnessSteerer steers action_mode='stiffness' (use PivotSteerer for heights)")
        self.n = int(getattr(u, "act").n_stiffness_levels) if u is not None else 5
        if self.n != 5:
            raise ValueError(f"StiffnessSteerer uses the five rigidity levels (n_stiffness_levels=5), not {self.n}")
        super().__init__(None, pivot=turn, fine=fine, lookahead=lookahead, hold_radius=hold_radius)
        self.navigate = u is None or hasattr(u, "tolerance")
        self.tol = getattr(u, "tolerance", 0.2)  # [λ]
        self.half_w = 0.5 * getattr(u, "W", 2.0)  # [λ]
        self.continuous = u is not None and u.action_type == "continuous"

    def _action(self, i: int, j: int):
        if self.continuous:  # level i of n on [-1, 1]: the continuous map's value at that level's ln Fm
            k = self.n - 1
            return np.array([2.0 * i / k - 1.0, 2.0 * j / k - 1.0], dtype=np.float32)
        return np.array([i, j], dtype=np.int64)

    def act(self, env, obs):
        self._k += 1
        a, c = self.aim(obs)
        if self.navigate and math.hypot(a, c) < self.hold_radius * self.tol:
            lv = self.GENTLE_LEVEL if self._k % 3 == 0 else self.TURN_LEVEL  # mean U ≈ 0.001 λ/T, Ω ≈ 0
            return self._action(lv, lv)
        beta = math.atan2(c, a)  # [rad] bearing of the aim, counter-clockwise positive
        if abs(beta) > self.pivot:  # strong turn: counter-clockwise by softening the upper row
            return self._action(self.TURN_LEVEL, 0) if beta > 0 else self._action(0, self.TURN_LEVEL)
        if abs(beta) > self.fine:
            return self._action(self.GENTLE_LEVEL, 0) if beta > 0 else self._action(0, self.GENTLE_LEVEL)
        return self._action(0, 0)


class StiffnessPivotSteerer(StiffnessSteerer):
    """Steer by rigidity with a pivot, a proportional turn, a wall guard and
    a hold that brakes (the module docstring), observation only: obs[0:2]
    the target's body-frame offset [λ], obs[2:4] cos θ, sin θ, obs[4]
    y/(W/2).  Level indices as ``StiffnessSteerer`` (upper row, lower row).

    The pairs come from the channel stiffness model's table on the axis
    (η = 0, θ = 0; ``ChannelStiffnessModel.load().cycle_mean``, checked in
    ``tests/agents/test_stiffness_pivot.py``):
    ``PIVOT`` (2, 3): U ≈ 0.0052 λ/T, Ω ≈ −0.0084 rad/T (turning radius
    ≈ 0.6 λ); ``TURNS`` (0, j), j = 1, 2, 3: Ω ≈ −0.0004, −0.0063, −0.0147
    rad/T at U ≈ 0.034, 0.026, 0.016 λ/T; rows swapped, the mirror.

    ``pivot`` [rad]: bearings above it pivot when the target is nearer
    than ``near`` [λ] (else the strongest turn); ``gain`` [rad/T per rad]:
    the proportional turn's wanted Ω = gain·β, met by the (0, j) pair of
    nearest Ω; ``margin`` [λ]: the wall guard's clearance (the body's
    rectangle, half-extent e_y(θ) = (L/2)|sin θ| + r_c|cos θ| across the
    channel); ``hold_radius`` (× tolerance): inside it the swimmer brakes
    toward the target with equal rows, (2, 2) U ≈ +0.016 or (3, 3) U ≈
    −0.0064 λ/T."""

    name = "stiffpivot"
    PIVOT = 2, 3  # clockwise pivot (upper Fm 0.32, lower 1.78)
    GUARD = 0, 3  # the wall guard's clockwise turn (the strongest)
    TURN_OMEGA = (0.0004, 0.0063, 0.0147)  # [rad/T] |Ω| of (0, 1), (0, 2), (0, 3) on the axis

    def __init__(self, env=None, pivot: float = 0.8, near: float = 1.5, gain: float = 0.045, margin: float = 0.08,
                 hold_radius: float = 0.6, body_length: float = 1.0):
        super().__init__(env, turn=pivot, hold_radius=hold_radius)
        u = env.unwrapped if env is not None else None
        self.r_c = float(getattr(u, "r_contact", 0.175))  # [λ]
        self.near, self.gain, self.margin, self.L = near, gain, margin, body_length

    def _turn(self, sign: float, pair: tuple):
        """``pair`` (upper, lower) for a clockwise turn; counter-clockwise (sign > 0) the rows swapped."""
        return self._action(pair[1], pair[0]) if sign > 0 else self._action(pair[0], pair[1])

    def act(self, env, obs):
        self._k += 1
        a, c = float(obs[0]), float(obs[1])
        d = math.hypot(a, c)
        if d < self.hold_radius * self.tol:  # brake toward the target
            return self._action(2, 2) if a > 0 else self._action(3, 3)
        beta = math.atan2(c, a)  # [rad] bearing of the target, counter-clockwise positive
        cth, sth = float(obs[2]), float(obs[3])
        y = float(obs[4]) * self.half_w  # [λ]
        e_y = 0.5 * self.L * abs(sth) + self.r_c * abs(cth)
        clear = self.half_w - abs(y) - e_y  # [λ]
        if clear < self.margin and abs(beta) > self.fine:
            side = 1.0 if y > 0 else -1.0
            # d e_y / dθ for a counter-clockwise turn; the wanted turn's sign is sign(β)
            de = 0.5 * self.L * math.copysign(1.0, sth) * cth - self.r_c * math.copysign(1.0, cth) * sth
            if de * beta > 0:  # the turn swings the body into the wall: first leave it
                if sth * side < 0:
                    return self._action(0, 0)  # heading away from the wall: straight on
                return self._turn(-math.copysign(1.0, cth) * side, self.GUARD)  # turn the nose off the wall
        if abs(beta) > self.pivot:
            return self._turn(beta, self.PIVOT if d < self.near else (0, 3))
        want = self.gain * abs(beta)  # [rad/T]
        j = int(np.argmin([abs(w - want) for w in (0.0,) + self.TURN_OMEGA]))
        return self._action(0, 0) if j == 0 else self._turn(beta, (0, j))


def steer_baselines(env, strong: bool = False) -> dict:
    """The 2-D tasks' baselines by name: pursuit and random (and, with
    ``strong``, the pivot steerer first)."""
    out = {"pivot": PivotSteerer(env)} if strong else {}
    out.update({"pursuit": PursuitSteerer(env), "random": RandomPolicy(env)})
    return out


__all__ = ["PursuitSteerer", "PivotSteerer", "LaneSteerer", "StiffnessSteerer", "StiffnessPivotSteerer", "RandomPolicy", "steer_baselines"]


def evaluate_stiffness(env_id: str = "flagenv/Navigate-v0", seeds=range(100000, 100050)) -> dict:
    """Mean return (and its standard error) and success rate of
    ``StiffnessSteerer`` and ``RandomPolicy`` on ``env_id`` in
    action_mode="stiffness", one episode per seed (the held-out seeds
    100000–100049 by default)."""
    import gymnasium as gym

    import flagenv  # noqa: F401

    env = gym.make(env_id, action_mode="stiffness")
    out = {}
    for ctrl in (StiffnessSteerer(env), RandomPolicy(env)):
        returns, success = [], []
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            ctrl.reset(int(seed))
            total, done = 0.0, False
            while not done:
                obs, r, term, trunc, info = env.step(ctrl.act(env, obs))
                total += r
                done = term or trunc
            returns.append(total)
            success.append(bool(info["is_success"]))
        R = np.asarray(returns)
        out[ctrl.name] = {"mean_return": float(R.mean()), "se_return": float(R.std(ddof=1) / np.sqrt(R.size)),
                          "success": float(np.mean(success)), "episodes": int(R.size)}
    env.close()
    return out


if __name__ == "__main__":  # python -m agents.steer_baselines [ENV_ID]: the stiffness steerer beside random
    import sys

    env_id = sys.argv[1] if len(sys.argv) > 1 else "flagenv/Navigate-v0"
    for name, r in evaluate_stiffness(env_id).items():
        print(f"{env_id} action_mode=stiffness {name}: mean return {r['mean_return']:.2f} ± {r['se_return']:.2f} "
              f"(s.e.), success {r['success']:.2f} over {r['episodes']} seeds 100000-100049")
