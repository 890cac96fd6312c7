"""The controller's structure handling, errors, fallback and status dump."""

import numpy as np
import pinocchio as pin
import pytest
from core_models import panda, panda_q

from wbc import (
    Formulation,
    InvalidFrame,
    InvalidInput,
    InvalidShape,
    PointContact,
    StructureError,
    WholeBodyController,
)
from wbc.tasks import ContactForceTask, FrameTask, MomentumTask, PostureTask


def _ctrl(**kw):
    robot = panda()
    ctrl = WholeBodyController(robot, **kw)
    ctrl.add_task(FrameTask("hand", "panda_hand_tcp", kp=50.0))
    ctrl.add_task(PostureTask("posture", robot, kp=5.0, weight=1e-2))
    return ctrl


def test_duplicate_and_bad_level_are_rejected_and_nothing_half_applied():
    ctrl = _ctrl()
    with pytest.raises(InvalidInput, match="'hand' exists already"):
        ctrl.add_task(FrameTask("hand", "panda_link7"))
    with pytest.raises(InvalidInput, match="level must be an integer >= 1, got 0"):
        ctrl.add_task(FrameTask("other", "panda_link7"), level=0)
    assert sorted(ctrl.tasks) == ["hand", "posture"]
    assert ctrl.solve(panda_q(), np.zeros(7)).found


def test_unknown_frame_lists_valid_frames():
    ctrl = _ctrl()
    with pytest.raises(
        InvalidFrame, match="unknown frame 'nope'; valid frames: .*'panda_hand_tcp'"
    ):
        ctrl.add_contact(PointContact("c", "nope"))
    task = FrameTask("bad", "nope")
    with pytest.raises(InvalidFrame, match="'nope'"):
        ctrl.add_task(task)
        ctrl.solve(panda_q(), np.zeros(7))


def test_force_task_on_missing_contact_is_a_structure_error_and_rolled_back():
    ctrl = _ctrl()
    with pytest.raises(
        StructureError, match="no active contact 'finger' in this problem; active contacts: \\[\\]"
    ):
        ctrl.add_task(ContactForceTask("f", "finger"))
    assert "f" not in ctrl.tasks
    assert ctrl.solve(panda_q(), np.zeros(7)).found


def test_formulation_support_is_checked():
    ctrl = WholeBodyController(panda(), formulation=Formulation.VELOCITY_IK)
    with pytest.raises(StructureError, match="does not support the VELOCITY_IK"):
        ctrl.add_task(MomentumTask())
    with pytest.raises(InvalidInput, match="formulation must be a Formulation, one of"):
        WholeBodyController(panda(), formulation="ik")


def test_bad_state_is_rejected():
    ctrl = _ctrl()
    with pytest.raises(InvalidShape, match=r"q has shape \(6,\), expected \(7,\)"):
        ctrl.solve(np.zeros(6), np.zeros(7))
    q = panda_q()
    q[2] = np.nan
    with pytest.raises(InvalidInput, match="non-finite"):
        ctrl.solve(q, np.zeros(7))


def test_contacts_can_be_added_and_removed_between_ticks():
    ctrl = _ctrl()
    q, v = panda_q(), np.zeros(7)
    assert ctrl.solve(q, v).forces == {}
    ctrl.add_contact(PointContact("push", "panda_hand_tcp", normal=(0.0, 0.0, 1.0)))
    assert ctrl.layout.nx == 10
    res = ctrl.solve(q, v)
    assert res.found and res.forces["push"].shape == (3,)
    ctrl.remove_contact("push")
    assert ctrl.layout.nx == 7
    assert ctrl.solve(q, v).found
    with pytest.raises(InvalidInput, match="no contact named 'push'; contacts: \\[\\]"):
        ctrl.remove_contact("push")


def test_infeasible_qp_falls_back_to_finite_safe_torque():
    """A contact that must push 1e5 N cannot be realised within the torque limits."""
    ctrl = _ctrl()
    ctrl.add_contact(
        PointContact("wall", "panda_hand_tcp", min_normal_force=1e5, max_normal_force=2e5)
    )
    q, v = panda_q(), np.full(7, 0.1)
    res = ctrl.solve(q, v)
    assert not res.found and res.fallback
    assert "level 1 QP failed" in res.status
    assert np.all(np.isfinite(res.tau))
    robot = ctrl.robot
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(
        res.tau, np.clip(g - 1.0 * v, -robot.effort_limit, robot.effort_limit)
    )


def test_status_dump_lists_tasks_with_units():
    ctrl = _ctrl()
    ctrl.add_contact(PointContact("push", "panda_hand_tcp"))
    ctrl.solve(panda_q(), np.zeros(7))
    text = ctrl.status()
    assert "hand" in text and "posture" in text and "m|rad" in text and "rad" in text
    assert "contact push" in text and "normal force [N]" in text
    assert "last tick: solved" in text


def test_velocity_ik_converges_and_respects_joint_limits():
    robot = panda()
    ctrl = WholeBodyController(robot, formulation=Formulation.VELOCITY_IK, dt=0.01)
    hand = FrameTask("hand", "panda_hand_tcp", ik_gain=20.0)
    ctrl.add_task(hand)
    ctrl.add_task(PostureTask("posture", robot, ik_gain=1.0), level=2)
    q = panda_q()
    ctrl.state.update(q, np.zeros(7))
    T = ctrl.state.placement("panda_hand_tcp").copy()
    T.translation += [0.1, 0.1, -0.1]
    hand.set_target(T)
    for k in range(300):
        res = ctrl.solve(q, np.zeros(7), k * 0.01)
        assert res.found
        q = ctrl.integrate(q, res.v)
        assert np.all(q >= robot.position_lower - 1e-9) and np.all(q <= robot.position_upper + 1e-9)
    ctrl.state.update(q, np.zeros(7))
    assert np.linalg.norm(ctrl.state.position("panda_hand_tcp") - T.translation) < 1e-4


def test_constructor_validation():
    with pytest.raises(InvalidInput, match="dt must be > 0"):
        WholeBodyController(panda(), dt=0.0)
    with pytest.raises(InvalidInput, match="regularization must be a finite number > 0, got -1.0"):
        WholeBodyController(panda(), regularization=-1.0)


def test_backup_solver_takes_over_when_the_main_one_fails(monkeypatch):
    import wbc.controller as controller_module
    from wbc.solvers import QpSolution, make_solver

    class Failing:
        name = "failing"

        def solve(self, *args):
            return QpSolution(False, None, "PROXQP_MAX_ITER_REACHED", 1e-3)

    def fake_make(name="proxsuite", **options):
        return Failing() if name == "proxsuite" else make_solver(name, **options)

    monkeypatch.setattr(controller_module, "make_solver", fake_make)
    ctrl = _ctrl()
    res = ctrl.solve(panda_q(), np.zeros(7))
    assert res.found and not res.fallback
    assert res.levels[0].status == "PROXQP_MAX_ITER_REACHED; backup daqp: solved"
    # built after the patch: no backup, the Jacobi-scaled rescue solves it
    rescued = _ctrl(backup_solver=None).solve(panda_q(), np.zeros(7))
    assert rescued.found and not rescued.fallback
    assert rescued.levels[0].status == (
        "PROXQP_MAX_ITER_REACHED; rescue daqp: solved (Jacobi-scaled)"
    )
    # neither backup nor rescue: it falls back to the safe torque
    reference = _ctrl(backup_solver=None, rescue_solver=None)
    res2 = reference.solve(panda_q(), np.zeros(7))
    assert not res2.found and res2.fallback
    monkeypatch.undo()
    exact = _ctrl().solve(panda_q(), np.zeros(7))
    np.testing.assert_allclose(res.tau, exact.tau, atol=1e-5)
    np.testing.assert_allclose(rescued.tau, exact.tau, atol=1e-5)
