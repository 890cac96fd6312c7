"""The two-finger grasp's orientation estimate (``ObjectEstimator(line_frame=True)``): it turns
with the line through the two fingertips at once, and keeps the turn about that line (which
two fingertips do not see) as it was when the grasp began."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.trifinger.estimator import ObjectEstimator

CUBOID_HALF_M = np.array([0.01, 0.04, 0.01])


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


def _grasped(line_frame: bool, filter_gain: float = 0.15):
    """An estimator that saw the cuboid at rest and then grasped it with two tips on its ±x
    faces, 7 mm above the centre. Returns (estimator, position, rotation, tips in the object
    frame (2, 3))."""
    rotation = pin.utils.rpyToMatrix(0.05, -0.03, 2.4)
    position = np.array([0.03, -0.02, 0.06])
    tips_local = np.array([[-0.02, 0.004, 0.007], [0.02, 0.004, 0.007]])
    est = ObjectEstimator(filter_gain, line_frame=line_frame)
    tips = np.vstack([position + tips_local @ rotation.T, [0.1, 0.1, 0.2]])
    est.update(0.0, (position, _quat_wxyz(rotation), 0.0), tips, np.zeros((3, 3)))
    est.set_grasp((0, 1), tips, 0.0)
    return est, position, rotation, tips_local


def _moved(position, rotation, tips_local, turn, about):
    """The object turned by ``turn`` (3, 3) about the point ``about``: its pose and tips."""
    r = turn @ rotation
    p = about + turn @ (position - about)
    tips = np.vstack([p + tips_local @ r.T, [0.1, 0.1, 0.2]])
    return p, r, tips


def test_line_frame_follows_a_turn_across_the_line_at_once():
    """Turned 20° about an axis across the line (through the tips' midpoint), with no new
    camera sample: the line-frame estimate is the true pose; the camera-only one stays where
    the camera last saw the cuboid (20° and ~2.5 mm off)."""
    for line_frame in (True, False):
        est, p0, r0, tips_local = _grasped(line_frame)
        tips0 = p0 + tips_local @ r0.T
        line = (tips0[1] - tips0[0]) / np.linalg.norm(tips0[1] - tips0[0])
        axis = np.cross(line, [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        p, r, tips = _moved(p0, r0, tips_local, pin.exp3(np.radians(20.0) * axis), tips0.mean(0))
        out = est.update(0.01, (p0, _quat_wxyz(r0), 0.0), tips, np.zeros((3, 3)))
        if line_frame:
            assert np.linalg.norm(pin.log3(out.rotation @ r.T)) < 1e-9
            np.testing.assert_allclose(out.position, p, atol=1e-12)
        else:
            assert np.linalg.norm(pin.log3(out.rotation @ r0.T)) < 1e-9
            np.testing.assert_allclose(out.position, p0, atol=1e-12)
            assert np.linalg.norm(p - p0) > 2e-3


def test_line_frame_error_is_only_about_the_line():
    """A long sequence of rigid turns about random axes (the line swings through every
    direction, near vertical too): the estimate maps the object's line onto the tips' line
    exactly, so its error is a turn about that line only (what the tips cannot see)."""
    rng = np.random.default_rng(3)
    est, p, r, tips_local = _grasped(True)
    d_local = (tips_local[1] - tips_local[0]) / np.linalg.norm(tips_local[1] - tips_local[0])
    steepest = 0.0
    for k in range(400):
        turn = pin.exp3(rng.normal(scale=0.08, size=3))
        p, r, tips = _moved(p, r, tips_local, turn, p + rng.normal(scale=0.002, size=3))
        out = est.update(0.001 * (k + 1), (p, _quat_wxyz(r), -1.0), tips, np.zeros((3, 3)))
        line = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
        np.testing.assert_allclose(out.rotation @ d_local, line, atol=1e-9)
        error = pin.log3(r @ out.rotation.T)
        np.testing.assert_allclose(np.cross(error, line), 0.0, atol=1e-9)
        steepest = max(steepest, abs(float(line[2])))
    assert steepest > 0.95  # the line came within ~18° of the vertical


@pytest.mark.parametrize("age_s", [0.0, 0.019, 0.021, 0.09])
def test_line_frame_takes_the_turn_about_the_line_only_from_fresh_samples(age_s):
    """A new camera sample 15° turned about the line and 2 mm off. Captured ``age_s`` ago: up
    to roll_max_age_s (0.02 s) its turn moves the orientation by filter_gain of the 15°;
    older, the orientation stays as at the grasp. The position moves by filter_gain of the
    2 mm either way (the offset from the tips is learnt from every sample)."""
    est, p, r, tips_local = _grasped(True, filter_gain=0.15)
    tips = np.vstack([p + tips_local @ r.T, [0.1, 0.1, 0.2]])
    line = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
    seen_r = pin.exp3(np.radians(15.0) * line) @ r
    seen_p = p + np.array([0.0, 0.0, 0.002])
    out = est.update(0.2, (seen_p, _quat_wxyz(seen_r), 0.2 - age_s), tips, np.zeros((3, 3)))
    turn = pin.log3(out.rotation @ r.T)
    expected = 0.15 * np.radians(15.0) if age_s <= 0.02 else 0.0
    np.testing.assert_allclose(turn, expected * line, atol=1e-9)
    np.testing.assert_allclose(out.position, p + 0.15 * np.array([0.0, 0.0, 0.002]), atol=1e-9)


def test_line_frame_roll_age_must_not_be_negative():
    from wbc.errors import InvalidInput

    with pytest.raises(InvalidInput, match="roll_max_age_s must be >= 0"):
        ObjectEstimator(line_frame=True, roll_max_age_s=-0.01)


def test_line_frame_is_used_for_the_cuboid_at_levels_1_to_3_only():
    from wbc.trifinger.benchmark import Pose
    from wbc.trifinger.episode import make_scene
    from wbc.trifinger.fsm import TriFingerSystem

    goal = Pose(np.array([0.0, 0.0, 0.05]), np.array([1.0, 0.0, 0.0, 0.0]))
    cuboid, cube = make_scene("cuboid"), make_scene("cube")
    for level in (1, 2, 3):
        assert TriFingerSystem(cuboid, goal, level).estimator.line_frame
        assert not TriFingerSystem(cube, goal, level).estimator.line_frame
    # level 4 steers the cuboid's turn about that line: it must see it from the camera
    assert not TriFingerSystem(cuboid, goal, 4).estimator.line_frame
    assert not TriFingerSystem(cube, goal, 4).estimator.line_frame


def _level3_goal14_noisy(line_frame: bool):
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(3, 15, half_sizes_m=CUBOID_HALF_M)[14]

    def choose(t, plant, system):
        system.estimator.line_frame = line_frame  # (read at each tick of a grasp)

    config = EpisodeConfig(object="cuboid", camera="noisy", seconds=15.0, record=False)
    return run_episode(task, config, on_tick=choose)


def test_cuboid_held_high_with_the_noisy_camera():
    """Level 3 goal 14 (held 6.7 cm up) with the noisy camera (10 Hz, 90 ms late, 2 mm, 2°):
    held at the goal within the noisy-camera target (0.0018 in the 20-goal table). With the
    orientation from the filtered camera (before the line frame) it swung about the grasp
    line until it was thrown (0.374) when the line frame was built; a slow test said so until
    session 31, when it had gone stale (0.0038, after a QP failure at 8.6 s)."""
    result = _level3_goal14_noisy(True)
    assert result.cost <= 0.01, (result.cost, result.events)
    assert result.success and result.fallbacks == 0
