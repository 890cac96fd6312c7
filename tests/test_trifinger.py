"""TriFinger system: benchmark definitions, finger placement, the QP grasp, one episode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.errors import InvalidInput
from wbc.trifinger.benchmark import GOAL_RADIUS_M, Pose, cost, goal_set, sample_goal, success
from wbc.trifinger.controller import GraspMode
from wbc.trifinger.episode import EpisodeConfig, run_episode
from wbc.trifinger.grasp import plan_grasp
from wbc.trifinger.primitives import decompose_rotation

#: measured medians (seed goal 2 of level 3): QP 5e-7 N, 2e-8 N·m; MuJoCo vs QP 1.5 mN, 6e-5 N·m
QP_FORCE_TOL_N = 1e-4
QP_MOMENT_TOL_NM = 1e-5
MJ_FORCE_TOL_N = 5e-3
MJ_MOMENT_TOL_NM = 3e-4


def test_goal_sampling_per_level():
    rng = np.random.default_rng(1)
    for _ in range(200):
        g1, g3, g4 = (sample_goal(lv, rng) for lv in (1, 3, 4))
        assert np.hypot(*g1.position[:2]) <= GOAL_RADIUS_M and g1.position[2] == 0.0325
        assert 0.0325 <= g3.position[2] <= 0.1
        assert 0.065 * math.sqrt(3) / 2 <= g4.position[2] <= 0.1
        assert np.linalg.norm(g4.quaternion) == pytest.approx(1.0)
    np.testing.assert_allclose(sample_goal(2, rng).position, [0, 0, 0.0825])
    assert GOAL_RADIUS_M == pytest.approx(0.195 - 0.065 * math.sqrt(3) / 2)
    ev, tr = goal_set(3, 3), goal_set(3, 3, split="train")
    assert not np.allclose(ev[0].goal.position, tr[0].goal.position)
    np.testing.assert_array_equal(goal_set(3, 3)[2].goal.position, ev[2].goal.position)
    with pytest.raises(InvalidInput, match=r"unknown level 5; valid levels: \[1, 2, 3, 4\]"):
        sample_goal(5, rng)
    with pytest.raises(InvalidInput, match=r"unknown split 'test'"):
        goal_set(1, 2, split="test")


def test_cost_and_success():
    goal = Pose(np.array([0.0, 0.0, 0.05]), np.array([1.0, 0, 0, 0]))
    pose = Pose(np.array([0.039, 0.0, 0.06]), np.array([1.0, 0, 0, 0]))
    assert cost(3, pose, goal) == pytest.approx((0.039 / 0.39 + 0.01 / 0.1) / 2)
    half_turn = Pose(goal.position, np.array([0.0, 0, 0, 1.0]))
    assert cost(4, half_turn, goal) == pytest.approx(0.5)
    assert success(3, Pose(goal.position + [0.009, 0, 0], goal.quaternion), goal)
    assert not success(3, Pose(goal.position + [0.011, 0, 0], goal.quaternion), goal)
    assert not success(4, half_turn, goal) and success(3, half_turn, goal)


def test_finger_placement_cube_and_cuboid():
    half = np.full(3, 0.0325)
    plan = plan_grasp(
        half, np.array([0.05, 0.0, 0.0325]), np.eye(3), goal_position=[0.15, 0, 0.0325]
    )
    assert len(plan.fingers) == 3 and plan.resting == ()
    # the face towards the goal (+x) is free; three distinct faces
    assert not np.any(np.all(np.isclose(plan.normals_local, [1, 0, 0]), axis=1))
    assert len({tuple(n) for n in plan.normals_local}) == 3
    assert np.all(np.abs(plan.normals_local[:, 2]) < 1e-12)
    # fingertip centres one tip radius off the face
    d = np.abs(plan.tips_local) - half
    assert np.allclose(np.max(d, axis=1), 0.01)
    cub = plan_grasp(np.array([0.01, 0.04, 0.01]), np.array([0.0, 0.05, 0.01]), np.eye(3))
    assert len(cub.fingers) == 2 and len(cub.resting) == 1
    np.testing.assert_allclose(np.abs(cub.normals_local), [[1, 0, 0], [1, 0, 0]])
    # tip spheres clear the table
    assert np.all(cub.tips_world(np.array([0.0, 0.05, 0.01]), np.eye(3))[:, 2] >= 0.0139)
    with pytest.raises(InvalidInput, match="half_sizes must be 3 positive"):
        plan_grasp(np.array([0.01, -1, 0.01]), np.zeros(3), np.eye(3))


def test_flip_grasp_covers_the_axis_faces_and_the_face_that_comes_up():
    import pinocchio as pin

    half = np.full(3, 0.0325)
    axis = np.array([0.0, 1.0, 0.0])
    turn = pin.exp3(axis * np.pi / 2)  # +90 deg about y brings the -x face up
    plan = plan_grasp(half, np.array([0.0, 0.0, 0.05]), np.eye(3), rotation_axis=axis, turn=turn)
    normals = {tuple(np.round(n).astype(int)) for n in plan.normals_local}
    assert normals == {(0, 1, 0), (0, -1, 0), (-1, 0, 0)}
    plan = plan_grasp(half, np.array([0.0, 0.0, 0.05]), np.eye(3), rotation_axis=axis, turn=turn.T)
    assert (1, 0, 0) in {tuple(np.round(n).astype(int)) for n in plan.normals_local}


def test_rotation_decomposition_steps_are_at_most_90_degrees():
    import pinocchio as pin

    rng = np.random.default_rng(3)
    for _ in range(20):
        goal = pin.Quaternion(*np.roll(sample_goal(4, rng).quaternion, -1)).toRotationMatrix()
        start = pin.exp3(np.array([0, 0, rng.uniform(-np.pi, np.pi)]))
        prims = decompose_rotation(start, np.array([0, 0, 0.08]), goal)
        r = start
        for p in prims[:-1]:
            assert np.linalg.norm(pin.log3(p.rotation @ r.T)) <= np.pi / 2 + 1e-6
            assert abs((p.rotation @ np.linalg.inv(p.rotation))[2, 2] - 1) < 1e-9
            r = p.rotation
        np.testing.assert_allclose(prims[-1].rotation, goal)
        assert len(prims) <= 6


def _tip_wrench_on_object(plant, center):
    """The wrench (6,) [N; N·m] that MuJoCo's fingertip contacts apply on the object."""
    import mujoco

    m, d = plant.model, plant.data
    body = m.body(plant.scene.objects["object"]).id
    w, f6 = np.zeros(6), np.zeros(6)
    for k in range(d.ncon):
        c = d.contact[k]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        other = c.geom2 if b1 == body else c.geom1
        if body not in (b1, b2) or not m.geom(other).name.startswith("fingertip"):
            continue
        mujoco.mj_contactForce(m, d, k, f6)
        f = c.frame.reshape(3, 3).T @ f6[:3]  # on geom2, world axes
        f = -f if b1 == body else f
        w[:3] += f
        w[3:] += np.cross(c.pos - center, f)
    return w


@pytest.fixture(scope="module")
def l3_episode():
    """One level-3 episode with the QP grasp (ideal camera), stopped once the goal is held."""
    task = goal_set(3, 3)[2]
    forces = []

    def on_tick(t, plant, system):
        res = system.result
        in_air = plant.object_pose("object")[0][2] > 0.04
        if system.state == "goal" and res.forces and in_air and int(round(t * 1000)) % 20 == 0:
            est = system.estimator.estimate
            forces.append(
                (
                    [
                        (c.name, c.normal.copy(), c.mu, c.min_normal_force)
                        for c in (system.ctrl.contacts[i] for i in system.ctrl.fingers)
                    ],
                    {k: v.copy() for k, v in res.forces.items()},
                    system.ctrl.wrench_command.copy(),
                    system.ctrl.realised_wrench(res, est.position),
                    _tip_wrench_on_object(plant, plant.object_pose("object")[0]),
                )
            )

    config = EpisodeConfig(seconds=8.0)
    return task, run_episode(task, config, on_tick=on_tick), forces


def test_level3_episode_reaches_the_goal_cost(l3_episode):
    task, result, _ = l3_episode
    order = [h.dst for h in result.history]
    assert order == ["reset", "align", "lower", "into", "goal"], order
    assert result.fallbacks == 0
    assert result.costs[0] > 0.2
    # stopped early: held at or below the level-3 target 0.002 for 0.5 s (measured ~5 s sim)
    assert result.duration < 7.0
    assert result.cost < 0.003 and result.success, result.cost


@pytest.mark.slow
@pytest.mark.parametrize(("level", "index", "bound"), [(1, 1, 0.005), (2, 0, 0.001)])
def test_level_episode_reaches_the_goal_cost(level, index, bound):
    result = run_episode(goal_set(level, index + 1)[index], EpisodeConfig(seconds=8.0))
    assert result.fallbacks == 0
    assert result.cost < bound and result.success, result.cost


def test_contact_forces_stay_in_the_friction_cones(l3_episode):
    _, result, samples = l3_episode
    assert len(samples) > 50
    for contacts, forces, *_ in samples:
        for name, normal, mu, fmin in contacts:
            f = forces[name]
            fn = f @ normal
            ft = np.linalg.norm(f - fn * normal)
            assert fn >= fmin - 1e-6
            assert ft <= mu * fn + 1e-6
    used = result.friction_ratio[np.isfinite(result.friction_ratio)]
    assert used.size and used.max() <= 1.0 + 1e-6


def test_realised_wrench_matches_the_command(l3_episode):
    _, _, samples = l3_episode
    cmd = np.array([s[2] for s in samples])
    qp = np.array([s[3] for s in samples])
    plant = np.array([s[4] for s in samples])
    # the QP realises the commanded wrench (force rows [N], moment rows [N·m])
    qp_err = np.abs(qp - cmd)
    assert np.median(qp_err[:, :3]) < QP_FORCE_TOL_N, np.percentile(qp_err[:, :3], [50, 90])
    assert np.median(qp_err[:, 3:]) < QP_MOMENT_TOL_NM, np.percentile(qp_err[:, 3:], [50, 90])
    # and MuJoCo's fingertip contacts put that wrench on the cube (the coupling task)
    mj_err = np.abs(plant - qp)
    assert np.median(mj_err[:, :3]) < MJ_FORCE_TOL_N, np.percentile(mj_err[:, :3], [50, 90])
    assert np.median(mj_err[:, 3:]) < MJ_MOMENT_TOL_NM, np.percentile(mj_err[:, 3:], [50, 90])


def test_superposition_baseline_runs():
    task = goal_set(3, 1)[0]
    result = run_episode(
        task, EpisodeConfig(mode=GraspMode.SUPERPOSITION, seconds=2.5, stop_when_held=False)
    )
    assert [h.dst for h in result.history][:5] == ["reset", "align", "lower", "into", "goal"]
    assert result.fallbacks == 0


@pytest.mark.slow
def test_superposition_baseline_reaches_a_level1_goal():
    """The baseline is worse than the QP grasp but finishes (measured: cost 0.0037, 3.9 s)."""
    task = goal_set(1, 1)[0]
    result = run_episode(task, EpisodeConfig(mode=GraspMode.SUPERPOSITION, seconds=8.0))
    assert result.success and result.cost < 0.01


def test_cube_far_out_is_grasped_on_a_weak_touch():
    """Held-out L1 goal 23: the cube starts ~137 mm from the arena centre, where the pressing
    fingertips read only 0.08-0.11 N (threshold 0.1 N). Into closes on that weak touch at the
    end of the press and the cube reaches its goal (measured: Goal at 2.68 s, cost 0.0000).
    Without the weak touch at levels 1-3 it timed out in Into until the episode ended (0.138)."""
    task = goal_set(1, 24)[23]
    assert np.linalg.norm(task.start.position[:2]) > 0.13
    result = run_episode(task, EpisodeConfig(seconds=6.0, record=False))
    order = [h.dst for h in result.history]
    assert order.count("reset") == 1 and "goal" in order, order
    assert result.success and result.cost < 0.005, result.cost


def test_drop_and_recover():
    """The cube is taken out of the grasp 1 s into Goal: the FSM goes back to Reset, grasps it
    again and finishes (measured with the centred cube mass: dropped at 3.1 s, cost 0.0019-0.0020
    at 12 s; still converging when the episode ends)."""
    done = []

    def knock(t, plant, system):
        if system.state == "goal" and system.fsm.time_in_state(t) > 1.0 and not done:
            done.append(t)
            plant.set_object_pose(
                "object", np.array([-0.05, 0.05, 0.0325]), np.array([1.0, 0, 0, 0])
            )

    result = run_episode(goal_set(3, 3)[2], EpisodeConfig(seconds=12.0), on_tick=knock)
    order = [h.dst for h in result.history]
    assert done and any("dropped" in e for e in result.events)
    assert order.count("reset") == 2 and order[-1] == "goal", order
    assert result.cost < 0.003 and result.success, result.cost


@pytest.mark.slow
def test_level4_goal_without_a_flip():
    """Level-4 goal 4 needs no flip: a 1.74 rad turn in one grasp (measured with the level-4
    gains, full 15 s: cost 0.0000; with the level 1-3 gains it was 0.053)."""
    task = goal_set(4, 5)[4]
    result = run_episode(task, EpisodeConfig(seconds=15.0, stop_when_held=False))
    assert result.cost < 0.01 and result.success, result.summary()


@pytest.mark.slow
def test_cuboid_episode():
    """Two fingers on the long faces, the third resting: a level-1 goal on the table (measured
    with the centred cuboid mass: cost 0.0034)."""
    from wbc.trifinger.episode import make_scene

    half = 0.5 * np.array(make_scene("cuboid").params["cuboid_size_m"])
    task = goal_set(1, 5, half_sizes_m=half)[0]
    result = run_episode(task, EpisodeConfig(object="cuboid", seconds=12.0))
    assert result.fallbacks == 0
    assert result.cost < 0.006 and result.success, result.cost


def test_cuboid_lifted_episode():
    """Level-3 goal 2 with the cuboid: lifted 8 cm. Two point contacts cannot hold a moment
    about the line through them, so the cuboid hangs from that line: the contacts are 7 mm
    above its centre of mass (``plan_grasp(hinge_height=0.7)``) and the estimator gives the
    angular velocity across that line from the tips (with the contacts at the face centre and
    no angular velocity it swung over and dropped, cost 0.14-0.50). Measured: 0.0010, held
    from 6.3 s."""
    from wbc.trifinger.episode import make_scene

    half = 0.5 * np.array(make_scene("cuboid").params["cuboid_size_m"])
    task = goal_set(3, 3, half_sizes_m=half)[2]
    result = run_episode(task, EpisodeConfig(object="cuboid", seconds=12.0))
    assert result.cost < 0.003 and result.success, result.cost
