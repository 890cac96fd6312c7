"""Level 4 of the TriFinger benchmark: the regrasp decomposition and in-hand turns."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.models.trifinger import HOME_CONFIGURATION
from wbc.plant import MujocoPlant
from wbc.trifinger.benchmark import goal_set
from wbc.trifinger.controller import Gains
from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode
from wbc.trifinger.grasp import face_normals_local, plan_grasp
from wbc.trifinger.primitives import (
    PoseReference,
    face_up_rotations,
    regrasp_rotation,
    rotation_angles,
)


def _rotation(quaternion: np.ndarray) -> np.ndarray:
    w, x, y, z = quaternion
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def test_face_up_rotations_rest_on_a_face():
    rotations = face_up_rotations(12)
    assert rotations.shape == (72, 3, 3)
    eye = np.einsum("nij,nkj->nik", rotations, rotations)
    assert np.allclose(eye, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(rotations), 1.0)
    # one object axis is vertical in each: the object rests on a face
    assert np.allclose(np.abs(rotations[:, 2, :]).max(axis=1), 1.0)
    # all 6 faces come up
    up = {tuple(np.round(r[2], 6)) for r in rotations}
    assert len(up) == 6


def test_regrasp_rotation_splits_large_turns_into_two_of_at_most_102_degrees():
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(100):
        start = pin.exp3(np.array([0.0, 0.0, rng.uniform(0.0, 2.0 * np.pi)]))
        q = rng.normal(size=4)
        goal = _rotation(q / np.linalg.norm(q))
        mid, first, second = regrasp_rotation(start, goal, max_turn_rad=1.75)
        direct = float(rotation_angles(start, goal[None])[0])
        if mid is None:
            assert direct <= 1.75 and first == pytest.approx(direct) and second == 0.0
            continue
        assert direct > 1.75
        assert np.isclose(np.abs(mid[2]).max(), 1.0)  # face-up: it can be put down
        assert first == pytest.approx(float(rotation_angles(start, mid[None])[0]))
        assert second == pytest.approx(float(rotation_angles(mid, goal[None])[0]))
        worst = max(worst, first, second)
    # measured over 300 random goals: 101.2 deg at 5 deg yaw sampling
    assert np.radians(80.0) < worst < np.radians(102.0)


def test_turn_aware_grasp_covers_the_faces_the_turn_keeps_horizontal():
    # a 90 deg turn about world x: the faces +-y of the cube become top and bottom
    half = np.full(3, 0.0325)
    position = np.array([0.0, 0.0, 0.0325])
    final = pin.exp3(np.array([np.pi / 2, 0.0, 0.0]))
    plan = plan_grasp(half, position, np.eye(3), goal_position=position, final_rotation=final)
    normals = plan.normals_local
    assert len(plan.fingers) == 3
    # both +-x faces (they stay vertical) are covered, only one of +-y
    covered = {tuple(n) for n in np.round(normals).astype(int)}
    assert (1, 0, 0) in covered and (-1, 0, 0) in covered
    assert sum(abs(n[1]) for n in np.round(normals).astype(int)) == 1
    # and of those two the one turning up (+y -> +z): a finger on -y would end under the cube
    assert (0, 1, 0) in covered and (0, -1, 0) not in covered
    assert face_normals_local().shape == (6, 3)


def _settle_on_an_edge() -> tuple[float, float]:
    """The cube turned 92 deg about x (its local z sideways), on one edge 2 deg off flat,
    0.6 s without finger torques: (tilt [deg], angle to the 90 deg orientation [deg])."""
    plant = MujocoPlant(make_scene("cube"))
    plant.reset(HOME_CONFIGURATION)
    r = pin.exp3(np.array([np.radians(92.0), 0.0, 0.0]))
    q = pin.Quaternion(r)
    height = 0.0325 * float(np.abs(r[2]).sum()) + 0.0005
    plant.set_object_pose("object", np.array([0.0, 0.0, height]), np.array([q.w, q.x, q.y, q.z]))
    for _ in range(600):
        plant.apply(np.zeros(9))
        plant.step()
    rotation = _rotation(plant.object_pose("object")[1])
    tilt = np.degrees(np.arccos(np.clip(np.max(np.abs(rotation[2])), -1.0, 1.0)))
    flat = pin.exp3(np.array([np.pi / 2, 0.0, 0.0]))
    return float(tilt), float(np.degrees(np.linalg.norm(pin.log3(rotation @ flat.T))))


def test_centred_object_mass_lets_a_cube_on_its_side_settle_flat():
    """With its centre of mass at its centre, a cube on its side (local z horizontal) let go
    2 deg off flat on an edge falls back onto the face it stood on (measured 0.05 deg; with
    the centre of mass on the +z face, as the scene builder's compiled model had it, it
    rolled off its edge: 41 deg after 0.6 s)."""
    scene = make_scene("cube")
    body = mujoco.mj_name2id(scene.mj_model, mujoco.mjtObj.mjOBJ_BODY, "cube")
    np.testing.assert_allclose(scene.mj_model.body_ipos[body], 0.0, atol=1e-12)
    tilt, off = _settle_on_an_edge()
    assert tilt < 0.5 and off < 1.0, (tilt, off)


@pytest.fixture(scope="module")
def turn_episode():
    """Level-4 goal 0, strategy direct: a 67 deg turn in one grasp, moved 0.2 m and 6 cm up."""
    task = goal_set(4, 1)[0]
    config = EpisodeConfig(seconds=6.5, stop_when_held=False, rotation_strategy="direct")
    return task, run_episode(task, config)


def test_in_hand_turn_reaches_the_goal_orientation(turn_episode):
    task, result = turn_episode
    start_error = np.degrees(
        float(
            rotation_angles(
                _rotation(task.start.quaternion), _rotation(task.goal.quaternion)[None]
            )[0]
        )
    )
    assert start_error > 60.0
    # measured at 6.5 s: 1.0 deg and 13 mm (still converging in position); with the level
    # 1-3 gains (no orientation integral) the cube sat 17 deg off for the rest of the episode
    assert np.degrees(result.rotation_error_rad) < 3.0
    assert result.position_error_m < 0.02
    assert [h.dst for h in result.history][-1] == "goal" and not result.events


def test_level4_gains_add_the_orientation_integral():
    g = Gains.level4()
    assert g.rotation_ki > 0.0 and Gains().rotation_ki == 0.0
    assert g.object_integral_limit_ms > Gains().object_integral_limit_ms


@pytest.mark.slow
def test_level4_regrasp_episode():
    """Goal 1 (133 deg from the start): turn 90 deg, put down, re-grasp, 89 deg to the goal,
    both turns at the arena centre (measured: cost 0.024, 13.5 mm, 3.1 deg at 15 s, still
    closing in on the goal position; 0.006 when the turns were made in place: the two trips
    to the centre cost time)."""
    task = goal_set(4, 2)[1]
    result = run_episode(task, EpisodeConfig(seconds=15.0, stop_when_held=False))
    assert "place" in [h.dst for h in result.history]
    assert not result.events and result.cost < 0.035, result.summary()
    assert np.degrees(result.rotation_error_rad) < 5.0


def test_pose_reference_turns_only_in_its_turn_segment():
    start, centre, goal = np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.1, 0.0])
    r1 = pin.exp3(np.array([0.0, 0.0, 1.5]))
    ref = PoseReference(
        np.array([start, centre, centre, goal]), np.eye(3), r1, 0.0, 0.15, 1.5, turn_segment=1
    )
    move_s, turn_s = ref.segment_s[0], ref.segment_s[1]
    assert turn_s == pytest.approx(1.875 * 1.5 / 1.5)  # the turn's time, not the 0.5 s minimum
    assert ref.duration == pytest.approx(float(ref.segment_s.sum()))
    # no rotation while it moves to the centre, all of it there, none on the way on
    early = ref(0.9 * move_s)
    assert np.allclose(early.rotation, np.eye(3)) and np.allclose(early.angular_velocity, 0.0)
    mid = ref(move_s + 0.5 * turn_s)
    assert np.allclose(mid.position, centre)
    assert np.linalg.norm(mid.angular_velocity) > 1.0
    assert np.degrees(rotation_angles(mid.rotation, np.eye(3)[None])[0]) == pytest.approx(
        43.0, abs=0.1
    )
    late = ref(move_s + turn_s + 0.1)
    assert np.allclose(late.rotation, r1) and np.linalg.norm(late.velocity) > 0.0
    with pytest.raises(
        InvalidInput, match=r"turn_segment must be a segment index in \[0, 2\], got 3"
    ):
        PoseReference(np.array([start, centre, centre, goal]), np.eye(3), r1, 0.0, 0.15, 1.5, 3)


@pytest.mark.slow
def test_level4_central_turn_episode():
    """Goal 3 (the cube starts 0.14 m from the centre): turned at the arena centre it reaches
    the goal (measured: cost 0.0001 at 15 s); turned on the way, a finger sat at its torque
    limit and the cube slipped out (cost 0.56)."""
    task = goal_set(4, 4)[3]
    result = run_episode(task, EpisodeConfig(seconds=15.0, stop_when_held=False))
    assert not result.events and result.cost < 0.005, result.summary()


# ---------------------------------------------------------------- reachability (IK)
def _finger_reach():
    from wbc.trifinger.reach import FingerReach

    scene = make_scene("cube")
    ids = [scene.robot.frame_id(scene.frames[f"fingertip{i}"]) for i in range(3)]
    return scene, FingerReach(scene.robot.model, ids)


def _tips(scene, q):
    model = scene.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.array(
        [
            data.oMf[scene.robot.frame_id(scene.frames[f"fingertip{i}"])].translation
            for i in range(3)
        ]
    )


def test_finger_reach_ik_reaches_a_workspace_point_and_not_one_outside():
    scene, reach = _finger_reach()
    home = _tips(scene, HOME_CONFIGURATION)
    targets = home.copy()
    targets[0] = [0.04, 0.06, 0.04]  # in front of finger 0, low: reachable
    targets[1] = [0.0, 0.25, 0.03]  # finger 1 across the arena on finger 0's side: not
    q, residual = reach.solve(HOME_CONFIGURATION, targets)
    model = scene.robot.model
    assert np.all(q >= model.lowerPositionLimit - 1e-12)
    assert np.all(q <= model.upperPositionLimit + 1e-12)
    reached = _tips(scene, q)  # measured by forward kinematics of the IK result
    assert np.linalg.norm(reached[0] - targets[0]) < 1e-3
    assert np.linalg.norm(reached[1] - targets[1]) > 0.05
    assert np.allclose(residual, np.linalg.norm(reached - targets, axis=1), atol=1e-9)
    # the other fingers' targets were their home tips: they stay there
    assert np.linalg.norm(reached[2] - home[2]) < 1e-6
    res = reach.residuals(HOME_CONFIGURATION, 0, np.array([targets[0], [0.0, -0.25, 0.03]]))
    assert res[0] < 1e-3 and res[1] > 0.05


def test_finger_reach_fails_a_posture_whose_link_runs_through_the_object():
    scene, reach = _finger_reach()
    half = np.full(3, 0.0325)
    point = np.array([0.0, -0.0325 - 0.0095, 0.0325])  # the -y face of a centred cube
    # finger 0 (its side at +y) reaches the point, but only through the cube
    free = reach.residuals(HOME_CONFIGURATION, 0, point[None])
    blocked = reach.residuals(
        HOME_CONFIGURATION, 0, point[None], (np.array([0.0, 0.0, 0.0325]), np.eye(3), half)
    )
    assert free[0] < 1e-3 and np.isinf(blocked[0])
    # finger 1 (its side at -y) reaches it from outside
    ok = reach.residuals(
        HOME_CONFIGURATION, 1, point[None], (np.array([0.0, 0.0, 0.0325]), np.eye(3), half)
    )
    assert ok[0] < 1e-3


def test_plan_grasp_with_reach_at_the_arena_edge():
    # L4 goal 15: the cube 14 cm from the centre on finger 1's side: finger 0 reaches no face
    scene, reach = _finger_reach()
    half = 0.5 * np.array(scene.params["cube_size_m"])
    task = goal_set(4, 16, half_sizes_m=half)[15]
    p, r = task.start.position, _rotation(task.start.quaternion)
    tip = float(scene.params["tip_radius_m"])
    fn = lambda i, pts: reach.residuals(HOME_CONFIGURATION, i, pts, (p, r, half))  # noqa: E731
    plain = plan_grasp(half, p, r, tip_radius=tip)
    assert 0 in plain.fingers and plain.unreachable == 0  # not checked
    three = plan_grasp(half, p, r, tip_radius=tip, n_fingers=3, reach=fn)
    assert three.unreachable >= 1 and three.cost >= 100.0
    two = plan_grasp(half, p, r, tip_radius=tip, n_fingers=2, reach=fn)
    assert two.fingers == (1, 2) and two.unreachable == 0
    tips = two.tips_world(p, r)
    assert fn(1, tips[0][None])[0] < 1e-3 and fn(2, tips[1][None])[0] < 1e-3
    n = two.normals_world(r)
    assert n[0] @ n[1] == pytest.approx(-1.0)  # opposite faces


def test_holding_torque_holds_the_finger_still_in_mujoco():
    """g(q) - J^T F from Pinocchio keeps MuJoCo's finger at rest with F on its tip centre; the
    same torque without the force term does not (the check can fail)."""
    scene, reach = _finger_reach()
    m = scene.mj_model
    d = mujoco.MjData(m)
    plant = MujocoPlant(scene)
    q = HOME_CONFIGURATION.copy()
    q[3:6] = [0.3, 0.6, -1.5]  # finger 1 reaching out and down
    force = np.array([0.8, -0.3, -0.5])  # [N] on finger 1's tip (a squeeze and a load)
    tau = np.concatenate(
        [reach.holding_torque(q, i, force if i == 1 else np.zeros(3)) for i in range(3)]
    )
    tip_body = m.body(scene.frames["fingertip1"]).id
    for with_force, expect_still in ((True, True), (False, False)):
        plant.to_mujoco(q, np.zeros(9), d.qpos, d.qvel)
        adr = m.jnt_qposadr[m.body_jntadr[m.body(scene.objects["object"]).id]]
        d.qpos[adr : adr + 3] = [0.5, 0.5, 0.5]  # the object out of the way
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[:9] = tau
        if with_force:
            point = d.site("fingertip1").xpos.copy()
            mujoco.mj_applyFT(m, d, force, np.zeros(3), point, tip_body, d.qfrc_applied)
        mujoco.mj_forward(m, d)
        assert d.ncon == 0
        qacc = np.abs(d.qacc[3:6]).max()  # [rad/s^2]
        assert (qacc < 1e-3) == expect_still, (with_force, d.qacc[3:6])
    # a posture that needs more than HOLD_TORQUE_SHARE of a limit is out of reach
    from wbc.trifinger.reach import HOLD_TORQUE_SHARE

    assert HOLD_TORQUE_SHARE == pytest.approx(0.9)
    box = (np.array([0.0, 0.0, 0.03]), np.eye(3), np.array([0.01, 0.04, 0.03]))
    point = np.array([0.0, 0.045, 0.03])  # on the box's +y face (finger 0 reaches it)
    for hold, out_of_reach in (((0.8, 0.1), False), ((50.0, 0.0), True), ((0.0, 50.0), True)):
        res = reach.residuals(HOME_CONFIGURATION, 0, point[None], box, hold_force=hold)
        assert bool(np.isinf(res[0])) == out_of_reach, hold
    with pytest.raises(InvalidInput, match=r"hold_force must be two forces >= 0 \[N\], got \(-1"):
        reach.residuals(HOME_CONFIGURATION, 0, point[None], box, hold_force=(-1.0, 0.0))


def test_shaft_check_rejects_a_posture_whose_tip_capsule_side_meets_the_cuboid():
    # level-4 cuboid goal 75, its second Into (6.98 s): finger 0's planned tip centre 4 mm
    # below the top edge of a long face, reached with its tip capsule leaning over the
    # cuboid. With the old 12 mm touch sphere the episode pressed the edge with the capsule's
    # side for 2 s, finger 0's sensor at 0 (timeout)
    from wbc.trifinger.reach import FingerReach

    scene = make_scene("cuboid")
    ids = [scene.robot.frame_id(scene.frames[f"fingertip{i}"]) for i in range(3)]
    reach = FingerReach(scene.robot.model, ids, tip_radius_m=scene.params["tip_radius_m"])
    half = np.array([0.01, 0.04, 0.01])
    p = np.array([0.07554, 0.04308, 0.00989])
    quat = np.array([0.602906, -0.369465, 0.602906, 0.369465])  # w, x, y, z
    r = _rotation(quat)
    q0 = np.array([-0.18528, 0.19065, -0.70013, 0.0, 0.9, -2.0, 0.1005, 0.15643, -0.96467])
    tips = {0: np.array([0.11691, 0.014145, 0.014092]), 2: np.array([0.027809, 0.059544, 0.014092])}
    box = (p, r, half)
    for f in (0, 2):
        assert reach.residuals(q0, f, tips[f][None], box)[0] < 1e-4  # the link check passes
    assert np.isinf(reach.residuals(q0, 0, tips[0][None], box, shaft_check=True)[0])
    assert reach.residuals(q0, 2, tips[2][None], box, shaft_check=True)[0] < 1e-4
    assert reach.shaft_clearance(q0, 2, *box) >= 0.01 - 0.001
    # MuJoCo: both tips 1 mm into their faces. Finger 0's capsule side is deeper in the
    # cuboid's edge than its tip sphere is in the face, 12-13 mm from the tip centre: the
    # grasp would hold it there, not at the planned contact
    targets = _tips(scene, q0)
    for f in (0, 2):
        local = (tips[f] - p) @ r
        k = int(np.argmax(np.abs(local) / half))
        targets[f] = tips[f] - 0.001 * np.sign(local[k]) * r[:, k]
    q, residual = reach.solve(q0, targets)
    assert np.all(residual < 1e-5)
    plant = MujocoPlant(scene)
    plant.reset(q)
    plant.set_object_pose("object", p, quat)
    m, d = plant.model, plant.data
    centre = _tips(scene, q)
    for f, name, side in ((0, "finger_tip_link_0", True), (2, "finger_tip_link_240", False)):
        contacts = []  # (distance from the tip centre [m], penetration [m])
        for c in d.contact[: d.ncon]:
            bodies = {
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[g])
                for g in (c.geom1, c.geom2)
            }
            if bodies == {name, "cuboid"}:
                contacts.append((float(np.linalg.norm(c.pos - centre[f])), -float(c.dist)))
        deepest = max(contacts, key=lambda x: x[1])
        assert (deepest[0] > 0.012) == side, contacts
        assert deepest[1] > (0.002 if side else 0.0005), contacts


def test_finger_reach_with_a_limit_margin_fails_a_tip_reached_at_a_joint_limit():
    """A tip placed by a posture with finger 0's middle joint at its lower limit (0 rad),
    as L3 cuboid goal 234 held it: reached without the margin, out of reach with it; a tip
    whose posture keeps every joint clear of its limits is reached either way."""
    scene, reach = _finger_reach()
    lower = scene.robot.model.lowerPositionLimit
    at_limit = HOME_CONFIGURATION.copy()
    at_limit[:3] = [0.25, lower[1], -1.4]
    inside = HOME_CONFIGURATION.copy()
    inside[:3] = [0.25, 0.5, -1.4]
    for q, clear in ((at_limit, False), (inside, True)):
        point = _tips(scene, q)[0][None]
        free = reach.residuals(HOME_CONFIGURATION, 0, point)
        checked = reach.residuals(HOME_CONFIGURATION, 0, point, limit_margin_rad=0.05)
        assert free[0] < 1e-3, free
        if clear:
            assert checked[0] == free[0]
        else:
            assert np.isinf(checked[0])
    for bad in (-0.01, float("nan"), float("inf")):
        with pytest.raises(InvalidInput, match="limit_margin_rad must be finite and >= 0"):
            reach.residuals(HOME_CONFIGURATION, 0, point, limit_margin_rad=bad)


def test_finger_reach_errors():
    from wbc.errors import InvalidShape
    from wbc.trifinger.reach import FingerReach

    scene, reach = _finger_reach()
    with pytest.raises(InvalidShape, match=r"targets \[m\] has shape \(3,\), expected \(3, 3\)"):
        reach.solve(HOME_CONFIGURATION, np.zeros(3))
    with pytest.raises(InvalidShape, match=r"q0 \[rad\] has shape \(3,\), expected \(9,\)"):
        reach.solve(np.zeros(3), np.zeros((3, 3)))
    with pytest.raises(InvalidInput, match="finger must be 0, 1 or 2, got 3"):
        reach.residuals(HOME_CONFIGURATION, 3, np.zeros(3))
    with pytest.raises(InvalidInput, match="tip_frame_ids must be 3 frame ids"):
        FingerReach(scene.robot.model, [1, 2])
    ids = [scene.robot.frame_id(scene.frames[f"fingertip{i}"]) for i in range(3)]
    with pytest.raises(InvalidInput, match=r"tip_radius_m must be > 0 \[m\], got -0.01"):
        FingerReach(scene.robot.model, ids, tip_radius_m=-0.01)


def test_cube_goal_grasp_is_checked_for_reach_at_the_goal():
    # held-out L4 goal 30 at its second Align: the cube turned face-up at the arena centre,
    # to be carried to (102, -50, 82) mm. The grasp planned from where it lies alone put
    # fingers 0 and 2 where their lower links run into the cube at the goal pose (the
    # episode stopped 40-47 mm short, finger 2's upper-to-middle joint at its limit);
    # checked at the goal pose as well, one of them is left out of reach there
    from wbc.trifinger.fsm import TriFingerSystem
    from wbc.trifinger.reach import REACH_TOLERANCE_M

    scene = make_scene("cube")
    task = goal_set(4, 31)[30]
    rotation = np.array([[0.0, 0.996727, -0.08084], [0.0, 0.08084, 0.996727], [1.0, 0.0, 0.0]])
    rotation = pin.Quaternion(rotation).normalized().toRotationMatrix()  # re-orthonormalised
    quaternion = pin.Quaternion(rotation).coeffs()[[3, 0, 1, 2]]  # (w, x, y, z)
    position = np.array([0.000462, -0.00025, 0.032392])
    q = np.array([0.0854, 0.7591, -2.0212, 0.4479, 0.8009, -2.1358, 0.3750, 1.1871, -2.1569])
    tips = np.array(
        [[0.0716, 0.0082, 0.1186], [0.0019, -0.0162, 0.1187], [-0.0704, -0.0119, 0.1186]]
    )
    goal_rotation = _rotation(task.goal.quaternion)

    def unreachable_at_goal(check: bool) -> tuple[int, int]:
        system = TriFingerSystem(scene, task.goal, 4)
        assert system.cube_goal_reach  # the default at level 4
        system.cube_goal_reach = check
        system.estimator.update(0.0, (position, quaternion, 0.0), tips, np.zeros((3, 3)))
        system._q, system.tips = q.copy(), tips.copy()
        system._enter_align()
        prim = system._current_primitive()
        assert prim.kind == "goal" and rotation_angles(prim.rotation, goal_rotation[None])[0] < 1e-6
        reach = system._reach_fn(task.goal.position, goal_rotation, move_end=True)
        at_goal = task.goal.position + system.plan.tips_local @ goal_rotation.T
        res = [reach(i, at_goal[k][None])[0] for k, i in enumerate(system.plan.fingers)]
        return int(np.sum(np.asarray(res) > REACH_TOLERANCE_M)), system.plan.unreachable

    assert unreachable_at_goal(False) == (2, 0)  # not seen where it lies
    assert unreachable_at_goal(True) == (1, 1)  # counted in the plan
