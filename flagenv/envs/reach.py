"""Reach task: swim to a random station and hold there."""
from __future__ import annotations

import math

import numpy as np

from .base import SwimmerChannelEnv
from .core import check_nonnegative


class ReachEnv(SwimmerChannelEnv):
    r"""
    ## Description

    A micro-swimmer (after Namdeo et al., Biomicrofluidics 5, 034108, 2011)
    lives in a straight channel of length `channel_length` λ.  Its flagellum
    (A* = 0.05, L* = 1, 16 mastigoneme pairs per wavelength) always beats: a
    travelling wave runs in +x.  A smooth flagellum swims against the wave
    (−x, U ≈ −0.031 λ/T); tall rigid mastigonemes reverse it (+x; the
    reversal height is H* ≈ 0.062; U ≈ +0.037 λ/T at H* = 1/8).  The only
    control is the height of the mastigonemes.  The agent must bring the
    swimmer's centre to a randomly drawn target station and hold it within
    `tolerance` λ for `hold_beats` beats, which needs a hair height near the
    reversal height (where the swimmer hovers) or a switching rhythm.

    Units: lengths in wavelengths λ, times in beat periods T (the paper's
    swimmer: λ = 100 µm, T = 10 ms, c = λ/T = 10 mm/s), viscosity μ = 1.

    The physics comes from `fidelity`: `"surrogate"` (default; a cycle map
    tabulated from the rigid-hair boundary-element solver, see
    `flagenv.fidelity.surrogate`), `"rft"` (resistive-force theory), `"bem"` (the
    boundary-element solver itself, one cycle per hair state, cached), or
    `"fsi"` (flexible hairs, `Fm > 0`, when the FSI solver is installed).

    ## Action Space

    `action_type="discrete"` (`flagenv/Reach-v0`): `Discrete(n_levels)`;
    action *i* commands the height H_cmd = H_max · i / (n_levels − 1).

    | Num | Action (n_levels = 5, H_max = 1/8) | H_cmd [λ] |
    |-----|------------------------------------|-----------|
    | 0   | hairs retracted (smooth, swims −x) | 0         |
    | 1   |                                    | 0.03125   |
    | 2   | near reversal (hovers)             | 0.0625    |
    | 3   |                                    | 0.09375   |
    | 4   | hairs extended (swims +x)          | 0.125     |

    `action_type="continuous"` (`flagenv/ReachContinuous-v0`):
    `Box(-1, 1, (1,), float32)`, mapped linearly to H_cmd ∈ [0, H_max].

    The actual height H follows the command with a first-order lag of time
    constant `switch_time` beats (`switch_model="lag"`) or at the rate
    H_max / `switch_time` per beat (`switch_model="rate"`).  An action
    outside the space raises `ValueError`.

    ## Observation Space

    `Box(low, high, (n,), float32)` with finite bounds:

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | (target − x) / D_REF, D_REF = 0.25 λ | −channel_length/D_REF | channel_length/D_REF | – |
    | 1 | velocity over the last step, Δx/Δt, divided by V_REF = 0.05 λ/T | −20 | 20 | – |
    | 2 | actual hair height H / H_max | 0 | 1 | – |
    | 3 | commanded hair height H_cmd / H_max | 0 | 1 | – |
    | 4, 5 | cos, sin of the beat phase 2πt (only when `beats_per_step` is not a whole number) | −1 | 1 | – |
    | next | drift velocity / V_REF (only with `observe_drift=True`) | −drift_speed/V_REF | drift_speed/V_REF | – |
    | last | time held inside the tolerance / hold time | 0 | 1 | – |

    The default (`beats_per_step=1`, no drift observed) has 5 entries.

    ## Rewards

    reward = progress + power + switch + bonus, each in `info`:

    - `reward_progress` = `w_progress` · (d_before − d_after), d = |target − x| [λ];
    - `reward_power` = −`w_power` · E / P_ref, E the energy dissipated in the
      fluid over the step [μλ²/T] and P_ref the smooth flagellum's power
      (≈ 1.23 μλ²/T²), i.e. the cost in bare-flagellum beats;
    - `reward_switch` = −`w_switch` · |ΔH_cmd| / H_max;
    - `reward_bonus` = γ Φ(s′) − Φ(s), plus `success_bonus` on success:
      potential-based shaping (Ng, Harada & Russell 1999) with the potential
      Φ = `hold_bonus` · (steps held inside the tolerance), γ = `gamma` (the
      learner's discount; pass the one you train with) and Φ = 0 at the
      terminal state (success).  It pays about `hold_bonus` per step held and
      takes Φ back on leaving and at success, so that no loop of entering,
      holding and leaving the band has a positive discounted return, and the
      optimal policies are those of the reward without it.

    ## Starting State

    The target is one of `n_stations` stations spaced evenly over the channel
    (0.25 λ clear of the end stops), drawn uniformly.  The swimmer's centre
    starts uniformly in [L/2, channel_length − L/2] at least 2·`tolerance`
    from the target; hairs retracted (H = H_cmd = 0); beat phase 0.

    ## Episode End

    - Termination: the swimmer has stayed within `tolerance` of the target
      for `hold_beats` beats.
    - Truncation: `max_episode_steps` (300 for the registered ids).

    ## Arguments

    `gymnasium.make("flagenv/Reach-v0", **kwargs)` with keyword arguments
    (units in brackets):

    | Argument | Default | Meaning |
    |---|---|---|
    | `action_mode` | `"height"` | `"height"`, `"stiffness"` (Fm at fixed H) or `"both"` (H and the material's Fm_ref); docs/envs.md, "Stiffness and both modes" |
    | `action_type` | `"discrete"` | `"discrete"` or `"continuous"` |
    | `n_levels` | 5 | discrete height levels |
    | `H_max` | 0.125 [λ] | tallest height (≤ 0.25, the table's edge) |
    | `fidelity` | None | height mode: `"surrogate"` (default), `"rft"`, `"bem"`, `"fsi"`; stiffness modes: `"transient"` (default), `"quasistatic"`, `"fsi"` |
    | `Fm` | 0 | flexibility number (height mode with fidelity `"fsi"` only; kept fixed across heights there) |
    | `Fm_range` | (0.01, 10) | stiffness modes: the Fm command's range (log scale), at `H_fixed` / `H_ref` |
    | `n_stiffness_levels` | `n_levels` | stiffness modes: discrete rigidity levels |
    | `H_fixed` | `H_max` [λ] | stiffness mode: the fixed height |
    | `H_ref`, `H_min` | `H_max`, 0 [λ] | both mode: the height at which Fm_ref is the hair's Fm (fixed material, Fm = Fm_ref (H/H_ref)³), and the lowest commanded height |
    | `stiffness_time` | 1 [T] | stiffness modes: the material's own lag (time constant); the hairs' response is the backend's physics |
    | `stiffness_map`, `transient_model` | None | stiffness modes: data paths (default: the shipped files) |
    | `fsi_options` | None | fidelity `"fsi"` in the stiffness modes: mesh (`n_per_wavelength`, `n_per_hair`, `Nm`), `steps_per_cycle`, FlexibleFSI keywords |
    | `on_solver_error` | `"raise"` | stiffness modes: `"truncate"` ends the episode on a solver failure (`info["solver_failure"]`) instead of raising `EnvSolverError` |
    | `channel_length` | 3 [λ] | channel length, end wall to end wall |
    | `beats_per_step` | 1 [T] | control step; fractions of a beat allowed |
    | `solver_dt` | 0.25 [T] | largest solver step inside a control step |
    | `switch_time` | 1 [T] | hair switching time |
    | `switch_model` | `"lag"` | `"lag"` or `"rate"` |
    | `tolerance` | 0.05 [λ] | arrival tolerance |
    | `n_stations` | 5 | candidate target stations |
    | `hold_beats` | 10 [T] | time to hold inside the tolerance |
    | `w_progress`, `w_power`, `w_switch` | 10, 0.001, 0.01 | reward weights |
    | `hold_bonus`, `success_bonus` | 0.1, 1.0 | bonuses |
    | `gamma` | 0.99 | the learner's discount, used by the hold bonus's shaping (the default is the PPO γ of `agents/hyperparams/ppo.yml`) |
    | `drift_speed` | 0 [λ/T] | amplitude of a uniform background flow u = drift_speed · sin(2πt/drift_period + φ), φ random per episode |
    | `drift_period` | 50 [T] | its period |
    | `observe_drift` | False | add the drift to the observation (hidden by default) |
    | `walls` | `"none"` | side walls: none on the 1-D line (end walls are hard stops; the 2-D ids model side walls) |
    | `hair_quantum` | None [λ] | spacing of the heights the solver rungs (`rft`, `bem`, `fsi`) solve and cache, linear in between; None: H_max / (10 (n_levels − 1)) so that the levels are solved exactly (H_max/40 for continuous actions) |
    | `render_mode` | None | `"rgb_array"` or `"human"` |
    | `render_flow` | False | draw the instantaneous flow field (fidelity `"bem"` only; one solve per frame) |

    ## Version History

    - v0: initial version (height switching; surrogate from RigidBEM,
      A* = 0.05, L* = 1, Nm = 16, paper kinematics).  Stiffness and both
      modes added as keyword arguments; height mode unchanged.
    """

    def __init__(self, *, n_stations: int = 5, hold_beats: float = 10.0, hold_bonus: float = 0.1,
                 success_bonus: float = 1.0, **kwargs):
        if isinstance(n_stations, bool) or not isinstance(n_stations, (int, np.integer)) or n_stations < 1:
            raise ValueError(f"n_stations={n_stations!r} must be an integer >= 1")
        check_nonnegative(hold_beats=hold_beats, hold_bonus=hold_bonus, success_bonus=success_bonus)
        self.n_stations = int(n_stations)
        self.hold_beats = float(hold_beats)
        self.hold_bonus = float(hold_bonus)
        self.success_bonus = float(success_bonus)
        super().__init__(**kwargs)
        self.hold_steps = max(1, math.ceil(self.hold_beats / self.step_beats - 1e-9))
        margin = min(0.25, 0.25 * (self.x_hi - self.x_lo))
        self.stations = np.linspace(self.x_lo + margin, self.x_hi - margin, self.n_stations) \
            if self.n_stations > 1 else np.array([0.5 * (self.x_lo + self.x_hi)])
        self.hold_count = 0
        self._hold_prev = 0
        self.success = False

    _TASK_DYNAMIC = ("hold_count", "_hold_prev", "success")

    def _task_kwargs(self) -> dict:
        return {"n_stations": self.n_stations, "hold_beats": self.hold_beats, "hold_bonus": self.hold_bonus,
                "success_bonus": self.success_bonus}

    def _task_obs_bounds(self):
        return [0.0], [1.0]

    def _task_reset(self, rng):
        self.target = float(self.stations[int(rng.integers(self.n_stations))])
        self.x = draw_start(rng, self.x_lo, self.x_hi, self.target, 2.0 * self.config["tolerance"])
        self.hold_count = 0
        self._hold_prev = 0
        self.success = False

    def _task_update(self, x_prev):
        self._hold_prev = self.hold_count
        if abs(self.x - self.target) <= self.config["tolerance"]:
            self.hold_count += 1
        else:
            self.hold_count = 0
        self.success = self.hold_count >= self.hold_steps

    def _task_obs(self):
        return [min(1.0, self.hold_count / self.hold_steps)]

    def _reward(self, st):
        c = self.config
        tgt = st["target_prev"]
        # potential-based shaping (Ng et al. 1999): γ Φ(s') − Φ(s) with Φ = hold_bonus · hold count,
        # γ the learner's discount, and Φ = 0 at the terminal state (success), so that no loop of
        # entering, holding and leaving the band has a positive discounted return
        phi_next = 0.0 if self.success else self.gamma * self.hold_bonus * self.hold_count
        bonus = phi_next - self.hold_bonus * self._hold_prev + (self.success_bonus if self.success else 0.0)
        return {
            "reward_progress": c["w_progress"] * (abs(tgt - st["x0"]) - abs(tgt - st["x"])),
            "reward_power": -c["w_power"] * st["energy"] / self._P_ref,
            "reward_switch": self._switch_term(st),
            "reward_bonus": bonus,
        }

    def _is_terminated(self):
        return self.success

    def _info(self, st):
        return {"distance": abs(self.target - self.x), "hold_steps": self.hold_count, "is_success": self.success}


def draw_start(rng, lo: float, hi: float, target: float, clearance: float) -> float:
    """A start position uniform on [lo, hi] at least ``clearance`` from the
    target (rejection sampling; the same draws in the single and vector envs)."""
    for _ in range(1000):
        x = float(rng.uniform(lo, hi))
        if abs(x - target) >= clearance:
            return x
    raise ValueError(f"no start position in [{lo}, {hi}] is {clearance} λ from the target {target}")
