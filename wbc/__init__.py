"""wbc: optimization-based whole-body control.

Every control tick, tasks and constraints are assembled into one quadratic program, solved,
and turned into joint torques.
"""

from .errors import (
    InvalidFrame,
    InvalidInput,
    InvalidJoint,
    InvalidShape,
    ModelNotFound,
    SolverNotFound,
    StructureError,
    WbcError,
)
from .robot import RobotModel

__version__ = "0.1.0"

__all__ = [
    "InvalidFrame",
    "InvalidInput",
    "InvalidJoint",
    "InvalidShape",
    "ModelNotFound",
    "RobotModel",
    "SolverNotFound",
    "StructureError",
    "WbcError",
]
