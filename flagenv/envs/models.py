"""The one physics-model interface of the environments.

Every fidelity the envs step on is a ``SwimmerModel``: given the actuator
state (the rows' heights H [λ] and the material's ln Fm) and the pose, it
answers the swimmer's rigid-body velocity and power, **in the body frame**
(the package's one frame: U along the body's axis, the direction the wave
runs; V toward the upper row; Ω counter-clockwise), averaged over one solver
step of a control step, and it carries the hairs' hidden state across steps:

    model.start(H, lnFm, pose)                    the settled gait (resets the hidden state)
    U, V, Omega, P = model.substep(H, lnFm, pose, key, dt)
    model.get_hidden() / model.set_hidden(h)      the hidden state (None for rigid hairs)
    model.hidden()                                its readable form, for ``info``

``H`` and ``lnFm`` are floats for a model of ``rows = 1`` (the rows tied,
the swimmer held on the channel's axis: V = Ω = 0 by the up-down symmetry of
equal rows) and (upper, lower) pairs for ``rows = 2``; ``lnFm`` is None for a
model of rigid hairs.  ``pose`` is (y [λ], θ [rad]), the centre's offset from
the channel's axis and the body's angle (ignored on the axis).  ``key`` is
the step's phase interval (``backends.phase_key``: start phase mod 1,
duration) and ``dt`` [T] its length.  U, V [λ/T], Ω [rad/T], P [μλ²/T²].

Which fidelity implements it where:

| fidelity | rows | model | module |
|---|---|---|---|
| surrogate, rft, bem, fsi (height mode) | 1 | ``AxisModel`` over ``SurrogateBackend`` / ``SolverBackend`` | backends.py |
| transient, quasistatic, fsi (stiffness modes) | 1 | ``AxisModel`` over ``TableHairBackend`` / ``FSILoopBackend`` | backends.py |
| surrogate, bem (height mode) | 2 | ``SurrogateModel``, ``BEMModel`` | steer_model.py |
| quasistatic (stiffness mode) | 2 | ``RowStiffnessModel`` (the channel stiffness model) | stiff_model.py |
| fsi (stiffness mode) | 2 | ``FSIPoseModel`` (FlexibleFSI in the channel, the pose held over a control step) | fsi_pose_model.py |

The hot paths keep their compiled or closure forms of the same arithmetic:
``AxisModel.axis_fns`` (one closure per substep phase, H, lnFm -> (U, P):
on the axis V and Ω vanish) and, for the 2-D surrogate, the numba kernels
of ``kernels_2d`` on the model's tables (``kernels_2d.model_args``);
``tests/envs/test_models.py`` checks each against ``substep``.

``pose_model`` is the 2-D tasks' plug-in point: a model per
(action_mode, fidelity).  ``"both"`` has none: the channel stiffness model
holds one hair height (H* = 1/8), so heights and rigidities cannot be
switched together in 2-D.
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class SwimmerModel(Protocol):
    """The interface (module docstring)."""

    fidelity: str  # its rung on the fidelity ladder
    rows: int  # 1: tied rows on the channel's axis; 2: per row, at any pose
    flexible: bool  # answers the material's ln Fm (a hidden hair state)

    def start(self, H, lnFm, pose) -> None: ...

    def substep(self, H, lnFm, pose, key: tuple, dt: float) -> tuple: ...

    def get_hidden(self) -> Any: ...

    def set_hidden(self, state) -> None: ...

    def hidden(self) -> dict: ...

    def diagnostics(self) -> dict: ...

    def stats(self) -> dict: ...


class AxisModel:
    """A 1-D backend (``backends.py``) behind ``SwimmerModel``: the swimmer
    with tied rows on the channel's axis, V = Ω = 0.  ``backend`` is kept
    (the envs, agents and tests reach its tables and counters)."""

    rows = 1

    def __init__(self, backend):
        self.backend = backend
        self.fidelity = backend.fidelity
        self.flexible = hasattr(backend, "start")  # TableHairBackend, FSILoopBackend
        self.fixed = backend.fixed
        # the backend's own methods where they answer as the interface does (no wrapper on the env's step path)
        self.diagnostics, self.stats = backend.diagnostics, backend.stats
        if self.flexible:
            self.get_hidden, self.set_hidden, self.hidden = backend.get_hidden, backend.set_hidden, backend.hidden

    def start(self, H, lnFm, pose=(0.0, 0.0)) -> None:
        if self.flexible:
            self.backend.start(H, lnFm)

    def substep(self, H, lnFm, pose, key: tuple, dt: float) -> tuple:
        if self.flexible:
            U, P = self.backend.substep(H, lnFm, key, dt)
        else:
            U, P = self.backend.rates(H, key)
        return U, 0.0, 0.0, P

    def axis_fns(self, keys: list, dt: float) -> list:
        """The hot path: per phase interval of ``keys``, a function
        (H, lnFm) -> (U, P), the arithmetic of ``substep`` (lnFm unused for
        rigid hairs)."""
        b = self.backend
        if self.flexible:
            # through ``backend.substep`` at each call: the fidelity scripts and tests wrap it on the instance
            return [_bound_substep(b, k, dt) for k in keys]
        return [b.rate_fn(k) for k in keys]

    def get_hidden(self):
        return self.backend.get_hidden() if self.flexible else None

    def set_hidden(self, state) -> None:
        if self.flexible:
            self.backend.set_hidden(state)
        elif state is not None:
            raise ValueError(f"a model of rigid hairs ({self.fidelity}) has no hidden state to set")

    def hidden(self) -> dict:
        return self.backend.hidden() if self.flexible else {}

    def diagnostics(self) -> dict:
        return self.backend.diagnostics()

    def stats(self) -> dict:
        return self.backend.stats()


def _bound_substep(b, key, dt):
    return lambda H, lnFm: b.substep(H, lnFm, key, dt)


# the 2-D tasks' models: (action_mode, fidelity) -> factory(**kwargs) of a rows=2 SwimmerModel
POSE_MODELS: dict = {}


def _register_pose_models() -> None:
    from .steer_model import BEMModel, SurrogateModel

    POSE_MODELS[("height", "surrogate")] = lambda bem_dH, bem_dy, bem_dtheta, **kw: SurrogateModel(**kw)
    POSE_MODELS[("height", "bem")] = lambda bem_dH, bem_dy, bem_dtheta, **kw: BEMModel(
        dH=bem_dH, dy=bem_dy, dtheta=bem_dtheta, **kw)
    from .stiff_model import RowStiffnessModel

    POSE_MODELS[("stiffness", "quasistatic")] = lambda bem_dH, bem_dy, bem_dtheta, **kw: RowStiffnessModel(**kw)
    from .fsi_pose_model import FSIPoseModel

    POSE_MODELS[("stiffness", "fsi")] = lambda bem_dH, bem_dy, bem_dtheta, **kw: FSIPoseModel(**kw)


BOTH_2D_MESSAGE = ("action_mode='both': the 2-D tasks (Navigate, Transit) switch heights (action_mode='height') or "
                   "rigidities at the fixed height H = 1/8 (action_mode='stiffness'), not both: the channel stiffness "
                   "model (flagenv.fidelity.channel_stiffness) holds H = 1/8 only. Both together run on the 1-D ids "
                   "(flagenv/Reach-v0, flagenv/Shuttle-v0)")


def pose_model(action_mode: str, fidelity: str, **kwargs):
    """The 2-D tasks' model for ``action_mode`` at ``fidelity``; a ValueError
    naming what is missing where none is plugged in."""
    if not POSE_MODELS:
        _register_pose_models()
    f = POSE_MODELS.get((action_mode, fidelity))
    if f is not None:
        return f(**kwargs)
    if action_mode == "both":
        raise ValueError(BOTH_2D_MESSAGE)
    modes = sorted({m for m, _ in POSE_MODELS})
    if action_mode not in modes:
        raise ValueError(f"action_mode={action_mode!r} is not one of {tuple(modes)} (the 2-D tasks)")
    fids = sorted(f for m, f in POSE_MODELS if m == action_mode)
    hint = ""
    if action_mode == "stiffness" and fidelity in ("surrogate", "bem"):
        hint = f": fidelity {fidelity!r} has rigid hairs, no rigidity to switch"
    elif action_mode == "height" and fidelity == "quasistatic":
        hint = ": 'quasistatic' is the stiffness mode's model of elastic rows"
    raise ValueError(f"fidelity={fidelity!r} is not one of {tuple(fids)} (the 2-D tasks, action_mode="
                     f"{action_mode!r}){hint}")


__all__ = ["SwimmerModel", "AxisModel", "POSE_MODELS", "pose_model", "BOTH_2D_MESSAGE"]
