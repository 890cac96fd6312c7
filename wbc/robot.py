"""Robot description loading: a Pinocchio model with names, limits and base type.

:class:`RobotModel` is the controller's model of a robot. It wraps a ``pin.Model`` that is
never modified after construction, and keeps the actuated joints, their limits and the frame
names so that everything else in wbc can address them by name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import InvalidFrame, InvalidInput, InvalidJoint, ModelNotFound

__all__ = ["RobotModel"]


class RobotModel:
    """A Pinocchio model plus the bookkeeping the controller needs.

    Joints are 1-DoF revolute or prismatic joints, optionally below a free-flyer root.
    With a floating base, ``q = [x, y, z, qx, qy, qz, qw, q_joints]`` and
    ``v = [v_base_local (6), v_joints]`` (Pinocchio's convention: base twist in the base frame).

    Args:
        model: the Pinocchio model. It is copied; the copy is never modified.
        floating_base: whether joint 1 is a free flyer.
        name: a human-readable name.
    """

    def __init__(self, model: pin.Model, *, name: str = "robot"):
        self.model = model.copy()
        self.name = name
        self.floating_base = (
            model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
        )
        first = 2 if self.floating_base else 1
        names = list(self.model.names)[first:]
        for j in range(first, self.model.njoints):
            if self.model.joints[j].nv != 1:
                raise InvalidInput(
                    f"joint {self.model.names[j]!r} ({self.model.joints[j].shortname()}) has "
                    f"{self.model.joints[j].nv} DoF; wbc supports 1-DoF joints below an optional "
                    "free-flyer root"
                )
        self.joint_names: list[str] = names
        #: index of each actuated joint in v (and in q, shifted by 1 for a floating base)
        self._v_index = {n: self.model.joints[self.model.getJointId(n)].idx_v for n in names}
        self._q_index = {n: self.model.joints[self.model.getJointId(n)].idx_q for n in names}
        self.actuated_q = np.array([self._q_index[n] for n in names], dtype=int)
        self.actuated_v = np.array([self._v_index[n] for n in names], dtype=int)
        # 1-DoF joints below an optional free flyer are stored contiguously: slices (views,
        # no copies) address them in the hot path
        first_q = 7 if self.floating_base else 0
        first_v = 6 if self.floating_base else 0
        self.q_joints = slice(first_q, first_q + len(names))
        self.v_joints = slice(first_v, first_v + len(names))
        if not (
            np.array_equal(self.actuated_q, np.arange(first_q, first_q + len(names)))
            and np.array_equal(self.actuated_v, np.arange(first_v, first_v + len(names)))
        ):
            raise InvalidInput(f"unexpected joint layout in {name!r}: {self.actuated_q}")
        self.position_lower = self.model.lowerPositionLimit[self.actuated_q].copy()
        self.position_upper = self.model.upperPositionLimit[self.actuated_q].copy()
        self.velocity_limit = self.model.velocityLimit[self.actuated_v].copy()
        self.effort_limit = self.model.effortLimit[self.actuated_v].copy()
        self._frames = {f.name: i for i, f in enumerate(self.model.frames)}

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        floating_base: bool = False,
        package_dirs: Sequence[str | Path] = (),
        locked_joints: Mapping[str, float] | None = None,
        name: str | None = None,
    ) -> RobotModel:
        """Load a URDF.

        Args:
            path: the URDF file.
            floating_base: add a free-flyer root joint named ``root_joint``.
            package_dirs: folders in which ``package://`` URIs are resolved (only needed for
                geometry; the kinematic and inertial model does not read meshes).
            locked_joints: joints to remove from the model, with the position [rad or m] at
                which each is locked (e.g. the Panda's fingers).
            name: name of the robot (default: the file's stem).
        """
        path = Path(path)
        if not path.is_file():
            raise ModelNotFound(f"URDF file not found: {str(path)!r}")
        if floating_base:
            model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromUrdf(str(path))
        robot = cls(model, name=name or path.stem)
        if locked_joints:
            robot = robot.locked(locked_joints)
        return robot

    @classmethod
    def from_mjcf(cls, path: str | Path, *, name: str | None = None) -> RobotModel:
        """Load an MJCF file (a ``<freejoint>`` at the root becomes a free flyer)."""
        path = Path(path)
        if not path.is_file():
            raise ModelNotFound(f"MJCF file not found: {str(path)!r}")
        model = pin.buildModelFromMJCF(str(path))
        return cls(model, name=name or path.stem)

    def locked(self, locked_joints: Mapping[str, float]) -> RobotModel:
        """A new model with the given joints fixed at the given positions."""
        q_ref = self.neutral()
        ids = []
        for joint, value in locked_joints.items():
            if joint not in self._q_index:
                raise InvalidJoint(joint, self.joint_names)
            q_ref[self._q_index[joint]] = float(value)
            ids.append(self.model.getJointId(joint))
        reduced = pin.buildReducedModel(self.model, ids, q_ref)
        return RobotModel(reduced, name=self.name)

    # ------------------------------------------------------------------ sizes and names
    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def na(self) -> int:
        """Number of actuated joints (``nv - 6`` with a floating base)."""
        return len(self.joint_names)

    @property
    def frame_names(self) -> list[str]:
        return list(self._frames)

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``; raises :class:`InvalidFrame` listing the frames."""
        try:
            return self._frames[name]
        except KeyError:
            raise InvalidFrame(name, self._frames) from None

    def has_frame(self, name: str) -> bool:
        return name in self._frames

    def v_index(self, joint: str) -> int:
        """Index of an actuated joint in the velocity vector."""
        try:
            return self._v_index[joint]
        except KeyError:
            raise InvalidJoint(joint, self.joint_names) from None

    def q_index(self, joint: str) -> int:
        """Index of an actuated joint in the configuration vector."""
        try:
            return self._q_index[joint]
        except KeyError:
            raise InvalidJoint(joint, self.joint_names) from None

    def joint_vector(self, values: Mapping[str, float], default: float = 0.0) -> np.ndarray:
        """A per-actuated-joint array (na,) from a dict keyed by joint name."""
        out = np.full(self.na, float(default))
        order = {n: i for i, n in enumerate(self.joint_names)}
        for joint, value in values.items():
            if joint not in order:
                raise InvalidJoint(joint, self.joint_names)
            out[order[joint]] = float(value)
        return out

    def neutral(self) -> np.ndarray:
        """The neutral configuration (identity base orientation, zero joints clipped to limits)."""
        q = pin.neutral(self.model)
        lo, hi = self.position_lower, self.position_upper
        finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
        qa = q[self.actuated_q]
        qa[finite] = np.clip(qa[finite], lo[finite], hi[finite])
        q[self.actuated_q] = qa
        return q

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration with joints uniform within their (finite) limits, seeded by ``rng``."""
        q = self.neutral()
        lo, hi = self.position_lower.copy(), self.position_upper.copy()
        bad = ~(np.isfinite(lo) & np.isfinite(hi) & (hi > lo))
        lo[bad], hi[bad] = -np.pi, np.pi
        q[self.actuated_q] = rng.uniform(lo, hi)
        if self.floating_base:
            q[:3] = rng.uniform(-0.5, 0.5, 3)
            quat = rng.normal(size=4)
            q[3:7] = quat / np.linalg.norm(quat)
        return q

    def check_configuration(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Raise :class:`InvalidInput` unless q (nq,) and v (nv,) are finite and well shaped."""
        from .errors import InvalidShape

        if q.shape != (self.nq,):
            raise InvalidShape("q", q.shape, (self.nq,))
        if not np.all(np.isfinite(q)):
            raise InvalidInput(f"q has non-finite entries: {q}")
        if v is not None:
            if v.shape != (self.nv,):
                raise InvalidShape("v", v.shape, (self.nv,))
            if not np.all(np.isfinite(v)):
                raise InvalidInput(f"v has non-finite entries: {v}")

    def __repr__(self) -> str:
        base = "floating" if self.floating_base else "fixed"
        return f"RobotModel({self.name!r}, {base} base, nq={self.nq}, nv={self.nv}, na={self.na})"
