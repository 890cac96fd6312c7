"""The approach field of a force-controlled axis (HybridForcePositionTask.set_approach) and
the insertion landing that uses it.

* the law: on the force-controlled task z axis the damping acts on ``ż − v_ref`` with
  ``v_ref = −min(h / τ, v_max)``, ``h`` the frame's height above the plane (0 below it); off,
  the wrench is the plain ``f* + k_f e_f − d_f ż`` bit for bit; in rotated task axes ``h`` is
  the task-z coordinate;
* closed loop on the Panda (Pinocchio forward dynamics as the plant): a free-space approach
  from 8 mm follows ``ż = v_ref(h) + v_f`` (``v_f`` the force term's own speed), reaches the plane
  in about ``τ ln(1 + h₀ / (v_f τ))`` and crosses it at about ``v_f``;
* the insertion system carries it (``Command.approach``) and refuses bad values, changing
  nothing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, frame_terms, panda

from wbc import InvalidInput, WholeBodyController
from wbc.insertion import Approach, InsertionSystem
from wbc.insertion.policies import HoleGeometry, make_policy
from wbc.models.panda import HAND_DOWN_ROTATION as HAND_DOWN
from wbc.tasks import HybridForcePositionTask, PostureTask

HAND = "panda_hand_tcp"
STIFFNESS = np.array([800.0, 800.0, 800.0, 40.0, 40.0, 40.0])
DT = 1e-3


def _task(**kwargs) -> HybridForcePositionTask:
    return HybridForcePositionTask(
        "hyb", HAND, stiffness=STIFFNESS, position_axes=(1, 1, 0, 1, 1, 1), **kwargs
    )


def _controller(task, robot):
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task, level=1)
    hold = PostureTask("posture", robot, kp=10.0, weight=1e-2)
    hold.set_target(PANDA_READY)
    ctrl.add_task(hold, level=2)
    return ctrl


def _hand(robot, q, v):
    J, _, _, pose = frame_terms(robot, HAND, q, v)
    return pose, J @ v


@pytest.mark.parametrize("angle", [0.0, np.pi / 7])
@pytest.mark.parametrize("height_mm", [-2.0, 0.5, 3.0, 20.0])
def test_law_is_damping_about_the_height_dependent_reference(angle, height_mm):
    """F_z = f* + k_f e_f − d_f (ż − v_ref), v_ref = −min(h/τ, v_max), h in task axes."""
    robot = panda()
    rng = np.random.default_rng(3)
    q = PANDA_READY + rng.uniform(-0.1, 0.1, 7)
    v = rng.normal(scale=0.2, size=7)
    Rt = pin.exp3(np.array([angle, 0.0, 0.0]))
    Rt6 = np.kron(np.eye(2), Rt)
    pose, twist = _hand(robot, q, v)
    task = _task(force_damping=600.0, force_gain=0.5, force_integral_gain=0.0)
    task.set_task_rotation(Rt)
    task.set_target(pin.SE3(pose.rotation, pose.translation + 0.01))
    task.set_force_target([0.0, 0.0, -5.0, 0.0, 0.0, 0.0])
    task.set_measured_wrench(Rt6 @ np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0]))
    tau, v_max = 0.1, 0.03
    plane = float(Rt[:, 2] @ pose.translation) - 1e-3 * height_mm
    ctrl = _controller(task, robot)
    ctrl.solve(q, v, 0.0)
    plain = task.wrench.copy()
    task.set_approach(plane, tau, v_max)
    ctrl.solve(q, v, 0.0)
    h = max(1e-3 * height_mm, 0.0)
    v_ref = -min(h / tau, v_max)
    zdot = (Rt6.T @ twist)[2]
    expected = -5.0 + 0.5 * (-5.0 + 2.0) - 600.0 * (zdot - v_ref)
    assert abs((Rt6.T @ task.wrench)[2] - expected) < 1e-9
    # only the force axis changes, by d_f v_ref (task axes)
    np.testing.assert_allclose(
        Rt6.T @ (task.wrench - plain), [0, 0, 600.0 * v_ref, 0, 0, 0], atol=1e-9
    )
    task.set_approach(None)
    ctrl.solve(q, v, 0.0)
    np.testing.assert_array_equal(task.wrench, plain)


def test_closed_loop_approach_follows_the_field_and_crosses_the_plane_slowly():
    """Free space, z force controlled (f* = −5 N down, d_f = 625 N·s/m: v_f = 1.5·5/625 = 12 mm/s
    with k_f = 0.5 and the measured force 0), the plane 8 mm below the start. With the field
    the hand reaches the plane in τ ln(1 + h₀/(v_f τ)) ≈ 0.19 s (without: h₀ / v_f = 0.67 s),
    crosses it at about v_f, and its speed at 3 mm is about v_ref + v_f."""
    robot = panda()
    d_f, f, tau, v_max = 625.0, 5.0, 0.1, 0.05
    v_f = 1.5 * f / d_f
    results = {}
    for on in (False, True):
        task = _task(force_damping=d_f, force_gain=0.5, force_integral_gain=0.0)
        q, v = PANDA_READY.copy(), np.zeros(7)
        pose0, _ = _hand(robot, q, v)
        task.set_target(pose0)
        task.set_force_target([0.0, 0.0, -f, 0.0, 0.0, 0.0])
        plane = pose0.translation[2] - 0.008
        if on:
            task.set_approach(plane, tau, v_max)
        ctrl = _controller(task, robot)
        data = robot.model.createData()
        heights, speeds = [], []
        for k in range(1200):
            res = ctrl.solve(q, v, k * DT)
            assert res.found, res.status
            a = pin.aba(robot.model, data, q, v, res.tau)
            v = v + DT * a
            q = pin.integrate(robot.model, q, DT * v)
            pose, twist = _hand(robot, q, v)
            heights.append(pose.translation[2] - plane)
            speeds.append(twist[2])
        heights, speeds = np.array(heights), np.array(speeds)
        k_cross = int(np.argmax(heights <= 0.0))
        assert heights[k_cross] <= 0.0
        results[on] = (k_cross * DT, speeds[k_cross], heights, speeds)
    t_on, v_cross_on, h_on, s_on = results[True]
    t_off = results[False][0]
    expected = tau * np.log(1.0 + 0.008 / (v_f * tau))
    assert abs(t_off - 0.008 / v_f) < 0.1 * 0.008 / v_f  # the plain force term: v_f
    assert abs(t_on - expected) < 0.2 * expected, (t_on, expected)
    assert abs(v_cross_on + v_f) < 0.25 * v_f, v_cross_on  # crosses at about v_f
    k3 = int(np.argmax(h_on <= 0.003))
    assert abs(s_on[k3] - (-(0.003 / tau) - v_f)) < 0.2 * (0.003 / tau + v_f), s_on[k3]


def test_bad_approach_is_refused_and_changes_nothing():
    task = _task()
    task.set_approach(0.1, 0.05, 0.02)
    for args, what in [
        ((np.nan,), "plane_m must be finite, got nan"),
        ((0.1, 0.0), "time_constant_s must be > 0 s, got 0.0"),
        ((0.1, 0.1, -0.01), "max_speed_m_s must be ≥ 0 m/s, got -0.01"),
        ((0.1, 0.1, np.inf), "max_speed_m_s must be finite, got inf"),
    ]:
        with pytest.raises(InvalidInput, match=what):
            task.set_approach(*args)
        assert task.approach == (0.1, 0.05, 0.02)
    local = HybridForcePositionTask("loc", HAND, local=True)
    with pytest.raises(InvalidInput, match="needs world-aligned rows"):
        local.set_approach(0.1)


def test_insertion_system_carries_the_approach_and_refuses_bad_ones():
    """The hybrid policy's landing command carries the field toward 1 mm above the surface;
    the system gives it to the peg-tip task; a bad one changes nothing."""
    system = InsertionSystem(1.0, seed=0)
    geometry = HoleGeometry.of(system)
    obs = system.reset_to_tip(geometry.hole_position + np.array([0.0, 0.0, 0.003]), HAND_DOWN)
    policy = make_policy("hybrid", geometry)
    policy.reset(obs)
    policy.released = True  # the gate has let it go: the landing
    command = policy(obs)
    assert command.approach == Approach(geometry.surface_z + 0.001, 0.1, 0.03)
    system.apply_command(command)
    assert system.task.approach == (geometry.surface_z + 0.001, 0.1, 0.03)
    before = system.command
    for bad, what in [
        (Approach(geometry.surface_z, -0.1), "time_constant_s must be > 0 s, got -0.1"),
        ((0.1, 0.1, 0.03), r"approach must be an Approach or None, got \(0.1"),
    ]:
        with pytest.raises(InvalidInput, match=what):
            system.apply_command(replace(command, approach=bad, stiffness=np.full(6, 5.0)))
        assert system.command is before
        assert system.task.approach == (geometry.surface_z + 0.001, 0.1, 0.03)
    system.apply_command(replace(command, approach=None))
    assert system.task.approach is None
    with pytest.raises(InvalidInput, match="landing_time_constant_s must be a finite number > 0"):
        make_policy("hybrid", geometry, landing_time_constant_s=0.0)
