"""Finite-difference checks of every motion task's Jacobian and drift.

For each task and seeded random (q, v), on the fixed-base Panda and on the Panda on a free
flyer, with ``q(ε) = q ⊕ ε v`` (``pin.integrate``: the motion with constant v, i.e. q̈ = 0):

* Jacobian: ``J v ≈ d/dε [task quantity](q(ε))`` by central differences, the quantity computed
  directly with Pinocchio (not through the task or the RobotState);
* drift: ``J̇ v ≈ [J(q(ε)) v − J(q(−ε)) v] / 2ε``. FrameTask rows with ``local=True`` are
  documented as "the frame's own axes taken at the current tick" (frozen axes), so their drift
  is ``Rᵀ(q) · d/dε [J_world(q(ε)) v]``; the RelativeFrameTask's rows are in frame B's moving
  axes and its drift is documented as the full derivative, so it is tested as such.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import panda, panda_floating, random_state

from wbc import Reference, RobotState
from wbc.tasks import (
    ComTask,
    FrameTask,
    JointTask,
    MomentumTask,
    PostureTask,
    RelativeFrameTask,
)

EPS = 1e-6
HAND = "panda_hand_tcp"
LINK_B = "panda_link3"
SEEDS = (0, 1, 2)
ROBOTS = {"panda": panda, "panda_floating": panda_floating}
JOINTS = ("panda_joint2", "panda_joint4", "panda_joint7")


def _fk(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data


def _pose(robot, q, frame):
    return _fk(robot, q).oMf[robot.frame_id(frame)]


def _pm(robot, q, v):
    """q(+ε), q(−ε) on the manifold."""
    return pin.integrate(robot.model, q, EPS * v), pin.integrate(robot.model, q, -EPS * v)


def _rotation_rate(R0, Rp, Rm, left: bool):
    """Angular velocity from R(±ε): right (body) ``log3(R0ᵀ R)`` or left ``log3(R R0ᵀ)``."""
    if left:
        return (pin.log3(Rp @ R0.T) - pin.log3(Rm @ R0.T)) / (2 * EPS)
    return (pin.log3(R0.T @ Rp) - pin.log3(R0.T @ Rm)) / (2 * EPS)


# ---------------------------------------------------------------- task quantities by FD
def _frame_rate(local: bool):
    def rate(robot, q, v):
        qp, qm = _pm(robot, q, v)
        P0, Pp, Pm = (_pose(robot, x, HAND) for x in (q, qp, qm))
        R0 = P0.rotation
        lin = (Pp.translation - Pm.translation) / (2 * EPS)
        w_body = _rotation_rate(R0, Pp.rotation, Pm.rotation, left=False)
        if local:
            return np.r_[R0.T @ lin, w_body]
        return np.r_[lin, R0 @ w_body]

    return rate


def _relative_rate(robot, q, v):
    def rel(x):
        data = _fk(robot, x)
        return data.oMf[robot.frame_id(LINK_B)].actInv(data.oMf[robot.frame_id(HAND)])

    qp, qm = _pm(robot, q, v)
    T0, Tp, Tm = rel(q), rel(qp), rel(qm)
    lin = (Tp.translation - Tm.translation) / (2 * EPS)
    return np.r_[lin, _rotation_rate(T0.rotation, Tp.rotation, Tm.rotation, left=True)]


def _com_rate(robot, q, v):
    qp, qm = _pm(robot, q, v)
    cp = pin.centerOfMass(robot.model, robot.model.createData(), qp)
    cm = pin.centerOfMass(robot.model, robot.model.createData(), qm)
    return (cp - cm) / (2 * EPS)


def _joint_rate(joints):
    def rate(robot, q, v):
        qp, qm = _pm(robot, q, v)
        iq = [robot.q_index(j) for j in joints]
        return (qp[iq] - qm[iq]) / (2 * EPS)

    return rate


def _momentum(robot, q, v):
    """Centroidal momentum [linear; angular] by Pinocchio (J = A_g: h = A_g v)."""
    return pin.computeCentroidalMomentum(robot.model, robot.model.createData(), q, v).vector


# name -> (task factory, full-dimension rate, rows kept by the task's mask, frozen local axes)
CASES = {
    "frame": (lambda r: FrameTask("t", HAND), _frame_rate(False), slice(None), False),
    "frame_position": (
        lambda r: FrameTask.position("t", HAND),
        _frame_rate(False),
        slice(0, 3),
        False,
    ),
    "frame_orientation": (
        lambda r: FrameTask.orientation("t", HAND),
        _frame_rate(False),
        slice(3, 6),
        False,
    ),
    "frame_masked": (
        lambda r: FrameTask("t", HAND, mask=(1, 0, 1, 0, 1, 0)),
        _frame_rate(False),
        [0, 2, 4],
        False,
    ),
    "frame_local": (
        lambda r: FrameTask("t", HAND, local=True),
        _frame_rate(True),
        slice(None),
        True,
    ),
    "frame_local_masked": (
        lambda r: FrameTask("t", HAND, mask=(0, 1, 1, 1, 0, 0), local=True),
        _frame_rate(True),
        [1, 2, 3],
        True,
    ),
    "relative": (
        lambda r: RelativeFrameTask("t", HAND, LINK_B),
        _relative_rate,
        slice(None),
        False,
    ),
    "relative_masked": (
        lambda r: RelativeFrameTask("t", HAND, LINK_B, mask=(1, 1, 0, 0, 0, 1)),
        _relative_rate,
        [0, 1, 5],
        False,
    ),
    "com": (lambda r: ComTask(), _com_rate, slice(None), False),
    "com_xy": (lambda r: ComTask(mask=(1, 1, 0)), _com_rate, slice(0, 2), False),
    "posture": (
        lambda r: PostureTask("t", r),
        _joint_rate(panda().joint_names),
        slice(None),
        False,
    ),
    "joint": (lambda r: JointTask("t", r, joints=JOINTS), _joint_rate(JOINTS), slice(None), False),
    "momentum": (lambda r: MomentumTask(), _momentum, slice(None), False),
    "momentum_angular": (lambda r: MomentumTask.angular(), _momentum, slice(3, 6), False),
}


def _computed(robot, task, q, v):
    state = RobotState(robot)
    state.update(q, v)
    task.compute(state)
    return state, task.J.copy(), task.drift.copy()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("robot_name", list(ROBOTS))
@pytest.mark.parametrize("case", list(CASES))
def test_jacobian_matches_finite_differences(case, robot_name, seed):
    robot = ROBOTS[robot_name]()
    make, rate, rows, _ = CASES[case]
    task = make(robot)
    q, v = random_state(robot, seed)
    _, J, _ = _computed(robot, task, q, v)
    assert J.shape == (task.dim, robot.nv)
    expected = rate(robot, q, v)[rows]
    np.testing.assert_allclose(J @ v, expected, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("robot_name", list(ROBOTS))
@pytest.mark.parametrize("case", list(CASES))
def test_drift_matches_finite_differences(case, robot_name, seed):
    robot = ROBOTS[robot_name]()
    make, _, rows, frozen_local = CASES[case]
    task = make(robot)
    q, v = random_state(robot, seed)
    qp, qm = _pm(robot, q, v)
    state, _, drift = _computed(robot, task, q, v)
    assert drift.shape == (task.dim,)
    if frozen_local:
        # world-aligned rows differentiated, then rotated into the axes at q
        fid = robot.frame_id(HAND)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

        def jv(x):
            d = robot.model.createData()
            return pin.computeFrameJacobian(robot.model, d, x, fid, lwa) @ v

        R = state.rotation(HAND)
        rot = np.kron(np.eye(2), R.T)
        expected = (rot @ ((jv(qp) - jv(qm)) / (2 * EPS)))[rows]
    else:
        _, Jp, _ = _computed(robot, task, qp, v)
        _, Jm, _ = _computed(robot, task, qm, v)
        expected = (Jp @ v - Jm @ v) / (2 * EPS)
    np.testing.assert_allclose(drift, expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("robot_name", list(ROBOTS))
def test_momentum_drift_is_rate_of_centroidal_momentum(robot_name):
    """Ȧ_g v = d/dε [A_g(q ⊕ ε v) v], with A_g v the momentum Pinocchio computes."""
    robot = ROBOTS[robot_name]()
    q, v = random_state(robot, 7)
    state = RobotState(robot)
    state.update(q, v)
    qp, qm = _pm(robot, q, v)
    rate = (_momentum(robot, qp, v) - _momentum(robot, qm, v)) / (2 * EPS)
    np.testing.assert_allclose(state.centroidal_matrix @ v, _momentum(robot, q, v), atol=1e-10)
    np.testing.assert_allclose(state.centroidal_drift, rate, rtol=1e-5, atol=1e-5)
    # linear momentum rate = m c̈ at q̈ = 0: the CoM drift
    np.testing.assert_allclose(state.com_drift * state.mass, rate[:3], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("robot_name", list(ROBOTS))
def test_cached_terms_do_not_depend_on_the_order_of_requests(robot_name):
    """The centroidal pass and the frame drifts share Pinocchio's data: order must not matter."""
    robot = ROBOTS[robot_name]()
    q, v = random_state(robot, 3)
    first = RobotState(robot)
    first.update(q, v)
    drift_first = first.drift(HAND).copy()
    jac_first = first.jacobian(HAND, Reference.LOCAL).copy()
    com_first = first.com.copy()
    ag_after = first.centroidal_matrix.copy()

    second = RobotState(robot)
    second.update(q, v)
    ag_before = second.centroidal_matrix.copy()
    dag_before = second.centroidal_drift.copy()
    np.testing.assert_allclose(second.drift(HAND), drift_first, atol=1e-12)
    np.testing.assert_allclose(
        second.drift(LINK_B, Reference.LOCAL), first.drift(LINK_B, Reference.LOCAL), atol=1e-12
    )
    np.testing.assert_allclose(second.jacobian(HAND, Reference.LOCAL), jac_first, atol=1e-12)
    np.testing.assert_allclose(second.com, com_first, atol=1e-12)
    np.testing.assert_allclose(ag_before, ag_after, atol=1e-12)
    np.testing.assert_allclose(dag_before, first.centroidal_drift, atol=1e-12)
    np.testing.assert_allclose(second.com_jacobian, first.com_jacobian, atol=1e-12)


def test_state_drift_is_classical_frame_acceleration():
    """``state.drift`` (LOCAL_WORLD_ALIGNED) = [p̈; α] of the frame at q̈ = 0, by FD of J v."""
    robot = panda_floating()
    q, v = random_state(robot, 11)
    state = RobotState(robot)
    state.update(q, v)
    qp, qm = _pm(robot, q, v)
    fid = robot.frame_id(HAND)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def jv(x):
        return pin.computeFrameJacobian(robot.model, robot.model.createData(), x, fid, lwa) @ v

    np.testing.assert_allclose(state.drift(HAND), (jv(qp) - jv(qm)) / (2 * EPS), atol=1e-5)
    np.testing.assert_allclose(state.velocity(HAND), jv(q), atol=1e-12)
