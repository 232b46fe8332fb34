"""flagenv.physics: the solver core.  Imports numpy and scipy only, never gymnasium."""
from .bem import CycleResult, PhaseResult, RigidBEM
from .fsi import FlexibleFSI, FSICycleResult
from .errors import ConvergenceError, NearContactError, SolverError
from .params import SwimmerParams

__all__ = [
    "SwimmerParams",
    "RigidBEM",
    "FlexibleFSI",
    "FSICycleResult",
    "PhaseResult",
    "CycleResult",
    "NearContactError",
    "SolverError",
    "ConvergenceError",
]
