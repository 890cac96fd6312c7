"""Fingertip reachability by the fingers' kinematics (damped least-squares IK).

:class:`FingerReach` runs a few damped least-squares iterations of one finger's three joints
(the controller's Pinocchio model, joint limits enforced by clipping) from a start
configuration toward a fingertip target, and reports how far the fingertip stays from it: a
target the finger reaches ends within a fraction of a millimetre, one out of its workspace
stays centimetres away. With an obstacle box (the object), a target whose IK posture runs
the finger's lower link into the box is unreachable too (residual ``inf``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput, InvalidShape

__all__ = [
    "FingerReach",
    "REACH_TOLERANCE_M",
    "LINK_RADIUS_M",
    "TIP_SHAFT_M",
    "SHAFT_MARGIN_M",
    "HOLD_TORQUE_SHARE",
]

#: a fingertip target is reachable when the IK ends within this of it [m]
REACH_TOLERANCE_M = 0.004
#: radius of the lower link around its axis (joint to tip centre) [m]
LINK_RADIUS_M = 0.012
_LINK_FROM_TIP_M = 0.025  # the link axis is checked from this far above the tip centre [m]
_LINK_SAMPLES = 12
#: the tip's collision capsule: its axis runs this far from the tip centre up the tip frame's
#: z axis (the plant's model, :mod:`models.trifinger`) [m]
TIP_SHAFT_M = 0.0115
#: the shaft's part outside the old touch sensor's 12 mm sphere (before a0cbdc6; the sensor
#: now covers the whole capsule, and the check is off by default): axis points this far and more
#: above the tip centre (a 10 mm capsule's surface there is >= 12 mm from the centre) [m]
_SHAFT_UNSENSED_FROM_M = 0.0066
_SHAFT_SAMPLES = 4
#: a posture is out of reach when the shaft's unsensed part comes this much closer to the
#: box than the tip radius [m]. Level-4 cuboid goals 60-79 (17 goals, 38 Into): the four
#: Into that timed out on an unfelt shaft contact were planned at -1.1 / -1.6 / -1.6 /
#: -2.8 mm, the felt ones at -1.1 mm and above (four below zero)
SHAFT_MARGIN_M = 0.001
#: with a holding force, a posture is out of reach when holding statically needs more than
#: this share of a joint's effort limit (its own weight and the force at the tip) [-]
HOLD_TORQUE_SHARE = 0.9


class FingerReach:
    """Reachability of fingertip targets for the three TriFinger fingers.

    Args:
        model: the Pinocchio model (9 joints, finger ``i`` owns joints ``3i .. 3i+2``).
        tip_frame_ids: the three fingertip frame ids.
        iterations: damped least-squares iterations per target.
        damping: the damping λ² of the least-squares step [m²].
        tip_radius_m: radius of the tip sphere and its capsule [m].

    Raises:
        InvalidInput: not 3 fingertip frames, a model that is not 9 joints, or a tip radius
            that is not positive.
    """

    def __init__(
        self,
        model,
        tip_frame_ids,
        *,
        iterations: int = 40,
        damping: float = 1e-4,
        tip_radius_m: float = 0.01,
    ):
        if not tip_radius_m > 0.0:
            raise InvalidInput(f"tip_radius_m must be > 0 [m], got {tip_radius_m!r}")
        if len(tip_frame_ids) != 3:
            raise InvalidInput(f"tip_frame_ids must be 3 frame ids, got {tip_frame_ids!r}")
        if model.nq != 9 or model.nv != 9:
            raise InvalidInput(f"expected a 9-joint TriFinger model, got nq={model.nq}")
        self.model = model
        self.data = model.createData()
        self.tip_frame_ids = list(tip_frame_ids)
        self.iterations = int(iterations)
        self.damping = float(damping)
        self.tip_radius_m = float(tip_radius_m)
        self.lower = model.lowerPositionLimit.copy()
        self.upper = model.upperPositionLimit.copy()
        self.effort_limit = model.effortLimit.copy()
        names = [f"finger_middle_to_lower_joint_{a}" for a in (0, 120, 240)]
        self.knee_frame_ids = [model.getFrameId(n) for n in names]
        if any(k >= model.nframes for k in self.knee_frame_ids):
            raise InvalidInput(f"the model has no lower-link joint frames {names}")

    def link_clearance(self, q: np.ndarray, finger: int, position, rotation, half_sizes) -> float:
        """Smallest distance [m] from the lower link's axis of ``finger`` (from the knee to
        ``_LINK_FROM_TIP_M`` above the tip centre) to a box at ``position`` (3,) [m] with
        ``rotation`` (3, 3) and ``half_sizes`` (3,) [m], at configuration ``q``."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        knee = self.data.oMf[self.knee_frame_ids[finger]].translation
        tip = self.data.oMf[self.tip_frame_ids[finger]].translation
        axis = knee - tip
        length = float(np.linalg.norm(axis))
        s = np.linspace(min(_LINK_FROM_TIP_M / max(length, 1e-9), 1.0), 1.0, _LINK_SAMPLES)
        points = tip + s[:, None] * axis
        local = (points - np.asarray(position, dtype=float)) @ np.asarray(rotation, dtype=float)
        outside = np.maximum(np.abs(local) - np.asarray(half_sizes, dtype=float), 0.0)
        return float(np.min(np.linalg.norm(outside, axis=1)))

    def shaft_clearance(self, q: np.ndarray, finger: int, position, rotation, half_sizes) -> float:
        """Smallest distance [m] from the unsensed part of the tip capsule's axis of
        ``finger`` (from :data:`_SHAFT_UNSENSED_FROM_M` to :data:`TIP_SHAFT_M` above the tip
        centre, along the tip frame's z axis) to a box at ``position`` (3,) [m] with
        ``rotation`` (3, 3) and ``half_sizes`` (3,) [m], at configuration ``q``. Below the tip
        radius, the capsule's side meets the box where the old 12 mm sensor sphere did not
        feel it."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        tip = self.data.oMf[self.tip_frame_ids[finger]]
        h = np.linspace(_SHAFT_UNSENSED_FROM_M, TIP_SHAFT_M, _SHAFT_SAMPLES)
        points = tip.translation + h[:, None] * tip.rotation[:, 2]
        local = (points - np.asarray(position, dtype=float)) @ np.asarray(rotation, dtype=float)
        outside = np.maximum(np.abs(local) - np.asarray(half_sizes, dtype=float), 0.0)
        return float(np.min(np.linalg.norm(outside, axis=1)))

    def holding_torque(self, q: np.ndarray, finger: int, force_on_tip: np.ndarray) -> np.ndarray:
        """(3,) joint torques [N·m] of ``finger`` that hold it still at ``q`` against gravity
        and ``force_on_tip`` (3,) [N] (world axes) acting on its tip centre: g(q) − Jᵀ F."""
        m, d = self.model, self.data
        q = np.asarray(q, dtype=float)
        gravity = pin.computeGeneralizedGravity(m, d, q)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        J = pin.getFrameJacobian(m, d, self.tip_frame_ids[finger], lwa)[
            :3, 3 * finger : 3 * finger + 3
        ]
        return gravity[3 * finger : 3 * finger + 3] - J.T @ np.asarray(force_on_tip, dtype=float)

    def solve(self, q0: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """IK of all three fingers at once (each finger on its own joints).

        Args:
            q0: (9,) start configuration [rad].
            targets: (3, 3) fingertip targets [m], world (row ``i``: finger ``i``).

        Returns:
            ``(q, residual)``: the (9,) configuration reached [rad] and the (3,) distance of
            each fingertip from its target there [m] (by forward kinematics).

        Raises:
            InvalidShape: q0 not (9,) or targets not (3, 3).
        """
        q = np.asarray(q0, dtype=float).copy()
        targets = np.asarray(targets, dtype=float)
        if q.shape != (9,):
            raise InvalidShape("q0 [rad]", q.shape, (9,))
        if targets.shape != (3, 3):
            raise InvalidShape("targets [m]", targets.shape, (3, 3))
        m, d = self.model, self.data
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        q = np.clip(q, self.lower, self.upper)
        for _ in range(self.iterations):
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            err = np.array(
                [targets[i] - d.oMf[f].translation for i, f in enumerate(self.tip_frame_ids)]
            )
            dq = np.zeros(9)
            for i, f in enumerate(self.tip_frame_ids):  # 3 fingers, 3x3 each
                J = pin.getFrameJacobian(m, d, f, lwa)[:3, 3 * i : 3 * i + 3]
                dq[3 * i : 3 * i + 3] = J.T @ np.linalg.solve(
                    J @ J.T + self.damping * np.eye(3), err[i]
                )
            q = np.clip(q + dq, self.lower, self.upper)
        pin.framesForwardKinematics(m, d, q)
        tips = np.array([d.oMf[f].translation for f in self.tip_frame_ids])
        return q, np.linalg.norm(targets - tips, axis=1)

    def residuals(
        self,
        q0: np.ndarray,
        finger: int,
        points: np.ndarray,
        obstacle=None,
        *,
        shaft_check: bool = False,
        hold_force: tuple[float, float] | None = None,
        limit_margin_rad: float = 0.0,
    ) -> np.ndarray:
        """(k,) distance [m] the fingertip of ``finger`` stays from each of ``points`` (k, 3)
        after the IK from ``q0`` (the other fingers are not moved); ``inf`` where the lower
        link then passes within :data:`LINK_RADIUS_M` of ``obstacle`` = ``(position,
        rotation, half_sizes)`` (a box; None: no check), and with ``shaft_check`` also where
        the unsensed part of the tip capsule (:meth:`shaft_clearance`) comes within the tip
        radius minus :data:`SHAFT_MARGIN_M` of it: there the capsule's side would meet the
        box before the tip sphere does (with the old 12 mm sensor sphere an Into pressed on
        unfelt there). With ``hold_force`` = ``(squeeze_N, load_N)`` and an obstacle, also where
        holding the box there statically (the tip pressed on the nearest face with
        ``squeeze_N`` and carrying ``load_N`` of its weight) needs more than
        :data:`HOLD_TORQUE_SHARE` of a joint's effort limit (:meth:`holding_torque`). With
        ``limit_margin_rad`` > 0 also (obstacle or not) where a joint of the finger ends within
        that of a position limit [rad]: the IK clips a joint at its limit, and a tip reached
        so cannot follow a held object across it.

        Raises:
            InvalidInput: finger not 0, 1 or 2, a negative holding force or a limit margin
                that is negative or not finite.
        """
        if hold_force is not None and not (min(hold_force) >= 0.0):
            raise InvalidInput(f"hold_force must be two forces >= 0 [N], got {hold_force!r}")
        if not (np.isfinite(limit_margin_rad) and limit_margin_rad >= 0.0):
            raise InvalidInput(
                f"limit_margin_rad must be finite and >= 0 [rad], got {limit_margin_rad!r}"
            )
        if finger not in (0, 1, 2):
            raise InvalidInput(f"finger must be 0, 1 or 2, got {finger!r}")
        points = np.atleast_2d(np.asarray(points, dtype=float))
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q0, dtype=float))
        home = np.array([self.data.oMf[f].translation.copy() for f in self.tip_frame_ids])
        out = np.empty(len(points))
        for k, p in enumerate(points):
            targets = home.copy()
            targets[finger] = p
            q, res = self.solve(q0, targets)
            out[k] = res[finger]
            if limit_margin_rad > 0.0:
                j = slice(3 * finger, 3 * finger + 3)
                room = np.minimum(q[j] - self.lower[j], self.upper[j] - q[j])
                if np.any(room < limit_margin_rad):
                    out[k] = np.inf
                    continue
            if obstacle is None:
                continue
            if self.link_clearance(q, finger, *obstacle) < LINK_RADIUS_M:
                out[k] = np.inf
            elif shaft_check and (
                self.shaft_clearance(q, finger, *obstacle) < self.tip_radius_m - SHAFT_MARGIN_M
            ):
                out[k] = np.inf
            elif hold_force is not None:
                force = _force_on_tip(p, obstacle, *hold_force)
                tau = self.holding_torque(q, finger, force)
                limit = HOLD_TORQUE_SHARE * self.effort_limit[3 * finger : 3 * finger + 3]
                if np.any(np.abs(tau) > limit):
                    out[k] = np.inf
        return out


def _force_on_tip(point, box, squeeze_N: float, load_N: float) -> np.ndarray:
    """The force [N] a box ``(position, rotation, half_sizes)`` held at ``point`` puts on the
    tip: ``squeeze_N`` along the outward normal of its face nearest the point (the face
    pushes the tip back) and ``load_N`` of its weight straight down (3,)."""
    position, rotation, half = (np.asarray(b, dtype=float) for b in box)
    local = (np.asarray(point, dtype=float) - position) @ rotation
    axis = int(np.argmax(np.abs(local) / half))
    normal = rotation[:, axis] * np.sign(local[axis])
    return squeeze_N * normal - np.array([0.0, 0.0, load_N])
