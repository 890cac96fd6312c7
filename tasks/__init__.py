"""The task library (installed as ``wbc.tasks``): one task per file."""

from .base import ForceTask, MotionTask, Task
from .cartesian_impedance_task import CartesianImpedanceTask
from .com_task import ComTask
from .contact_force_task import ContactForceTask
from .frame_task import FrameTask
from .hybrid_force_position_task import HybridForcePositionTask
from .joint_task import JointTask
from .momentum_task import MomentumTask
from .object_wrench_task import ObjectWrenchTask
from .posture_task import PostureTask
from .relative_frame_task import RelativeFrameTask
from .squeeze_force_task import SqueezeForceTask
from .torque_task import TorqueTask
from .zmp_task import ZmpTask

__all__ = [
    "CartesianImpedanceTask",
    "ComTask",
    "ContactForceTask",
    "ForceTask",
    "FrameTask",
    "HybridForcePositionTask",
    "JointTask",
    "MomentumTask",
    "MotionTask",
    "ObjectWrenchTask",
    "PostureTask",
    "RelativeFrameTask",
    "SqueezeForceTask",
    "Task",
    "TorqueTask",
    "ZmpTask",
]
