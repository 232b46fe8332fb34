"""The 2-D tasks' model of rows switched by rigidity: the channel stiffness
model (``flagenv.fidelity.channel_stiffness``) behind ``models.SwimmerModel``.

``RowStiffnessModel`` answers the body-frame (U, V [λ/T], Ω [rad/T], P
[μλ²/T²]) of the environments' swimmer (A* = 0.05, L* = 1, Nm = 16, both
rows at H* = 1/8) with rows of flexibility numbers (Fm_top, Fm_bottom) at
the pose (y [λ], θ [rad]).  Each elastic row swims as an *equivalent rigid
row* of a lower height (``ChannelStiffnessModel.heights1``); the velocities
are the rigid two-row table's at those heights (``steer_model.
SurrogateModel.velocity``: the same ``rows_eta`` channel map the stiffness
model was measured on, folded and clamped as in the height mode), and the
power is the table's times (1 + the rows' power excess).  It is
``ChannelStiffnessModel.cycle_mean`` at η = y' / y_max(θ') on a plain-Python
path (``tests/envs/test_stiffness_2d.py`` holds the two together).

**The hidden hair state** is the quasi-static one of ``RowHairState``
(``mode="quasi_static"``, the shipped choice: its rate term did worse on
held-out channel step responses, docs/channel_stiffness.md): each row's
hairs are at the steady gait of the material they are made of, φ = ln Fm of
that material.  The material itself follows its command with the env's lag
(``actuators.Actuators``: ``S_decay`` over a substep of a lag of time
``stiffness_time``, ``S_mean`` its exact mean), as in the 1-D
stiffness mode, and ``substep`` reads the model at each row's mean material
over the substep.  The material is observable (the observation carries it);
φ is the model's, reported in ``info["hidden"]``.

``lnFm`` is (ln Fm_top, ln Fm_bottom); the heights ``H`` passed in are the
fixed H* = 1/8 (the model holds that height only).
"""
from __future__ import annotations

import math

from ..fidelity.channel_stiffness import ChannelStiffnessModel, load_default
from ..fidelity.surrogate import OutOfGridError
from .steer_model import SurrogateModel, _q2


class RowStiffnessModel:
    """Per-row rigidity at the fixed height, quasi-static hairs (module docstring).
    ``stiffness_model``: a path to a channel stiffness model file (None: the
    shipped ``data/channel_stiffness.json``)."""

    fidelity = "quasistatic"
    rows = 2
    flexible = True

    def __init__(self, *, walls: str = "map", channel_width: float = 2.0, map_path=None, free_path=None,
                 stiffness_model=None):
        self.rigid = SurrogateModel(walls=walls, channel_width=channel_width, map_path=map_path, free_path=free_path)
        self.csm: ChannelStiffnessModel = load_default(stiffness_model)
        spec = self.csm.spec["fixed"]
        for k in ("A", "L", "Nm", "mode"):
            if spec[k] != self.rigid.fixed[k]:
                raise ValueError(f"the channel stiffness model ({k}={spec[k]!r}) and the rigid rows' table "
                                 f"({k}={self.rigid.fixed[k]!r}) are of different swimmers")
        self.H = float(spec["H"])  # [λ] the one height the model holds
        self.H_range = (self.H, self.H)
        self.Fm_range = (self.csm.Fm_min, self.csm.Fm_max)
        self.lnFm_range = (math.log(self.csm.Fm_min), math.log(self.csm.Fm_max))
        self.walls, self.W, self.fixed = walls, self.rigid.W, self.rigid.fixed
        self.map, self.full = self.rigid.map, self.rigid.full
        self.phi = (self.lnFm_range[0], self.lnFm_range[0])
        self._U_max = None

    # -- the physics ---------------------------------------------------------------
    def rows_at(self, S_top: float, S_bot: float):
        """(h_top, h_bottom [λ], excess): the equivalent rigid rows and the
        power excess at the rows' ln Fm (``ChannelStiffnessModel.heights1``);
        OutOfGridError outside the model's Fm range."""
        lo, hi = self.lnFm_range
        if not (lo - 1e-12 <= S_top <= hi + 1e-12 and lo - 1e-12 <= S_bot <= hi + 1e-12):
            raise OutOfGridError(f"rows (ln Fm_top={S_top!r}, ln Fm_bottom={S_bot!r}) outside the channel stiffness "
                                 f"model's ln Fm range [{lo:.6g}, {hi:.6g}]", point={"lnFm_top": S_top,
                                 "lnFm_bottom": S_bot}, axes={"lnFm": (lo, hi)})
        return self.csm.heights1(math.exp(S_top), math.exp(S_bot))

    def velocity_ln(self, S_top: float, S_bot: float, y: float, theta: float):
        """(U [λ/T], V [λ/T], Ω [rad/T], P [μλ²/T²], in_window), body frame,
        at the rows' ln Fm and the pose (y [λ], θ [rad])."""
        ht, hb, ex = self.rows_at(S_top, S_bot)
        U, V, Om, P, win = self.rigid.velocity(ht, hb, y, theta)
        return U, V, Om, P * (1.0 + ex), win

    def velocity(self, h_top: float, h_bot: float, y: float, theta: float):
        """The rigid rows' table at heights (h_top, h_bottom) [λ] (the bare
        flagellum's power P_ref of the reward is read here at (0, 0))."""
        return self.rigid.velocity(h_top, h_bot, y, theta)

    # -- models.SwimmerModel -------------------------------------------------------
    def start(self, H, lnFm, pose) -> None:
        """The settled gait of rows of material ``lnFm`` (quasi-static: φ = ln Fm)."""
        self.phi = (float(lnFm[0]), float(lnFm[1]))

    def substep(self, H, lnFm, pose, key, dt):
        """(U, V, Ω, P), body frame, over a substep at the rows' mean
        material ``lnFm`` = (ln Fm_top, ln Fm_bottom) and ``pose`` = (y, θ);
        the hairs settle on that material at once (φ = lnFm)."""
        S_top, S_bot = lnFm
        out = self.velocity_ln(S_top, S_bot, pose[0], pose[1])
        self.phi = (S_top, S_bot)
        return out[:4]

    def get_hidden(self):
        return self.phi

    def set_hidden(self, state) -> None:
        if not (isinstance(state, (tuple, list)) and len(state) == 2):
            raise ValueError(f"the rows' hidden state is (phi_top, phi_bottom) [ln Fm], got {state!r}")
        self.phi = (float(state[0]), float(state[1]))

    def hidden(self) -> dict:
        return {"mode": "quasi_static", "phi_top": self.phi[0], "phi_bottom": self.phi[1]}

    def in_window(self, y: float, theta: float) -> bool:
        return self.rigid.in_window(y, theta)

    def U_max(self) -> float:
        """Largest |U| [λ/T] in free space over the model's Fm nodes (both rows)."""
        if self._U_max is None:
            r = self.rigid
            a, b = r._fax
            best = 0.0
            for lt in self.csm.lnFm_nodes:
                for lb in self.csm.lnFm_nodes:
                    ht, hb, _ = self.rows_at(float(lt), float(lb))
                    U = _q2(r._Fl, (ht - a.lo) / a.d, (hb - b.lo) / b.d, a.n, b.n)[0]
                    best = max(best, abs(U))
            self._U_max = best
        return self._U_max

    def diagnostics(self) -> dict:
        return {"backend": "channel_stiffness", "walls": self.walls, "fit": self.csm.kind,
                "hidden_state": "quasi_static"}

    def stats(self) -> dict:
        return {}


__all__ = ["RowStiffnessModel"]
