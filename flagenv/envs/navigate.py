"""Navigate: steer the two-row swimmer to a random point (x*, y*) of the
channel and hold it there."""
from __future__ import annotations

import math


from .core import check_nonnegative
from .pose import SwimmerPoseEnv


class NavigateEnv(SwimmerPoseEnv):
    r"""
    ## Description
    The swimmer of the 1-D tasks (A* = 0.05, L* = 1, Nm = 16; its flagellum
    always beats, the wave running along the body's +x axis) now has a pose
    (x, y, θ) in a channel of length `channel_length` and width
    `channel_width`, and two rows of rigid mastigonemes switched apart.
    Equal rows swim straight (smooth: −x body at U ≈ −0.03 λ/T; tall: +x
    body at ≈ +0.04 λ/T); unequal rows turn it (only the upper row at
    H* = 1/8: U ≈ +0.011 λ/T, Ω ≈ −0.034 rad/T, a circle of radius ≈ 0.34 λ).
    Near the walls the walls' own effect on (U, V, Ω) is in the channel map.
    The agent must bring the body centre within `tolerance` of a random
    target point and hold it there for `hold_beats` beats.

    ## Action Space
    `action_type="discrete"` (`flagenv/Navigate-v0`):
    `MultiDiscrete([n_levels, n_levels])`, (upper row, lower row) levels
    H_cmd = H_max · i / (n_levels − 1).  `action_type="continuous"`
    (`flagenv/NavigateContinuous-v0`): `Box(-1, 1, (2,))`, mapped linearly
    to [0, H_max] per row.  Each row follows its command with the lag
    `switch_time` (`switch_model` "lag" or "rate").

    `action_mode="stiffness"`: both rows at the fixed height 1/8, each row's
    rigidity commanded: `MultiDiscrete([5, 5])` levels Fm = 0.01 … 10 evenly
    in ln Fm over `Fm_range` (`n_stiffness_levels`), or `Box(-1, 1, (2,))`
    linear in ln Fm; each row's material lags its command (`stiffness_time`);
    fidelity "quasistatic" (the channel stiffness model, quasi-static hairs;
    `stiff_model.RowStiffnessModel`).  Entries 8–11 of the observation are
    then the rows' material and commands, (ln Fm − ln Fm_min) / ln(Fm_max /
    Fm_min), and the switching cost is in ln Fm over that range.
    `action_mode="both"` raises a ValueError (the model holds H = 1/8 only).

    ## Observation Space
    `Box(low, high, (13,), float32)` (14 with `observe_flow`):
    | Num | Observation | Scale |
    |-----|-------------|-------|
    | 0, 1 | target − centre in the body frame (along, across the body) | / 1 λ |
    | 2, 3 | heading cos θ, sin θ | – |
    | 4 | y / (W/2) (−1, 1 at the walls) | – |
    | 5, 6 | body-frame U, V over the last step | / 0.05 λ/T |
    | 7 | turning rate Ω over the last step | / 0.05 rad/T |
    | 8, 9 | upper, lower row heights / H_max | – |
    | 10, 11 | their commands / H_max | – |
    | (12) | local flow speed u(y) / 0.05 λ/T (`observe_flow=True`) | – |
    | last | time held inside the tolerance / hold time | – |

    ## Rewards
    reward = progress + power + switch + wall + bonus, each in `info`:
    - `reward_progress` = `w_progress` · (d_before − d_after), d = |target − centre| [λ];
    - `reward_power` = −`w_power` · E / P_ref (bare-flagellum beats of energy);
    - `reward_switch` = −`w_switch` · (|Δcmd_top| + |Δcmd_bottom|) / H_max;
    - `reward_wall` = −`w_wall` if the body touched a wall in the step;
    - `reward_bonus` = γ Φ(s′) − Φ(s) with Φ = `hold_bonus` · steps held
      (potential-based, as Reach; Φ = 0 at success), plus `success_bonus`.

    ## Starting State
    Target uniform in x ∈ [1, ℓ − 1] λ, |y| ≤ W/2 − r_c − `tolerance`; the
    pose uniform (θ in (−π, π], the body clear of the walls), at least
    3 `tolerance` from the target; rows retracted.  `target` and
    `start_pose` (arguments or `reset(options=...)`) fix them.

    ## Episode End
    Termination: held within `tolerance` for `hold_beats` beats.
    Truncation: `max_episode_steps` (400 for the registered ids, 800 beats).

    ## Arguments
    Those of `SwimmerPoseEnv` (pose.py): `action_mode` ("height" or
    "stiffness"), `fidelity` ("surrogate" or "bem"; "quasistatic" in the
    stiffness mode), `Fm_range`, `n_stiffness_levels`, `stiffness_time`,
    `stiffness_model` (the stiffness mode's),
    `walls` ("map": the two-row channel map where it applies, else free
    space; "free": free space everywhere), `channel_length` (6 λ),
    `channel_width` (2 λ), `beats_per_step` (2 T), `solver_dt` (1 T),
    `switch_time` (1 T), `flow_speed` (0 λ/T, plane Poiseuille centreline
    speed), `flow_alignment` (Bretherton B, 0), `observe_flow`, weights,
    `gamma`, `bem_dH`/`bem_dy`/`bem_dtheta` (the bem cache's bins); and
    `tolerance` (0.2 λ), `hold_beats` (20 T), `hold_bonus` (0.1),
    `success_bonus` (1), `target` (None: random).

    ## Version History
    - v0: initial version.
    """

    def __init__(self, *, tolerance: float = 0.2, hold_beats: float = 20.0, hold_bonus: float = 0.1,
                 success_bonus: float = 1.0, target: tuple | None = None, **kwargs):
        check_nonnegative(tolerance=tolerance, hold_beats=hold_beats, hold_bonus=hold_bonus,
                          success_bonus=success_bonus)
        if tolerance <= 0:
            raise ValueError(f"tolerance={tolerance!r} must be > 0")
        self.tolerance = float(tolerance)
        self.hold_beats = float(hold_beats)
        self.hold_bonus = float(hold_bonus)
        self.success_bonus = float(success_bonus)
        self._target_arg = target
        super().__init__(**kwargs)
        self.fixed_target = None if target is None else self.check_target(target, "target")
        self.hold_steps = max(1, math.ceil(self.hold_beats / self.step_beats - 1e-9))
        self.hold_count = 0
        self._hold_prev = 0
        self.success = False
        self._d = 0.0

    def _task_kwargs(self) -> dict:
        return {"tolerance": self.tolerance, "hold_beats": self.hold_beats, "hold_bonus": self.hold_bonus,
                "success_bonus": self.success_bonus, "target": self._target_arg}

    def _task_reset(self, rng, options):
        if options.get("target") is not None:
            self.target = self.check_target(options["target"], "options['target']")
        elif self.fixed_target is not None:
            self.target = self.fixed_target
        else:
            ymax = 0.5 * self.W - self.r_contact - self.tolerance
            self.target = (float(rng.uniform(1.0, self.length - 1.0)), float(rng.uniform(-ymax, ymax)))
        for _ in range(100):
            self.x, self.y, self.theta = self.draw_pose(rng)
            if math.hypot(self.x - self.target[0], self.y - self.target[1]) >= 3 * self.tolerance:
                break
        self.hold_count = 0
        self._hold_prev = 0
        self.success = False

    def _task_after_reset(self):
        self._d = self.distance()

    def distance(self) -> float:
        return math.hypot(self.target[0] - self.x, self.target[1] - self.y)

    def _task_update(self, st):
        d = self.distance()
        st["d_prev"], st["d"] = self._d, d
        self._d = d
        self._hold_prev = self.hold_count
        self.hold_count = self.hold_count + 1 if d <= self.tolerance else 0
        self.success = self.hold_count >= self.hold_steps

    def _task_obs(self):
        return [min(1.0, self.hold_count / self.hold_steps)]

    def _reward(self, st):
        phi_prev = self.hold_bonus * self._hold_prev
        phi = 0.0 if self.success else self.hold_bonus * self.hold_count
        return {"reward_progress": self.w_progress * (st["d_prev"] - st["d"]),
                "reward_power": -self.w_power * st["energy"] / self._P_ref,
                "reward_switch": self._switch_term(st),
                "reward_wall": -self.w_wall if st["contacts"] else 0.0,
                "reward_bonus": self.gamma * phi - phi_prev + (self.success_bonus if self.success else 0.0)}

    def _is_terminated(self):
        return self.success

    def _info(self, st):
        return {"distance": st["d"], "hold_count": self.hold_count, "is_success": self.success}


__all__ = ["NavigateEnv"]
