"""The typed result of one controller tick."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SolveResult", "LevelReport"]


@dataclass
class LevelReport:
    """One priority level of the cascade: its solver outcome.

    ``retried``: the level's solvers failed and the regularised retry (the controller's
    ``retry_regularization``) was tried, whatever it gave (``found`` says that).
    """

    level: int
    found: bool
    status: str
    solve_time: float
    iterations: int
    retried: bool = False


@dataclass
class SolveResult:
    """What a tick produced.

    Attributes:
        found: the first priority level was solved; ``tau`` comes from the QP. When False,
            ``tau`` is the safe fallback (gravity compensation plus joint damping) and
            ``status`` says why.
        status: ``"solved"``, or what failed.
        tau: actuated joint torques (na,) [N·m or N], always finite.
        qdd: generalized accelerations (nv,) (inverse dynamics), or ``None``.
        v: velocity command (nv,) (velocity IK), or ``None``.
        forces: contact name -> force variables (world frame for points/corners, contact frame
            for a surface wrench) [N, N·m]: the force of the environment on the robot.
        solve_time: total solver time of the tick over all levels [s].
        tick_time: time of the whole tick (update, assembly, solve) [s].
        residuals: task name -> ``‖A x − b‖`` of its rows at the solution.
        levels: per-level solver reports.
        fallback: the fallback torque was used.
        retried: a level of this tick was solved only by the regularised retry.
    """

    found: bool
    status: str
    tau: np.ndarray
    qdd: np.ndarray | None = None
    v: np.ndarray | None = None
    forces: dict[str, np.ndarray] = field(default_factory=dict)
    solve_time: float = 0.0
    tick_time: float = 0.0
    residuals: dict[str, float] = field(default_factory=dict)
    levels: list[LevelReport] = field(default_factory=list)
    fallback: bool = False
    x: np.ndarray | None = None

    @property
    def retried(self) -> bool:
        return any(lv.retried and lv.found for lv in self.levels)
