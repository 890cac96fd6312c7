"""wbc: optimization-based whole-body control.

Every control tick, tasks and constraints are assembled into one quadratic program, solved,
and turned into joint torques.
"""

from .contacts import PointContact, SurfaceContact, SurfaceModel
from .control import PD, TaskController
from .controller import QpProblem, WholeBodyController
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
from .formulation import Formulation
from .result import SolveResult
from .robot import RobotModel
from .state import Reference, RobotState

__version__ = "0.1.0"

__all__ = [
    "InvalidFrame",
    "InvalidInput",
    "InvalidJoint",
    "InvalidShape",
    "ModelNotFound",
    "PD",
    "PointContact",
    "QpProblem",
    "Reference",
    "RobotModel",
    "RobotState",
    "SolveResult",
    "SurfaceContact",
    "SurfaceModel",
    "TaskController",
    "WholeBodyController",
    "Formulation",
    "SolverNotFound",
    "StructureError",
    "WbcError",
]
