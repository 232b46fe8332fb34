"""Gymnasium environments: steer the swimmer along a channel by switching its
mastigonemes.  Importing this package needs gymnasium; ``import flagenv``
registers the ids below when gymnasium is installed.

| id | task | action space | observation |
|---|---|---|---|
| ``flagenv/Reach-v0`` | reach a station and hold | ``Discrete(5)`` | ``Box(5,)`` |
| ``flagenv/ReachContinuous-v0`` | reach a station and hold | ``Box(-1, 1, (1,))`` | ``Box(5,)`` |
| ``flagenv/Shuttle-v0`` | carry cargo A → B | ``Discrete(5)`` | ``Box(5,)`` |
| ``flagenv/ShuttleContinuous-v0`` | carry cargo A → B | ``Box(-1, 1, (1,))`` | ``Box(5,)`` |
| ``flagenv/Navigate-v0`` | 2-D: reach a point in the channel and hold | ``MultiDiscrete([3, 3])`` (rows) | ``Box(13,)`` |
| ``flagenv/NavigateContinuous-v0`` | same | ``Box(-1, 1, (2,))`` | ``Box(13,)`` |
| ``flagenv/Transit-v0`` | 2-D: cross the channel against a flow | ``MultiDiscrete([3, 3])`` | ``Box(14,)`` |
| ``flagenv/TransitContinuous-v0`` | same | ``Box(-1, 1, (2,))`` | ``Box(14,)`` |

Every id also takes ``action_mode="stiffness"`` (``Discrete(n)`` / ``Box(1,)``,
Fm on a log scale at fixed H) and ``action_mode="both"`` (``MultiDiscrete([n,
n])`` / ``Box(2,)``: height and the material's rigidity), with the fidelities
``transient`` (default), ``quasistatic`` and ``fsi``; see docs/envs.md.
"""
from .base import EnvSolverError, SwimmerChannelEnv
from .reach import ReachEnv
from .registration import ENV_IDS, ENV_IDS_2D, register_envs
from .shuttle import ShuttleEnv

__all__ = ["SwimmerChannelEnv", "ReachEnv", "ShuttleEnv", "EnvSolverError", "ENV_IDS", "ENV_IDS_2D", "register_envs"]
