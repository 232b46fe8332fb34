"""Transit: cross the channel from one end to the other against a flow,
without touching the side walls."""
from __future__ import annotations


from .core import check_nonnegative
from .pose import SwimmerPoseEnv


class TransitEnv(SwimmerPoseEnv):
    r"""
    ## Description
    The two-row swimmer of `NavigateEnv` starts near the channel's left end
    (x = `start_x`, random y and heading) and must bring its centre past the
    goal line x = ℓ − `goal_margin` without touching either side wall.  A
    plane Poiseuille flow u(y) = u_c (1 − (2y/W)²) runs along the channel;
    the default u_c = `flow_speed` = −0.01 λ/T flows toward −x, against the
    transit (the swimmer's best speed is ≈ 0.04 λ/T; a flow that beats it
    even at the closest approach to the walls is refused in the constructor,
    one that beats it on the axis only is warned about).

    ## Action and Observation Spaces
    As `NavigateEnv` (`flagenv/Transit-v0`: MultiDiscrete;
    `flagenv/TransitContinuous-v0`: Box(-1, 1, (2,)); `action_mode=
    "stiffness"`: the rows' rigidities, as `NavigateEnv`'s).  The target of the
    observation is the goal line's point (ℓ − goal_margin, 0); the last
    entry is the progress x / ℓ.  `observe_flow` (True for the registered
    ids) adds the local flow speed.

    ## Rewards
    - `reward_progress` = `w_progress` · Δx [λ] (along the channel);
    - `reward_power`, `reward_switch` as Navigate;
    - `reward_wall` = −`contact_penalty` on touching a side wall (which
      ends the episode when `terminate_on_contact`, the default), and
      −`w_wall` for an end-stop contact;
    - `reward_bonus` = `success_bonus` on crossing the goal line.

    ## Episode End
    Termination: past the goal line (success), or a side-wall contact
    (`terminate_on_contact=True`).  Truncation: `max_episode_steps`
    (500 for the registered ids, 1000 beats).

    ## Arguments
    Those of `SwimmerPoseEnv`, and `start_x` (1 λ), `goal_margin` (1 λ),
    `contact_penalty` (5), `success_bonus` (5), `terminate_on_contact` (True).

    ## Version History
    - v0: initial version.
    """

    def __init__(self, *, start_x: float = 1.0, goal_margin: float = 1.0, contact_penalty: float = 5.0,
                 success_bonus: float = 5.0, terminate_on_contact: bool = True, flow_speed: float = -0.01,
                 **kwargs):
        check_nonnegative(start_x=start_x, goal_margin=goal_margin, contact_penalty=contact_penalty,
                          success_bonus=success_bonus)
        self.start_x, self.goal_margin = float(start_x), float(goal_margin)
        self.contact_penalty, self.success_bonus = float(contact_penalty), float(success_bonus)
        self.terminate_on_contact = bool(terminate_on_contact)
        super().__init__(flow_speed=flow_speed, **kwargs)
        self.x_goal = self.length - self.goal_margin
        if not (self.r_turn <= self.start_x < self.x_goal - 0.5):
            raise ValueError(f"start_x={start_x!r} must lie in [{self.r_turn:.3f}, {self.x_goal - 0.5:.3f}] λ "
                             f"(the swimmer must fit, and the goal line x = {self.x_goal:.3f} λ be ahead)")
        self.target = (self.x_goal, 0.0)
        self.success = self.failed = False

    def _task_kwargs(self) -> dict:
        return {"start_x": self.start_x, "goal_margin": self.goal_margin, "contact_penalty": self.contact_penalty,
                "success_bonus": self.success_bonus, "terminate_on_contact": self.terminate_on_contact}

    def _task_reset(self, rng, options):
        self.target = (self.x_goal, 0.0)
        self.x, self.y, self.theta = self.draw_pose(rng, x_range=(self.start_x, self.start_x), y_frac=0.5)
        self.success = self.failed = False

    def _task_update(self, st):
        side = [c for c in st["contacts"] if c["wall"] in ("top", "bottom")]
        st["side_contact"] = bool(side)
        st["end_contact"] = len(side) < len(st["contacts"])
        self.success = self.x >= self.x_goal
        self.failed = bool(side) and self.terminate_on_contact and not self.success

    def _task_obs(self):
        return [min(1.0, max(0.0, self.x / self.length))]

    def _reward(self, st):
        wall = (-self.contact_penalty if st["side_contact"] else 0.0) - (self.w_wall if st["end_contact"] else 0.0)
        return {"reward_progress": self.w_progress * (st["x"] - st["x0"]),
                "reward_power": -self.w_power * st["energy"] / self._P_ref,
                "reward_switch": self._switch_term(st),
                "reward_wall": wall,
                "reward_bonus": self.success_bonus if self.success else 0.0}

    def _is_terminated(self):
        return self.success or self.failed

    def _info(self, st):
        return {"is_success": self.success, "side_contact": st["side_contact"], "failed": self.failed}


__all__ = ["TransitEnv"]
