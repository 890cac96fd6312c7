"""TriFinger cuboid (two-finger grasp): the hinge above the centre of mass, the angular
velocity estimate of a two-finger grasp."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.trifinger.estimator import ObjectEstimator
from wbc.trifinger.grasp import plan_grasp

CUBOID_HALF_M = np.array([0.01, 0.04, 0.01])


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 75.0, 140.0])
def test_two_finger_contacts_hang_the_cuboid_below_its_hinge(yaw_deg):
    """Two point contacts cannot resist a moment about the line through them: the line must
    pass above the centre of mass (by hinge_height · the face's half height: 7 mm)."""
    rotation = pin.utils.rpyToMatrix(0.0, 0.0, np.radians(yaw_deg))
    centre = np.array([0.03, -0.05, CUBOID_HALF_M[2]])
    plan = plan_grasp(CUBOID_HALF_M, centre, rotation, goal_position=[0.0, 0.0, 0.08])
    assert len(plan.fingers) == 2 and len(plan.resting) == 1
    points = centre + plan.points_local @ rotation.T
    # the contacts are on the two long faces (the ±x faces of the object)
    np.testing.assert_allclose(np.abs(plan.points_local[:, 0]), CUBOID_HALF_M[0], atol=1e-12)
    # both 7 mm above the centre, within the face
    np.testing.assert_allclose(points[:, 2] - centre[2], 0.7 * CUBOID_HALF_M[2], atol=1e-12)
    # distance of the centre of mass below the line through the contacts
    d = points[1] - points[0]
    c = centre - points[0]
    below = c - (c @ d) / (d @ d) * d
    assert below[2] < -0.006, below


def test_two_finger_grasp_without_hinge_lift_is_at_the_face_centre():
    plan = plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.05]), np.eye(3), hinge_height=0.0)
    np.testing.assert_allclose(plan.points_local[:, 2], 0.0, atol=1e-12)


def test_two_finger_angular_velocity_is_the_part_across_the_hinge():
    """Tips moving rigidly with ω: the estimate is ω minus its component along the line
    between the tips (that turn is invisible to the fingertips)."""
    est = ObjectEstimator()
    pose = (np.array([0.0, 0.0, 0.05]), np.array([1.0, 0.0, 0.0, 0.0]), 0.0)
    tips = np.array([[0.02, 0.005, 0.058], [-0.02, -0.004, 0.057], [0.1, 0.1, 0.2]])
    est.update(0.0, pose, tips, np.zeros((3, 3)))
    est.set_grasp((0, 1), tips, 0.0)
    omega = np.array([0.3, -1.2, 0.7])
    v_centre = np.array([0.01, 0.0, 0.05])
    centre = pose[0]
    velocities = v_centre + np.cross(omega, tips - centre)
    out = est.update(0.001, pose, tips, velocities)
    hinge = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
    expected = omega - (omega @ hinge) * hinge
    np.testing.assert_allclose(out.angular_velocity, expected, atol=1e-12)
    # the object velocity follows from the tips' mean and that ω
    mid = tips[:2].mean(axis=0)
    np.testing.assert_allclose(
        out.velocity,
        velocities[:2].mean(axis=0) + np.cross(expected, out.position - mid),
        atol=1e-12,
    )


def test_hinge_height_is_only_for_elongated_objects():
    """A cube's two-finger grasp (the level-4 slide along the table) keeps its contacts at the
    face centre: the hinge lift is for the cuboid only."""
    half = np.full(3, 0.0325)
    plan = plan_grasp(half, np.array([0.0, 0.0, 0.0325]), np.eye(3), n_fingers=2)
    assert len(plan.fingers) == 2
    np.testing.assert_allclose(plan.points_local[:, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize("bad", [-0.1, 0.8, float("nan")])
def test_hinge_height_outside_the_face_is_refused(bad):
    """Contacts stay within 0.7 of the face's half height: a larger hinge_height is an error,
    not silently clipped."""
    from wbc.errors import InvalidInput

    with pytest.raises(InvalidInput, match=r"hinge_height must be in \[0, 0.7\]"):
        plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3), hinge_height=bad)


def test_cuboid_grasp_qp_is_solved_by_the_main_solver():
    """The two-finger grasp QP (the cuboid held, level-1 goal 0) is solved by the controller's
    main solver (daqp for an elongated object) on every tick, without a failed first try and
    the backup (proxsuite stopped at its iteration limit on every tick of Goal); a cube keeps
    proxsuite."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.controller import TriFingerController
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    assert TriFingerController(make_scene("cube")).solver == "proxsuite"
    scene = make_scene("cuboid")
    task = goal_set(1, 1, half_sizes_m=0.5 * np.array(scene.params["cuboid_size_m"]))[0]
    seen: dict[str, set[str]] = {}

    def record(t, plant, system):
        seen.setdefault(system.state, set()).update(lv.status for lv in system.result.levels)

    run_episode(task, EpisodeConfig(object="cuboid", seconds=2.2, record=False), on_tick=record)
    assert "goal" in seen, seen  # the grasp closed (at 1.67 s)
    assert set().union(*seen.values()) == {"solved"}, seen
