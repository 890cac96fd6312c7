"""TriFinger Pro scene: Pinocchio and MuJoCo agree, sensors and contacts behave."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc.models
from wbc.errors import InvalidInput, ModelNotFound
from wbc.models.trifinger import HOME_CONFIGURATION, build_trifinger
from wbc.plant import MujocoPlant


@pytest.fixture(scope="module")
def scene():
    return build_trifinger()


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


def _tip_ids(scene):
    return [scene.robot.frame_id(scene.frames[f"fingertip{i}"]) for i in range(3)]


def _ik(scene, q, finger, target, iters=50):
    """Position IK of one fingertip (Gauss-Newton in Pinocchio)."""
    model, data = scene.robot.model, scene.robot.model.createData()
    fid = _tip_ids(scene)[finger]
    q = q.copy()
    for _ in range(iters):
        pin.framesForwardKinematics(model, data, q)
        err = target - data.oMf[fid].translation
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        q = np.clip(
            q + np.linalg.lstsq(jac, err, rcond=None)[0],
            scene.robot.position_lower,
            scene.robot.position_upper,
        )
    return q, float(np.linalg.norm(err))


def test_structure_and_params(scene):
    assert scene.robot.nq == scene.robot.nv == 9 and not scene.robot.floating_base
    assert scene.joint_names == scene.robot.joint_names
    m = scene.mj_model
    assert m.nu == 9
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-0.396, 0.396]] * 9)
    np.testing.assert_allclose(scene.params["torque_limit_Nm"], 0.396)
    # joint limits of the URDF in both models
    for k, name in enumerate(scene.robot.joint_names):
        np.testing.assert_allclose(
            m.joint(name).range, [scene.robot.position_lower[k], scene.robot.position_upper[k]]
        )
        assert m.jnt_limited[m.joint(name).id]
    # no armature, damping or dry friction in MuJoCo (Pinocchio has none)
    assert np.all(m.dof_armature == 0) and np.all(m.dof_damping == 0)
    assert np.all(m.dof_frictionloss == 0)
    assert scene.params["cube_mass_kg"] == pytest.approx(0.094)
    body = m.body(scene.objects["object"])
    assert body.mass[0] == pytest.approx(0.094)
    np.testing.assert_allclose(body.inertia, [0.094 * 0.065**2 / 6] * 3, rtol=1e-9)
    cuboid = build_trifinger("cuboid")
    cb = cuboid.mj_model.body(cuboid.objects["object"])
    assert cb.mass[0] == pytest.approx(cuboid.params["cuboid_mass_kg"])
    np.testing.assert_allclose(cuboid.params["cuboid_size_m"], [0.02, 0.08, 0.02])


def test_bad_options_and_registry():
    with pytest.raises(InvalidInput, match=r"unknown object 'sphere'; valid objects: \['cube'"):
        build_trifinger("sphere")
    with pytest.raises(ModelNotFound, match=r"unknown model 'nope'; valid models: \[.*'trifinger'"):
        wbc.models.load("nope")
    assert wbc.models.load("trifinger", object="none").objects == {}


def test_dynamics_match_pinocchio(scene):
    """Mass matrix, bias forces, gravity and tip positions agree on random states."""
    plant = MujocoPlant(scene)
    m, d = plant.model, plant.data
    model = scene.robot.model
    data = model.createData()
    rng = np.random.default_rng(7)
    idx = plant._mj_dadr
    worst = dict.fromkeys(["M", "h", "g", "tip"], 0.0)
    for _ in range(20):
        q = scene.robot.random_configuration(rng)
        v = rng.normal(0.0, 2.0, 9)
        plant.to_mujoco(q, v, d.qpos, d.qvel)
        mujoco.mj_forward(m, d)
        mass = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, mass)
        mass_pin = pin.crba(model, data, q)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        worst["M"] = max(worst["M"], _rel(mass[np.ix_(idx, idx)], mass_pin))
        worst["h"] = max(worst["h"], _rel(d.qfrc_bias[idx], pin.rnea(model, data, q, v, 0 * v)))
        pin.framesForwardKinematics(model, data, q)
        roles = ["fingertip0", "fingertip1", "fingertip2"]
        for role, fid in zip(roles, _tip_ids(scene), strict=True):
            err = np.abs(plant.site_position(role) - data.oMf[fid].translation).max()
            worst["tip"] = max(worst["tip"], err)
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        worst["g"] = max(worst["g"], _rel(d.qfrc_bias[idx], gravity))
    assert worst["M"] < 1e-6 and worst["h"] < 1e-6 and worst["g"] < 1e-6, worst
    assert worst["tip"] < 1e-9, worst


def test_gravity_compensation_holds_still(scene):
    plant = MujocoPlant(scene)
    model = scene.robot.model
    data = model.createData()
    state = plant.reset(HOME_CONFIGURATION)
    tips_start = np.array([plant.site_position(f"fingertip{i}") for i in range(3)])
    for _ in range(5000):  # 5 s
        plant.apply(pin.computeGeneralizedGravity(model, data, state.q))
        state = plant.step()
    assert state.t == pytest.approx(5.0)
    tips_end = np.array([plant.site_position(f"fingertip{i}") for i in range(3)])
    assert np.abs(tips_end - tips_start).max() < 1e-3
    # without compensation the fingers fall (the check above can fail)
    plant.reset(HOME_CONFIGURATION)
    for _ in range(200):
        plant.apply(np.zeros(9))
        plant.step()
    assert np.abs(plant.site_position("fingertip0") - tips_start[0]).max() > 5e-3


def test_fingertip_sensor_reads_pressing_force():
    """Press tip 0 down on the table with f = 1 N via tau = g + J^T f: the sensors read 1 N."""
    scene = build_trifinger("none")
    q0, err = _ik(scene, HOME_CONFIGURATION, 0, np.array([0.12, 0.0, 0.01]))
    assert err < 1e-9
    plant = MujocoPlant(scene)
    state = plant.reset(q0)
    assert state.sensors["fingertip0_touch"][0] == 0.0
    np.testing.assert_array_equal(state.sensors["fingertip0_force"], np.zeros(3))
    assert state.sensors["fingertip0_tip_force"][0] == pytest.approx(0.05)
    model, data = scene.robot.model, scene.robot.model.createData()
    fid = _tip_ids(scene)[0]
    force_down_N = 1.0
    for _ in range(1000):
        jac = pin.computeFrameJacobian(model, data, state.q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        tau = pin.computeGeneralizedGravity(model, data, state.q)
        tau += jac.T @ np.array([0.0, 0.0, -force_down_N]) - 0.01 * state.v
        assert np.all(np.abs(tau) < 0.396)  # within the motor limits: nothing clipped
        plant.apply(tau)
        state = plant.step()
    s = state.sensors
    assert s["fingertip0_touch"][0] == pytest.approx(force_down_N, rel=0.02)
    # the table pushes the tip up
    np.testing.assert_allclose(s["fingertip0_force"], [0.0, 0.0, force_down_N], atol=0.02)
    assert s["fingertip0_tip_force"][0] == pytest.approx(0.05 + force_down_N / 5.0, abs=0.005)
    assert s["fingertip1_touch"][0] == 0.0 and s["fingertip2_touch"][0] == 0.0


def test_touch_sensor_counts_every_contact_of_the_tip_link():
    """As trifinger_simulation's tip force (every contact of the tip link): the cuboid's top
    edge pressed by the side of finger 0's tip capsule, 12-13 mm from the tip centre (the
    posture of level-4 cuboid goal 75's second Into), is felt, and the reading is the sum of
    the normal forces of the tip's contacts."""
    scene = build_trifinger("cuboid")
    q = np.array([-0.10661, 0.31976, -0.88868, 0.0, 0.9, -2.0, 0.18142, 0.09645, -0.94743])
    plant = MujocoPlant(scene)
    plant.reset(q)
    quat_wxyz = np.array([0.602906, -0.369465, 0.602906, 0.369465])
    plant.set_object_pose("object", np.array([0.07554, 0.04308, 0.00989]), quat_wxyz)
    m, d = plant.model, plant.data
    tip_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "finger_tip_link_0")
    centre = plant.site_position("fingertip0")
    normal_N, distance_m = 0.0, []
    for i in range(d.ncon):
        c = d.contact[i]
        if tip_body in (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]):
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            normal_N += f[0]
            distance_m.append(float(np.linalg.norm(c.pos - centre)))
    assert max(distance_m) > 0.012  # a contact off the old 12 mm sensor sphere
    touch = plant.true_state().sensors["fingertip0_touch"][0]
    assert touch > 0.2
    assert touch == pytest.approx(normal_N, rel=1e-6)


def test_cube_rests_and_a_fingertip_pushes_it(scene):
    plant = MujocoPlant(scene)
    start, end = np.array([0.11, 0.0, 0.03]), np.array([0.0, 0.0, 0.03])
    q0, _ = _ik(scene, HOME_CONFIGURATION, 0, start)
    state = plant.reset(q0)
    model, data = scene.robot.model, scene.robot.model.createData()
    fid = _tip_ids(scene)[0]
    max_push_N = 0.0
    for k in range(2500):
        t = k * plant.control_period
        if k == 500:  # resting for 0.5 s: on the table, still
            position, quat = plant.object_pose("object")
            assert position[2] == pytest.approx(0.0325, abs=1e-3)
            np.testing.assert_allclose(position[:2], 0.0, atol=1e-6)
            assert np.abs(np.concatenate(plant.object_velocity("object"))).max() < 1e-3
        target = start + np.clip((t - 0.5) / 1.5, 0.0, 1.0) * (end - start)
        pin.framesForwardKinematics(model, data, state.q)
        jac = pin.computeFrameJacobian(model, data, state.q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        force = 200.0 * (target - data.oMf[fid].translation) - 5.0 * (jac @ state.v)
        tau = pin.computeGeneralizedGravity(model, data, state.q)
        tau[:3] += (jac.T @ force)[:3]
        tau[3:] += 0.5 * (q0[3:] - state.q[3:]) - 0.02 * state.v[3:]
        plant.apply(tau)
        state = plant.step()
        max_push_N = max(max_push_N, state.sensors["fingertip0_touch"][0])
    position, _ = plant.object_pose("object")
    assert position[0] < -0.02  # pushed along -x by more than 2 cm
    assert abs(position[1]) < 0.005 and position[2] == pytest.approx(0.0325, abs=1e-3)
    # sliding needs about mu m g = 0.5 * 0.094 * 9.81 = 0.46 N
    assert 0.3 < max_push_N < 2.0


@pytest.mark.parametrize("direction_deg", [0.0, 100.0, 217.0])
def test_arena_wall_stops_the_cube(scene, direction_deg):
    """Thrown outward at 1 m/s from r = 0.1 m, the cube hits the wall at r = 0.195 m."""
    plant = MujocoPlant(scene)
    plant.reset(HOME_CONFIGURATION)
    phi = np.radians(direction_deg)
    radial = np.array([np.cos(phi), np.sin(phi), 0.0])
    plant.set_object_pose(
        "object", 0.1 * radial + [0, 0, 0.0325], [1.0, 0, 0, 0], linear_velocity=1.0 * radial
    )
    corners = 0.0325 * np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    reach = 0.0  # farthest advance of a low cube corner (z < 0.03 m) along the throw [m]
    for _ in range(300):
        plant.step()
        position, quat = plant.object_pose("object")
        rotation = pin.Quaternion(quat[0], *quat[1:]).toRotationMatrix()
        points = position + corners @ rotation.T
        low = points[points[:, 2] < 0.03]  # the top corners may reach into the flared part
        reach = max(reach, float((low @ radial).max()))
    # the low wall is a 24-sided polygon whose inner faces lie within 0.195 / cos 7.5 deg of
    # the axis; along a direction up to 7.5 deg off a face's normal that is <= 0.195 / cos²;
    # 4 mm for the soft contact: a corner-first impact at 1 m/s (217 deg, the cube's diagonal)
    # sinks ~3 mm into the wall (measured reach 0.1974 / 0.1990 / 0.2010 m at 0 / 100 / 217 deg)
    assert 0.19 < reach < 0.195 / np.cos(np.pi / 24) ** 2 + 0.004
    # it would have slid to r = 0.1 + 1^2 / (2 * 0.5 * 9.81) = 0.20 (centre) without the wall
    assert float(radial @ plant.object_pose("object")[0]) < 0.17


def test_three_fingertips_grasp_and_lift_the_cube(scene):
    """Tip impedance (150 N/m) to points 10 mm inside the faces, then 6 cm up: friction lifts."""
    plant = MujocoPlant(scene)
    model, data = scene.robot.model, scene.robot.model.createData()
    fids = _tip_ids(scene)
    state = plant.reset(HOME_CONFIGURATION)
    pin.framesForwardKinematics(model, data, state.q)
    home = np.array([data.oMf[f].translation.copy() for f in fids])
    directions = home[:, :2] / np.linalg.norm(home[:, :2], axis=1, keepdims=True)

    def on_cube(offset_m: float) -> np.ndarray:  # along each tip's direction, at half height
        scale = 0.0325 / np.abs(directions).max(axis=1, keepdims=True) + offset_m
        return np.hstack([directions * scale, np.full((3, 1), 0.0325)])

    pre, squeeze = on_cube(0.03), on_cube(-0.01)
    lift = np.array([0.0, 0.0, 0.06])
    for k in range(3500):
        t = k * plant.control_period
        if t < 1.0:
            target = home + min(t / 0.8, 1.0) * (pre - home)
        elif t < 1.5:
            target = pre + min((t - 1.0) / 0.4, 1.0) * (squeeze - pre)
        else:
            target = squeeze + lift * np.clip((t - 1.7) / 1.5, 0.0, 1.0)
        pin.computeJointJacobians(model, data, state.q)
        pin.updateFramePlacements(model, data)
        tau = pin.computeGeneralizedGravity(model, data, state.q)
        for i, fid in enumerate(fids):
            jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            tau += jac.T @ (150.0 * (target[i] - data.oMf[fid].translation) - 3.0 * (jac @ state.v))
        plant.apply(tau)
        state = plant.step()
    position, _ = plant.object_pose("object")
    assert position[2] > 0.0325 + 0.05  # lifted by more than 5 cm
    assert np.linalg.norm(position[:2]) < 0.01
    touch = [state.sensors[f"fingertip{i}_touch"][0] for i in range(3)]
    assert min(touch) > 0.5, touch


@pytest.mark.parametrize("object_name", ["cube", "cuboid"])
def test_object_is_a_uniform_box(object_name):
    """The object's centre of mass is its geometric centre and its inertia is the uniform
    box's, in any pose (a regression: the compiled model once had the cube's centre of mass on
    the centre of a face, 32.5 mm off, so a held or released cube tipped)."""
    scene = build_trifinger(object_name)
    model, data = scene.mj_model, mujoco.MjData(scene.mj_model)
    body = model.body(scene.objects["object"])
    geom = model.geom(f"{object_name}_geom")
    adr = model.jnt_qposadr[model.body_jntadr[body.id]]
    rng = np.random.default_rng(0)
    for _ in range(5):
        quat = rng.normal(size=4)
        data.qpos[adr : adr + 7] = np.r_[
            rng.uniform(-0.1, 0.1, 2), 0.05, quat / np.linalg.norm(quat)
        ]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xipos[body.id], data.geom_xpos[geom.id], atol=1e-12)
    half = np.asarray(scene.params[f"{object_name}_size_m"]) / 2
    mass = scene.params[f"{object_name}_mass_kg"]
    expected = mass / 3.0 * (np.sum(half**2) - half**2)  # m/12 (b² + c²) with full sides
    np.testing.assert_allclose(model.body_inertia[body.id], expected, rtol=1e-12)
    assert model.body_mass[body.id] == pytest.approx(mass)
