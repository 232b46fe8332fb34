"""Shuttle task: carry cargo between two stations, rewarded per delivery."""
from __future__ import annotations


from .base import SwimmerChannelEnv
from .core import check_nonnegative
from .reach import draw_start


class ShuttleEnv(SwimmerChannelEnv):
    r"""
    ## Description

    The swimmer of `flagenv/Reach-v0` (a beating flagellum whose direction
    of travel reverses when its mastigonemes are extended: −x with the hairs
    retracted, +x with them tall) shuttles cargo along a channel of length
    `channel_length` λ.  Cargo waits at the pick-up station A near the left
    end (x_A = L/2 + `station_margin`); it is delivered to station B near
    the right end (x_B = channel_length − L/2 − `station_margin`).  Coming
    within `tolerance` λ of A loads the cargo; coming within `tolerance` of
    B with cargo on board delivers it and pays `delivery_bonus`, after
    which the next load waits at A.  The episode never terminates: the task
    is to make as many round trips as possible, cheaply, within the time
    limit.

    Units: λ, T, μ = 1 (the paper's swimmer: λ = 100 µm, T = 10 ms).
    Physics, fidelities, the hair dynamics and the clocks are those of
    `ReachEnv` (see its docstring and `flagenv.envs.base`).

    ## Action Space

    `action_type="discrete"` (`flagenv/Shuttle-v0`): `Discrete(n_levels)`,
    action *i* commands H_cmd = H_max · i / (n_levels − 1) [λ].
    `action_type="continuous"` (`flagenv/ShuttleContinuous-v0`):
    `Box(-1, 1, (1,), float32)` mapped to H_cmd ∈ [0, H_max].  An action
    outside the space raises `ValueError`.

    ## Observation Space

    `Box(low, high, (n,), float32)`:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | (current station − x) / D_REF, D_REF = 0.25 λ | −channel_length/D_REF | channel_length/D_REF | – |
    | 1 | velocity over the last step Δx/Δt / V_REF (V_REF = 0.05 λ/T) | −20 | 20 | – |
    | 2 | actual hair height H / H_max | 0 | 1 | – |
    | 3 | commanded hair height H_cmd / H_max | 0 | 1 | – |
    | 4, 5 | cos, sin of the beat phase (only when `beats_per_step` is not whole) | −1 | 1 | – |
    | next | drift velocity / V_REF (only with `observe_drift=True`) | −drift_speed/V_REF | drift_speed/V_REF | – |
    | last | cargo on board (1) or not (0) | 0 | 1 | – |

    The current station is B with cargo on board, else A.

    ## Rewards

    reward = progress + power + switch + bonus, each in `info`:

    - `reward_progress` = `w_progress` · (d_before − d_after) toward the
      station that was current at the start of the step [λ];
    - `reward_power` = −`w_power` · E / P_ref (E the dissipated energy over the
      step [μλ²/T], P_ref the smooth flagellum's power);
    - `reward_switch` = −`w_switch` · |ΔH_cmd| / H_max;
    - `reward_bonus` = `delivery_bonus` on each delivery, `pickup_bonus` on
      each pick-up.

    ## Starting State

    No cargo on board (the current station is A); the centre starts uniformly
    in [L/2, channel_length − L/2] at least 2·`tolerance` from A; hairs
    retracted (H = H_cmd = 0); beat phase 0.

    ## Episode End

    - Termination: never.
    - Truncation: `max_episode_steps` (1000 for the registered ids).

    ## Arguments

    Those of `ReachEnv` (including `action_mode="stiffness"` / `"both"`
    and their arguments, docs/envs.md) except `n_stations`, `hold_beats`, `hold_bonus`,
    `success_bonus` (`gamma` is accepted, so that a trainer can pass its
    discount to every task, but Shuttle has no shaping term that uses it),
    plus:

    | Argument | Default | Meaning |
    |---|---|---|
    | `station_margin` | 0.25 [λ] | distance of the stations from the end stops |
    | `delivery_bonus` | 1.0 | reward per delivery |
    | `pickup_bonus` | 0.0 | reward per pick-up |

    ## Version History

    - v0: initial version.
    """

    def __init__(self, *, station_margin: float = 0.25, delivery_bonus: float = 1.0, pickup_bonus: float = 0.0,
                 **kwargs):
        check_nonnegative(station_margin=station_margin, delivery_bonus=delivery_bonus, pickup_bonus=pickup_bonus)
        self.station_margin = float(station_margin)
        self.delivery_bonus = float(delivery_bonus)
        self.pickup_bonus = float(pickup_bonus)
        super().__init__(**kwargs)
        self.station_A = self.x_lo + self.station_margin
        self.station_B = self.x_hi - self.station_margin
        if self.station_B - self.station_A < 4 * self.config["tolerance"]:
            raise ValueError(f"station_margin={station_margin} leaves the stations too close together")
        self.carrying = False
        self.deliveries = 0
        self._event = None

    _TASK_DYNAMIC = ("carrying", "deliveries", "_event")

    def _task_kwargs(self) -> dict:
        return {"station_margin": self.station_margin, "delivery_bonus": self.delivery_bonus,
                "pickup_bonus": self.pickup_bonus}

    def _task_obs_bounds(self):
        return [0.0], [1.0]

    def _task_reset(self, rng):
        self.carrying = False
        self.deliveries = 0
        self._event = None
        self.target = self.station_A
        self.x = draw_start(rng, self.x_lo, self.x_hi, self.target, 2.0 * self.config["tolerance"])

    def _task_update(self, x_prev):
        self._event = None
        if abs(self.x - self.target) <= self.config["tolerance"]:
            if self.carrying:
                self.deliveries += 1
                self.carrying = False
                self.target = self.station_A
                self._event = "delivery"
            else:
                self.carrying = True
                self.target = self.station_B
                self._event = "pickup"

    def _task_obs(self):
        return [1.0 if self.carrying else 0.0]

    def _reward(self, st):
        c = self.config
        tgt = st["target_prev"]
        bonus = {"delivery": self.delivery_bonus, "pickup": self.pickup_bonus}.get(self._event, 0.0)
        return {
            "reward_progress": c["w_progress"] * (abs(tgt - st["x0"]) - abs(tgt - st["x"])),
            "reward_power": -c["w_power"] * st["energy"] / self._P_ref,
            "reward_switch": self._switch_term(st),
            "reward_bonus": bonus,
        }

    def _info(self, st):
        return {"carrying": self.carrying, "deliveries": self.deliveries, "event": self._event or ""}
