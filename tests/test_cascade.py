"""Priority levels: a lower level never changes a higher level's achieved task values."""

import numpy as np
import pytest
from core_models import panda, panda_q

from wbc import WholeBodyController
from wbc.tasks import FrameTask, JointTask, PostureTask


def _tasks(rng):
    robot = panda()
    pos = FrameTask.position("hand_position", "panda_hand_tcp", kp=rng.uniform(10, 200))
    ori = FrameTask.orientation("hand_orientation", "panda_hand_tcp", kp=rng.uniform(10, 200))
    elbow = JointTask("elbow", robot, joints=["panda_joint4", "panda_joint2"], kp=50.0)
    post = PostureTask("posture", robot, kp=10.0)
    return pos, ori, elbow, post


def _targets(ctrl, tasks, rng):
    pos, ori, elbow, post = tasks
    ctrl.state.update(ctrl.state.q.copy(), np.zeros(7))
    T = ctrl.state.placement("panda_hand_tcp").copy()
    T.translation += rng.uniform(-0.1, 0.1, 3)
    pos.set_target(T)
    ori.set_target(T)
    elbow.set_trajectory_point(rng.uniform(-2.0, -0.5, 2))
    post.set_target(panda_q(rng))


def _solve(levels, q, v, seed):
    """Solve with task groups on the given levels; return controller and result."""
    rng = np.random.default_rng(seed)
    tasks = _tasks(rng)
    ctrl = WholeBodyController(panda(), joint_limits=False, torque_limits=False)
    for task, level in zip(tasks, levels, strict=True):
        if level is not None:
            ctrl.add_task(task, level=level)
    ctrl.state.update(q, v)
    _targets(ctrl, tasks, rng)
    return ctrl, ctrl.solve(q, v)


def _task_values(ctrl, res, name):
    for lv in ctrl._levels:
        if name in lv.slices:
            return (lv.A @ res.x)[lv.slices[name]]
    raise KeyError(name)


@pytest.mark.parametrize("seed", range(8))
def test_lower_levels_keep_higher_residuals(seed):
    rng = np.random.default_rng(100 + seed)
    q, v = panda_q(rng), rng.normal(scale=0.3, size=7)
    # level 1 alone
    c1, r1 = _solve((1, None, None, None), q, v, seed)
    # the full 3-level cascade
    c3, r3 = _solve((1, 2, 2, 3), q, v, seed)
    assert r1.found and r3.found
    assert [lv.level for lv in r3.levels] == [1, 2, 3]
    a1 = _task_values(c1, r1, "hand_position")
    a3 = _task_values(c3, r3, "hand_position")
    assert np.max(np.abs(a1 - a3)) < 2e-6
    # level 2 of the 3-level cascade equals the 2-level cascade
    c2, r2 = _solve((1, 2, 2, None), q, v, seed)
    for name in ("hand_orientation", "elbow"):
        assert np.max(np.abs(_task_values(c2, r2, name) - _task_values(c3, r3, name))) < 5e-6


def test_conflicting_lower_task_gets_only_what_is_left():
    robot = panda()
    q, v = panda_q(), np.zeros(7)
    ctrl = WholeBodyController(robot, joint_limits=False, torque_limits=False)
    high = FrameTask.position("high", "panda_hand_tcp", kp=100.0)
    low = FrameTask.position("low", "panda_hand_tcp", kp=100.0)
    ctrl.add_task(high, level=1)
    ctrl.add_task(low, level=2)
    ctrl.add_task(PostureTask("posture", robot, kp=1.0), level=3)
    ctrl.state.update(q, v)
    T = ctrl.state.placement("panda_hand_tcp").copy()
    high.set_target(T)
    T2 = T.copy()
    T2.translation += np.array([0.1, 0.0, 0.0])
    low.set_target(T2)
    res = ctrl.solve(q, v)
    assert res.found
    assert res.residuals["high"] < 1e-5
    assert res.residuals["low"] == pytest.approx(100.0 * 0.1, rel=1e-4)  # kp · 10 cm, untouched


def test_same_level_is_weighted_compromise():
    robot = panda()
    q, v = panda_q(), np.zeros(7)
    ctrl = WholeBodyController(robot, joint_limits=False, torque_limits=False, regularization=1e-9)
    a = FrameTask.position("a", "panda_hand_tcp", kp=100.0, weight=3.0)
    b = FrameTask.position("b", "panda_hand_tcp", kp=100.0, weight=1.0)
    ctrl.add_task(a)
    ctrl.add_task(b)
    ctrl.state.update(q, v)
    T = ctrl.state.placement("panda_hand_tcp").copy()
    a.set_target(T)
    T2 = T.copy()
    T2.translation += np.array([0.0, 0.1, 0.0])
    b.set_target(T2)
    res = ctrl.solve(q, v)
    # weighted mean of the two references: 3/4 on a's (0), 1/4 on b's (10 m/s²)
    acc = _task_values(ctrl, res, "a")
    drift = ctrl.state.drift("panda_hand_tcp")[:3]
    np.testing.assert_allclose(acc + drift, [0.0, 2.5, 0.0], atol=1e-4)
