"""The per-tick robot state: every Pinocchio term computed once per ``update(q, v)``.

:class:`RobotState` owns the Pinocchio ``Data``. ``update`` runs one dynamics pass
(``computeAllTerms``: placements, mass matrix, nonlinear effects, joint Jacobians, CoM and its
Jacobian) and one kinematic pass with zero acceleration (for the drifts ``J̇ v``). Frame
quantities that tasks ask for are computed on first request and cached until the next
``update``, so no term is computed twice in a tick.
"""

from __future__ import annotations

from enum import Enum

import numpy as np
import pinocchio as pin

from .errors import InvalidInput, InvalidShape
from .robot import RobotModel

__all__ = ["RobotState", "Reference"]


class Reference(Enum):
    """Frame in which a frame Jacobian or velocity is expressed (Pinocchio's three choices)."""

    WORLD = pin.ReferenceFrame.WORLD
    LOCAL = pin.ReferenceFrame.LOCAL
    LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


_PIN_REF = {r: r.value for r in Reference}


class RobotState:
    """Pinocchio terms of a robot at one configuration and velocity.

    Shapes: ``q (nq,)``, ``v (nv,)``, ``M (nv, nv)``, ``h (nv,)`` (Coriolis, centrifugal and
    gravity: ``M q̈ + h = τ``), frame Jacobians ``(6, nv)`` ordered [linear; angular].

    Args:
        robot: the controller's model.
    """

    def __init__(self, robot: RobotModel):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self._a0 = np.zeros(robot.nv)
        self._q = robot.neutral()
        self._v = np.zeros(robot.nv)
        # read-only views, made once: they follow every update
        self._q_ro = self._q.view()
        self._q_ro.flags.writeable = False
        self._v_ro = self._v.view()
        self._v_ro.flags.writeable = False
        self.t = 0.0
        self._jac: dict[tuple[int, pin.ReferenceFrame], np.ndarray] = {}
        self._drift: dict[tuple[int, pin.ReferenceFrame], np.ndarray] = {}
        self._placement: dict[int, pin.SE3] = {}
        self._cache: dict[str, object] = {}
        self.n_updates = 0
        # Pinocchio >= 3.? fills both triangles of M in computeAllTerms; older versions only the
        # upper one. Check once on a random state instead of symmetrising every tick.
        rng = np.random.default_rng(0)
        q_test = robot.random_configuration(rng)
        self.data.M[:] = 0.0
        pin.computeAllTerms(self.model, self.data, q_test, rng.normal(size=robot.nv))
        self._full_M = bool(np.array_equal(self.data.M, self.data.M.T))
        self.update(self._q, self._v)

    # ------------------------------------------------------------------ the one pass
    def update(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> None:
        """Recompute every term at (q, v). t [s] is the time stamp given to task controllers."""
        if q.shape != self._q.shape:
            raise InvalidShape("q", q.shape, (self.robot.nq,))
        if v.shape != self._v.shape:
            raise InvalidShape("v", v.shape, (self.robot.nv,))
        self._q[:] = q
        self._v[:] = v
        if not np.isfinite(self._q.sum() + self._v.sum()):  # one reduction for both
            raise InvalidInput(f"state has non-finite entries: q={q}, v={v}")
        self.t = float(t)
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, self._q, self._v)
        # second kinematic pass with q̈ = 0: joint accelerations become the drifts J̇ v
        pin.forwardKinematics(model, data, self._q, self._v, self._a0)
        pin.updateFramePlacements(model, data)
        self._jac.clear()
        self._drift.clear()
        self._placement.clear()
        self._cache.clear()
        self.n_updates += 1

    # ------------------------------------------------------------------ whole-body terms
    @property
    def q(self) -> np.ndarray:
        """Configuration (nq,), read-only view."""
        return self._q_ro

    @property
    def v(self) -> np.ndarray:
        """Generalized velocity (nv,), read-only view."""
        return self._v_ro

    @property
    def M(self) -> np.ndarray:
        """Joint-space mass matrix (nv, nv), symmetric."""
        if self._full_M:
            return self.data.M
        M = self._cache.get("M")
        if M is None:
            M = np.triu(self.data.M) + np.triu(self.data.M, 1).T
            self._cache["M"] = M
        return M  # type: ignore[return-value]

    @property
    def M_inv(self) -> np.ndarray:
        """Inverse mass matrix (nv, nv)."""
        Mi = self._cache.get("M_inv")
        if Mi is None:
            Mi = np.linalg.inv(self.M)
            self._cache["M_inv"] = Mi
        return Mi  # type: ignore[return-value]

    @property
    def h(self) -> np.ndarray:
        """Nonlinear effects (nv,): Coriolis, centrifugal and gravity, ``M q̈ + h = τ``."""
        return self.data.nle

    @property
    def gravity(self) -> np.ndarray:
        """Generalized gravity (nv,) [N·m or N]."""
        g = self._cache.get("g")
        if g is None:
            g = pin.computeGeneralizedGravity(self.model, self.data, self._q).copy()
            self._cache["g"] = g
        return g  # type: ignore[return-value]

    @property
    def coriolis(self) -> np.ndarray:
        """Coriolis and centrifugal terms (nv,): ``h − gravity``."""
        return self.h - self.gravity

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return float(self.data.mass[0])

    @property
    def com(self) -> np.ndarray:
        """Centre of mass in the world frame (3,) [m]."""
        return self.data.com[0]

    @property
    def com_velocity(self) -> np.ndarray:
        """CoM velocity (3,) [m/s]."""
        return self.data.vcom[0]

    @property
    def com_jacobian(self) -> np.ndarray:
        """CoM Jacobian (3, nv)."""
        return self.data.Jcom

    @property
    def com_drift(self) -> np.ndarray:
        """CoM acceleration at q̈ = 0 (3,) [m/s²]: ``J̇_com v``."""
        d = self._cache.get("com_drift")
        if d is None:
            d = self.centroidal_drift[:3] / self.mass
            self._cache["com_drift"] = d
        return d  # type: ignore[return-value]

    @property
    def centroidal_matrix(self) -> np.ndarray:
        """Centroidal momentum matrix A_g (6, nv): ``h_g = A_g v`` = [linear; angular] about the CoM."""
        self._centroidal()
        return self._cache["Ag"]  # type: ignore[return-value]

    @property
    def centroidal_drift(self) -> np.ndarray:
        """Rate of centroidal momentum at q̈ = 0 (6,): ``Ȧ_g v``."""
        self._centroidal()
        return self._cache["dAg_v"]  # type: ignore[return-value]

    def _centroidal(self) -> None:
        if "Ag" in self._cache:
            return
        # computes Ag, dAg, hg (data.com, Jcom untouched); dhg = dAg v at zero acceleration
        pin.computeCentroidalMapTimeVariation(self.model, self.data, self._q, self._v)
        self._cache["Ag"] = self.data.Ag.copy()
        self._cache["dAg_v"] = self.data.dAg @ self._v

    # ------------------------------------------------------------------ frames
    def placement(self, frame: str | int) -> pin.SE3:
        """Pose of a frame in the world (``transform_frame_to_world``)."""
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        pose = self._placement.get(fid)
        if pose is None:
            pose = self.data.oMf[fid]
            self._placement[fid] = pose
        return pose

    def position(self, frame: str | int) -> np.ndarray:
        """Frame origin in the world (3,) [m]."""
        return self.placement(frame).translation

    def rotation(self, frame: str | int) -> np.ndarray:
        """Frame orientation in the world (3, 3)."""
        return self.placement(frame).rotation

    def jacobian(
        self, frame: str | int, reference: Reference = Reference.LOCAL_WORLD_ALIGNED
    ) -> np.ndarray:
        """Frame Jacobian (6, nv), [linear; angular], expressed in ``reference``."""
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        key = (fid, reference)
        J = self._jac.get(key)
        if J is None:
            J = pin.getFrameJacobian(self.model, self.data, fid, _PIN_REF[reference])
            self._jac[key] = J
        return J

    def drift(
        self, frame: str | int, reference: Reference = Reference.LOCAL_WORLD_ALIGNED
    ) -> np.ndarray:
        """Frame acceleration at q̈ = 0 (6,): ``J̇ v`` with the classical (not spatial) linear part."""
        fid = frame if isinstance(frame, int) else self.robot.frame_id(frame)
        key = (fid, reference)
        a = self._drift.get(key)
        if a is None:
            a = pin.getFrameClassicalAcceleration(
                self.model, self.data, fid, _PIN_REF[reference]
            ).vector
            self._drift[key] = a
        return a

    def velocity(
        self, frame: str | int, reference: Reference = Reference.LOCAL_WORLD_ALIGNED
    ) -> np.ndarray:
        """Frame twist (6,) [m/s; rad/s] in ``reference``: ``J v``."""
        return self.jacobian(frame, reference) @ self._v
