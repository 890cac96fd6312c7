"""Contacts: where the environment (or an object) pushes on the robot.

A contact contributes force variables ``λ`` to the decision vector. ``λ`` is the force the
environment applies **on the robot**, and enters the dynamics as ``J_cᵀ λ``.

* :class:`PointContact`: a 3-D force at a frame origin, expressed in the world frame.
* :class:`SurfaceContact`: a rectangle in the xy plane of a frame (its z axis is the normal),
  either as four corner point forces (``SurfaceModel.CORNERS``, 12 variables) or as one 6-D
  wrench in the frame (``SurfaceModel.WRENCH``) with centre-of-pressure bounds.

Each contact provides its Jacobian, its drift (for the rigid-contact acceleration constraint)
and its inequality rows (friction pyramid, normal-force bounds, CoP bounds) in its own
variables. A contact with ``rigid=False`` (a fingertip on a moving object) has forces but no
acceleration constraint.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import Enum

import numpy as np

from .errors import InvalidInput, InvalidShape
from .state import Reference, RobotState

__all__ = ["Contact", "PointContact", "SurfaceContact", "SurfaceModel", "friction_pyramid"]


def friction_pyramid(mu: float, facets: int) -> np.ndarray:
    """Rows ``F (facets, 3)`` of an inner pyramid of the cone ``‖f_t‖ ≤ μ f_n`` in the frame
    (t1, t2, n): ``F f ≤ 0``. The pyramid is inscribed (conservative): each facet is the
    tangent plane at the facet's middle angle scaled by ``cos(π / facets)``.
    """
    angles = 2.0 * np.pi * np.arange(facets) / facets
    mu_inner = mu * np.cos(np.pi / facets)
    rows = np.zeros((facets, 3))
    rows[:, 0] = np.cos(angles)
    rows[:, 1] = np.sin(angles)
    rows[:, 2] = -mu_inner
    return rows


def _tangent_basis(normal: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose columns are (t1, t2, n) for a unit normal n."""
    n = normal
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(helper, n)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return np.column_stack((t1, t2, n))


class Contact(ABC):
    """Base class. Subclasses set ``dim`` and implement the four ``*_rows`` / Jacobian methods.

    Args:
        name: unique name (used for the forces in the solve result).
        frame: Pinocchio frame name of the contact.
        mu: friction coefficient (> 0).
        friction_facets: number of facets of the friction pyramid (>= 3).
        min_normal_force: lower bound of the normal force [N] (> 0 for force closure).
        max_normal_force: upper bound of the normal force [N] (may be ``inf``).
        rigid: add the acceleration constraint ``J_c q̈ + J̇_c v = 0`` (a contact with the
            fixed environment). False for a contact on a moving object.
    """

    dim: int = 0

    def __init__(
        self,
        name: str,
        frame: str,
        *,
        mu: float = 0.7,
        friction_facets: int = 4,
        min_normal_force: float = 0.0,
        max_normal_force: float = np.inf,
        rigid: bool = True,
    ):
        if not (np.isfinite(mu) and mu > 0):
            raise InvalidInput(f"contact {name!r}: mu must be finite and > 0, got {mu}")
        if int(friction_facets) != friction_facets or friction_facets < 3:
            raise InvalidInput(
                f"contact {name!r}: friction_facets must be an integer >= 3, got {friction_facets}"
            )
        if not (min_normal_force >= 0.0 and max_normal_force > min_normal_force):
            raise InvalidInput(
                f"contact {name!r}: need 0 <= min_normal_force < max_normal_force, got "
                f"{min_normal_force} and {max_normal_force}"
            )
        self.name = name
        self.frame = frame
        self.mu = float(mu)
        self.friction_facets = int(friction_facets)
        self.min_normal_force = float(min_normal_force)
        self.max_normal_force = float(max_normal_force)
        self.rigid = bool(rigid)
        self._pyramid = friction_pyramid(self.mu, self.friction_facets)

    # subclasses ------------------------------------------------------------
    @abstractmethod
    def jacobian(self, state: RobotState) -> np.ndarray:
        """``J_c (dim, nv)``: the map from v to the contact velocity dual to λ."""

    @abstractmethod
    def drift(self, state: RobotState) -> np.ndarray:
        """``J̇_c v (dim,)``."""

    @property
    def n_motion(self) -> int:
        """Rows of the rigid-contact acceleration constraint."""
        return self.dim

    @property
    def uses_force_rows_for_motion(self) -> bool:
        """The rigid-contact constraint reuses the force Jacobian and its drift."""
        return self.rigid and self.n_motion == self.dim

    def motion_rows(self, state: RobotState) -> tuple[np.ndarray, np.ndarray]:
        """``(J_m, J̇_m v)`` of the acceleration constraint ``J_m q̈ + J̇_m v = 0``."""
        return self.jacobian(state), self.drift(state)

    @property
    @abstractmethod
    def n_inequalities(self) -> int:
        """Number of inequality rows on this contact's force variables."""

    @abstractmethod
    def inequality_rows(
        self, state: RobotState, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ):
        """Fill ``lower <= C λ <= upper`` in place; C is (n_inequalities, dim)."""

    @abstractmethod
    def normal_forces(self, forces: np.ndarray, state: RobotState) -> np.ndarray:
        """Normal component(s) [N] of a solution's forces for this contact."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, frame={self.frame!r}, mu={self.mu})"


class PointContact(Contact):
    """A point contact: a 3-D force ``λ (3,)`` in the world frame at the frame origin.

    Args:
        normal: contact normal in the world frame (3,), pointing from the environment into the
            robot (the direction the environment pushes). Change it per tick with
            :meth:`set_normal` (e.g. a fingertip on a rotating cube face).
        surface_offset: distance [m] from the frame origin to the contact point along
            ``−normal`` (the radius of a spherical fingertip whose frame is at its centre).
            The force acts at that point: Jacobian, drift and grasp matrix use it.
        (others): see :class:`Contact`.
    """

    dim = 3

    def __init__(
        self,
        name: str,
        frame: str,
        *,
        normal=(0.0, 0.0, 1.0),
        surface_offset: float = 0.0,
        **kwargs,
    ):
        super().__init__(name, frame, **kwargs)
        if not (np.isfinite(surface_offset) and surface_offset >= 0):
            raise InvalidInput(
                f"contact {name!r}: surface_offset must be >= 0 [m], got {surface_offset}"
            )
        self.surface_offset = float(surface_offset)
        self.set_normal(normal)

    def set_normal(self, normal) -> None:
        """Set the world-frame contact normal (3,); it is normalised, and must not be zero."""
        n = np.asarray(normal, dtype=float)
        if n.shape != (3,):
            raise InvalidShape(f"contact {self.name!r} normal", n.shape, (3,))
        norm = np.linalg.norm(n)
        if not (np.isfinite(norm) and norm > 1e-9):
            raise InvalidInput(f"contact {self.name!r}: normal must be a non-zero vector, got {n}")
        self.normal = n / norm
        self._basis = _tangent_basis(self.normal)
        self._facets_world = self._pyramid @ self._basis.T  # (facets, 3), fixed per normal

    def position(self, state) -> np.ndarray:
        """World position (3,) [m] of the contact point."""
        p = state.position(self.frame)
        return p - self.surface_offset * self.normal if self.surface_offset else p

    def jacobian(self, state):
        J = state.jacobian(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        if not self.surface_offset:
            return J[:3]
        r = -self.surface_offset * self.normal  # frame origin -> contact point
        return J[:3] - _skew(r) @ J[3:]

    def drift(self, state):
        a = state.drift(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        if not self.surface_offset:
            return a[:3]
        r = -self.surface_offset * self.normal
        w = state.velocity(self.frame, Reference.LOCAL_WORLD_ALIGNED)[3:]
        return a[:3] + np.cross(a[3:], r) + np.cross(w, np.cross(w, r))

    @property
    def n_inequalities(self) -> int:
        return self.friction_facets + 1

    def inequality_rows(self, state, C, lower, upper):
        k = self.friction_facets
        # friction facets in (t1, t2, n) coordinates, rotated into the world: F Rᵀ λ <= 0
        C[:k] = self._facets_world
        lower[:k] = -np.inf
        upper[:k] = 0.0
        C[k] = self.normal
        lower[k] = self.min_normal_force
        upper[k] = self.max_normal_force

    def normal_forces(self, forces, state):
        return np.array([forces @ self.normal])

    def world_force_map(self, state) -> tuple[np.ndarray, np.ndarray]:
        """``(Φ_f (3, 3), Φ_τ (3, 3))``: λ -> force on the robot and its moment about the origin."""
        return np.eye(3), _skew(self.position(state))


class SurfaceModel(Enum):
    """How a rectangular contact is represented in the QP."""

    CORNERS = "corners"  #: four 3-D point forces at the corners (world frame)
    WRENCH = "wrench"  #: one 6-D wrench [f; τ] in the contact frame, CoP bounds


class SurfaceContact(Contact):
    """A flat rectangular contact (a foot sole), normal = the frame's z axis.

    Args:
        half_length: half size along the frame's x axis [m].
        half_width: half size along the frame's y axis [m].
        model: :class:`SurfaceModel` (corner forces or one wrench).
        (others): see :class:`Contact`. Force bounds apply to each corner (CORNERS) or to the
            total normal force (WRENCH).
    """

    def __init__(
        self,
        name: str,
        frame: str,
        *,
        half_length: float,
        half_width: float,
        model: SurfaceModel = SurfaceModel.CORNERS,
        **kwargs,
    ):
        super().__init__(name, frame, **kwargs)
        if not isinstance(model, SurfaceModel):
            raise InvalidInput(
                f"contact {name!r}: model must be a SurfaceModel, one of "
                f"{[m.name for m in SurfaceModel]}, got {model!r}"
            )
        if not (half_length > 0 and half_width > 0):
            raise InvalidInput(
                f"contact {name!r}: half_length and half_width must be > 0 [m], got "
                f"{half_length} and {half_width}"
            )
        self.half_length = float(half_length)
        self.half_width = float(half_width)
        self.model = model
        self.dim = 12 if model is SurfaceModel.CORNERS else 6
        #: corner positions in the contact frame (4, 3)
        self.corners_local = np.array(
            [
                [sx * half_length, sy * half_width, 0.0]
                for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))
            ]
        )
        skews = np.zeros((4, 3, 3))  # [c_i]× of the corners in the contact frame
        c = self.corners_local
        skews[:, 0, 1], skews[:, 0, 2] = -c[:, 2], c[:, 1]
        skews[:, 1, 0], skews[:, 1, 2] = c[:, 2], -c[:, 0]
        skews[:, 2, 0], skews[:, 2, 1] = -c[:, 1], c[:, 0]
        self._corner_skews = skews.reshape(12, 3)

    @property
    def n_motion(self) -> int:
        return 6

    def motion_rows(self, state):
        """The contact frame's 6-D acceleration is zero. (Zero acceleration at all four corners
        is inconsistent when the foot has any angular velocity: the centripetal terms
        ``ω × (ω × r)`` are not a rigid acceleration field.)"""
        if self.model is SurfaceModel.WRENCH:
            return self.jacobian(state), self.drift(state)
        ref = Reference.LOCAL_WORLD_ALIGNED
        return state.jacobian(self.frame, ref), state.drift(self.frame, ref)

    def _corner_offsets_world(self, state) -> np.ndarray:
        return self.corners_local @ state.rotation(self.frame).T  # (4, 3)

    def jacobian(self, state):
        if self.model is SurfaceModel.WRENCH:
            return state.jacobian(self.frame, Reference.LOCAL)
        J = state.jacobian(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        R = state.rotation(self.frame)
        # velocity of corner p_i = o + R c_i:  v_o − [R c_i]× ω = v_o − R [c_i]× Rᵀ ω
        lever = np.matmul(R, (self._corner_skews @ (R.T @ J[3:])).reshape(4, 3, -1))
        out = np.empty((4, 3, J.shape[1]))
        out[:] = J[:3]
        out -= lever
        return out.reshape(12, -1)

    def drift(self, state):
        if self.model is SurfaceModel.WRENCH:
            return state.drift(self.frame, Reference.LOCAL)
        a = state.drift(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        w = state.velocity(self.frame, Reference.LOCAL_WORLD_ALIGNED)[3:]
        r = self._corner_offsets_world(state)
        # classical acceleration of p = o + r: a_o + α × r + ω × (ω × r)
        acc = a[:3] + np.cross(a[3:], r) + np.cross(w, np.cross(w, r))
        return acc.reshape(-1)

    @property
    def n_inequalities(self) -> int:
        if self.model is SurfaceModel.CORNERS:
            return 4 * (self.friction_facets + 1)
        return self.friction_facets + 1 + 4

    def inequality_rows(self, state, C, lower, upper):
        k = self.friction_facets
        if self.model is SurfaceModel.CORNERS:
            R = state.rotation(self.frame)  # world_from_contact: (t1, t2, n) = columns
            block = np.empty((k + 1, 3))
            np.matmul(self._pyramid, R.T, out=block[:k])
            block[k] = R[:, 2]
            blocks = C.reshape(4, k + 1, 4, 3)  # one (k+1, 3) block per corner on the diagonal
            for i in range(4):
                blocks[i, :, i, :] = block
            lo = lower.reshape(4, k + 1)
            up = upper.reshape(4, k + 1)
            lo[:, :k] = -np.inf
            up[:, :k] = 0.0
            lo[:, k] = self.min_normal_force
            up[:, k] = self.max_normal_force
            return
        # wrench [fx fy fz τx τy τz] in the contact frame
        C[:] = 0.0
        C[:k, :3] = self._pyramid
        lower[:k], upper[:k] = -np.inf, 0.0
        C[k, 2] = 1.0
        lower[k], upper[k] = self.min_normal_force, self.max_normal_force
        # CoP inside the rectangle: |τx| <= Y fz, |τy| <= X fz
        X, Y = self.half_length, self.half_width
        C[k + 1, [3, 2]] = (1.0, -Y)
        C[k + 2, [3, 2]] = (-1.0, -Y)
        C[k + 3, [4, 2]] = (1.0, -X)
        C[k + 4, [4, 2]] = (-1.0, -X)
        lower[k + 1 : k + 5], upper[k + 1 : k + 5] = -np.inf, 0.0

    def normal_forces(self, forces, state):
        if self.model is SurfaceModel.WRENCH:
            return np.array([forces[2]])
        n = state.rotation(self.frame)[:, 2]
        return forces.reshape(4, 3) @ n

    def world_force_map(self, state) -> tuple[np.ndarray, np.ndarray]:
        """Linear maps ``(Φ_f (3, dim), Φ_τ (3, dim))`` from λ to the total force on the robot and
        its moment about the world origin (used by the ZMP constraint)."""
        R = state.rotation(self.frame)
        p = state.position(self.frame)
        if self.model is SurfaceModel.WRENCH:
            Phi_f = np.zeros((3, 6))
            Phi_f[:, :3] = R
            Phi_t = np.zeros((3, 6))
            Phi_t[:, :3] = _skew(p) @ R
            Phi_t[:, 3:] = R
            return Phi_f, Phi_t
        Phi_f = np.tile(np.eye(3), (1, 4))
        pts = p + self._corner_offsets_world(state)
        Phi_t = np.hstack([_skew(pt) for pt in pts])
        return Phi_f, Phi_t


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
