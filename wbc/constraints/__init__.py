"""Constraints (level 0 of the QP): one per file."""

from .base import Constraint
from .contact import ContactConstraints
from .dynamics import FloatingBaseDynamics
from .joint_limits import JointLimits
from .torque_limits import TorqueLimits
from .zmp import ZmpConstraint, convex_hull_2d

__all__ = [
    "Constraint",
    "ContactConstraints",
    "FloatingBaseDynamics",
    "JointLimits",
    "TorqueLimits",
    "ZmpConstraint",
    "convex_hull_2d",
]
