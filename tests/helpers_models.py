"""Shared models and small numerical helpers for the task tests (a plain module, not a conftest).

Every model is loaded once per test session (``functools.cache``): a :class:`RobotModel` is
never modified after construction, so sharing it between tests is safe.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pinocchio as pin

from wbc import PointContact, RobotModel, WholeBodyController
from wbc.models.assets import example_robot_data_dir, fingers_dir

__all__ = [
    "PANDA_READY",
    "TRIFINGER_GRASP",
    "FINGERTIPS",
    "panda",
    "panda_floating",
    "pendulum",
    "trifinger",
    "g1",
    "random_state",
    "simulate",
    "simulate_ik",
    "fingertip_contacts",
    "skew",
    "frame_terms",
]

#: the Panda's "ready" posture [rad] (hand pointing down, far from every joint limit)
PANDA_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: TriFinger posture [rad] with the three tips 0.105 m around a point on the z axis
TRIFINGER_GRASP = np.tile([0.0, 0.9, -1.7], 3)
FINGERTIPS = ("finger_tip_link_0", "finger_tip_link_120", "finger_tip_link_240")
_PANDA_FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}


def _panda_urdf():
    return example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"


@cache
def panda() -> RobotModel:
    """The 7-DoF Panda of example-robot-data, fingers locked at 2 cm (fixed base)."""
    return RobotModel.from_urdf(_panda_urdf(), locked_joints=_PANDA_FINGERS)


@cache
def panda_floating() -> RobotModel:
    """The same Panda on a free flyer (nq = 14, nv = 13): a small floating-base model."""
    return RobotModel.from_urdf(_panda_urdf(), floating_base=True, locked_joints=_PANDA_FINGERS)


@cache
def pendulum() -> RobotModel:
    """The double pendulum of example-robot-data (2 revolute joints, no limits)."""
    path = example_robot_data_dir() / "double_pendulum_description" / "urdf"
    return RobotModel.from_urdf(path / "double_pendulum.urdf")


@cache
def trifinger() -> RobotModel:
    """The TriFinger Pro (fixed base, 9 joints, tips ``finger_tip_link_0/120/240``)."""
    return RobotModel.from_urdf(fingers_dir() / "urdf" / "pro" / "trifingerpro.urdf")


@cache
def g1():
    """The G1 humanoid scene (floating base, nv = 29, sole frames, ``params['q_stand']``)."""
    from wbc.models.humanoid import build_humanoid

    return build_humanoid()


def random_state(robot: RobotModel, seed: int, v_scale: float = 1.0):
    """A seeded random configuration (within the joint limits) and velocity (normal)."""
    rng = np.random.default_rng(seed)
    q = robot.random_configuration(rng)
    v = v_scale * rng.normal(size=robot.nv)
    return q, v


def simulate(
    ctrl: WholeBodyController,
    q: np.ndarray,
    v: np.ndarray,
    *,
    duration: float,
    dt: float,
    plant: str = "qp",
    on_tick=None,
):
    """Semi-implicit Euler closed loop ``v += q̈ dt; q = q ⊕ v dt`` [s].

    ``plant="qp"`` integrates the controller's q̈; ``plant="aba"`` sends its torque to
    Pinocchio's forward dynamics (``pin.aba``) as the plant. ``on_tick(k, q, v, result)`` is
    called after every solve. Returns the final (q, v).
    """
    model = ctrl.robot.model
    q, v = q.copy(), v.copy()
    for k in range(int(round(duration / dt))):
        res = ctrl.solve(q, v, k * dt)
        if not res.found:
            raise AssertionError(f"QP failed at tick {k}: {res.status}")
        if on_tick is not None:
            on_tick(k, q, v, res)
        if plant == "aba":
            tau = np.zeros(model.nv)
            tau[ctrl.robot.actuated_v] = res.tau
            qdd = pin.aba(model, model.createData(), q, v, tau)
        else:
            qdd = res.qdd
        v = v + qdd * dt
        q = pin.integrate(model, q, v * dt)
    return q, v


def simulate_ik(ctrl: WholeBodyController, q: np.ndarray, *, duration: float, dt: float):
    """Velocity-IK loop ``q = q ⊕ v* dt``; returns the final q."""
    q = q.copy()
    v = np.zeros(ctrl.robot.nv)
    for k in range(int(round(duration / dt))):
        res = ctrl.solve(q, v, k * dt)
        if not res.found:
            raise AssertionError(f"IK QP failed at tick {k}: {res.status}")
        v = res.v
        q = pin.integrate(ctrl.robot.model, q, v * dt)
    return q


def fingertip_contacts(robot: RobotModel, q: np.ndarray, *, mu: float = 0.8, facets: int = 4):
    """Three non-rigid point contacts at the TriFinger tips around their centroid.

    Returns ``(contacts, center)``: each normal points from the (virtual) cube centre to the
    tip, i.e. the direction in which the cube pushes the finger.
    """
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tips = np.array([data.oMf[robot.frame_id(f)].translation for f in FINGERTIPS])
    center = tips.mean(axis=0)
    contacts = [
        PointContact(
            f"tip{i}",
            frame,
            normal=tips[i] - center,
            rigid=False,
            mu=mu,
            friction_facets=facets,
        )
        for i, frame in enumerate(FINGERTIPS)
    ]
    return contacts, center


def skew(r: np.ndarray) -> np.ndarray:
    """``[r]×`` (3, 3)."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def frame_terms(robot: RobotModel, frame: str, q: np.ndarray, v: np.ndarray):
    """Independent of the controller, from Pinocchio: the frame's Jacobian J (6, nv,
    LOCAL_WORLD_ALIGNED), its classical acceleration drift J̇v (6,), the mass matrix M
    (symmetric) and the frame's pose."""
    model, data = robot.model, robot.model.createData()
    pin.computeAllTerms(model, data, q, v)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    fid = robot.frame_id(frame)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    J = pin.getFrameJacobian(model, data, fid, lwa)
    drift = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector
    M = np.triu(data.M) + np.triu(data.M, 1).T
    return J, drift, M, data.oMf[fid].copy()
