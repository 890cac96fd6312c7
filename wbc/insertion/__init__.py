"""The Franka Panda peg-in-hole system: 1 kHz impedance / hybrid controller, 10 Hz policies.

* :mod:`.system`: :class:`InsertionSystem` (plant with friction and force noise, QP controller
  with the peg-tip impedance task on level 1 and the posture on level 2), :class:`Command`,
  :class:`Observation`.
* :mod:`.policies`: PD / PID, variable stiffness, hybrid force-position, safe reset.
* :mod:`.episode`: start scenarios, insertion episodes, the reset run.
"""

from .episode import (
    SCENARIOS,
    EpisodeResult,
    home_pose,
    run_episode,
    run_reset,
    run_to_target,
    sample_start,
)
from .policies import (
    POLICIES,
    FixedGainPolicy,
    HoleGeometry,
    HybridPhase,
    HybridPolicy,
    Policy,
    ResetPolicy,
    VariableStiffnessPolicy,
    make_policy,
)
from .system import (
    CLEARANCES_MM,
    INTEGRAL_GAIN_MAX,
    PEG_SIZE_FOR_CLEARANCE_MM,
    STIFFNESS_MAX,
    Approach,
    Command,
    InsertionSystem,
    Observation,
)

__all__ = [
    "CLEARANCES_MM",
    "INTEGRAL_GAIN_MAX",
    "PEG_SIZE_FOR_CLEARANCE_MM",
    "POLICIES",
    "SCENARIOS",
    "STIFFNESS_MAX",
    "Approach",
    "Command",
    "EpisodeResult",
    "FixedGainPolicy",
    "HoleGeometry",
    "HybridPhase",
    "HybridPolicy",
    "InsertionSystem",
    "Observation",
    "Policy",
    "ResetPolicy",
    "VariableStiffnessPolicy",
    "home_pose",
    "make_policy",
    "run_episode",
    "run_reset",
    "run_to_target",
    "sample_start",
]
