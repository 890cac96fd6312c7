"""The MuJoCo plant bridge: joint mapping, floating base, errors, noise, delay, camera, render."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.camera import TRIFINGER_CAMERA, ObjectPoseCamera
from wbc.errors import InvalidInput, InvalidShape, StructureError, WbcError
from wbc.models.scene import Scene
from wbc.models.trifinger import HOME_CONFIGURATION, build_trifinger
from wbc.plant import MujocoPlant
from wbc.robot import RobotModel

# A free-floating base with two arms. Pinocchio reads the URDF (joint_a before joint_b); the
# MuJoCo model is written by hand with the arms in the other order, so qpos/qvel addresses
# differ from Pinocchio's and the bridge must map them by name.
_URDF = """<robot name="pendulum">
  <link name="base"><inertial><origin xyz="0.01 0 0.02"/><mass value="1.2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.015"/></inertial></link>
  <link name="link_a"><inertial><origin xyz="0 0 -0.2"/><mass value="0.5"/>
    <inertia ixx="0.007" ixy="0" ixz="0" iyy="0.007" iyz="0" izz="0.001"/></inertial></link>
  <link name="link_b"><inertial><origin xyz="0 0.1 0"/><mass value="0.3"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.002"/></inertial></link>
  <joint name="joint_a" type="revolute"><parent link="base"/><child link="link_a"/>
    <origin xyz="0.1 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
  <joint name="joint_b" type="revolute"><parent link="base"/><child link="link_b"/>
    <origin xyz="-0.1 0.05 0"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
</robot>"""


def _pendulum_scene(joint_names: list[str] | None = None, actuators: bool = True) -> Scene:
    robot = RobotModel(pin.buildModelFromXML(_URDF, pin.JointModelFreeFlyer()), name="pendulum")
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    base = spec.worldbody.add_body(
        name="base", pos=[0, 0, 1], ipos=[0.01, 0, 0.02], mass=1.2,
        inertia=[0.01, 0.02, 0.015], explicitinertial=True,
    )  # fmt: skip
    base.add_freejoint(name="root_joint")
    arm_b = base.add_body(
        name="link_b", pos=[-0.1, 0.05, 0], ipos=[0, 0.1, 0], mass=0.3,
        inertia=[0.002, 0.0005, 0.002], explicitinertial=True,
    )  # fmt: skip
    arm_b.add_joint(name="joint_b", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
    arm_a = base.add_body(
        name="link_a", pos=[0.1, 0, 0], ipos=[0, 0, -0.2], mass=0.5,
        inertia=[0.007, 0.007, 0.001], explicitinertial=True,
    )  # fmt: skip
    arm_a.add_joint(name="joint_a", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    ball = spec.worldbody.add_body(name="ball", pos=[0.5, 0, 0.05])
    ball.add_freejoint(name="ball_joint")
    ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], mass=0.2)
    if actuators:
        for name in ["joint_b", "joint_a"]:
            spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    return Scene(
        name="pendulum",
        robot=robot,
        mj_model=spec.compile(),
        joint_names=joint_names or list(robot.joint_names),
        objects={"ball": "ball"},
    )


@pytest.fixture(scope="module")
def pendulum():
    return _pendulum_scene()


@pytest.fixture(scope="module")
def trifinger():
    return build_trifinger()


def _random_state(robot: RobotModel, rng: np.random.Generator):
    return robot.random_configuration(rng), rng.normal(0.0, 1.5, robot.nv)


def test_joint_mapping_by_name(pendulum):
    plant = MujocoPlant(pendulum)
    assert pendulum.robot.joint_names == ["joint_a", "joint_b"]
    m = plant.model
    # MuJoCo stores joint_b first: the bridge maps by name, not by position
    assert m.joint("joint_b").qposadr[0] < m.joint("joint_a").qposadr[0]
    q = pendulum.robot.neutral()
    q[7:] = [0.3, -0.7]
    plant.reset(q)
    assert plant.data.qpos[m.joint("joint_a").qposadr[0]] == pytest.approx(0.3)
    assert plant.data.qpos[m.joint("joint_b").qposadr[0]] == pytest.approx(-0.7)
    plant.apply(np.array([1.5, -2.5]))
    assert plant.data.ctrl[m.actuator("joint_a").id] == pytest.approx(1.5)
    assert plant.data.ctrl[m.actuator("joint_b").id] == pytest.approx(-2.5)


def test_floating_base_round_trip_and_velocities(pendulum):
    plant = MujocoPlant(pendulum)
    m, d = plant.model, plant.data
    model = pendulum.robot.model
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, v = _random_state(pendulum.robot, rng)
        plant.to_mujoco(q, v, d.qpos, d.qvel)
        q2, v2 = plant.to_pinocchio(d.qpos, d.qvel)
        np.testing.assert_allclose(q2, q, atol=1e-14)
        np.testing.assert_allclose(v2, v, atol=1e-14)
        mujoco.mj_forward(m, d)
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        for body in ["base", "link_a", "link_b"]:
            fid = model.getFrameId(body)
            np.testing.assert_allclose(d.body(body).xpos, data.oMf[fid].translation, atol=1e-12)
            twist_mj = np.zeros(6)  # [angular, linear] at the body frame origin (XBODY)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, m.body(body).id, twist_mj, 0)
            twist_pin = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(twist_mj[3:], twist_pin.linear, atol=1e-12)
            np.testing.assert_allclose(twist_mj[:3], twist_pin.angular, atol=1e-12)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, m.body(body).id, twist_mj, 1)
            twist_local = pin.getFrameVelocity(model, data, fid, pin.LOCAL)
            np.testing.assert_allclose(twist_mj[3:], twist_local.linear, atol=1e-12)


def test_floating_base_dynamics_match(pendulum):
    """M_pin = T^T M_mj T with qvel = T v, and free-motion accelerations agree."""
    plant = MujocoPlant(pendulum)
    m, d = plant.model, plant.data
    model = pendulum.robot.model
    data = model.createData()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, v = _random_state(pendulum.robot, rng)
        plant.to_mujoco(q, v, d.qpos, d.qvel)
        mujoco.mj_forward(m, d)
        # qvel = T v (linear in v): the columns of T are the images of the unit vectors
        transform = np.zeros((m.nv, 8))
        for k in range(8):
            plant.to_mujoco(q, np.eye(8)[k], np.zeros(m.nq), transform[:, k])
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        mass_pin = pin.crba(model, data, q)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        np.testing.assert_allclose(transform.T @ full @ transform, mass_pin, atol=1e-12)
        rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
        # free motion under gravity: a_lin_local = R^T a_world - w x v_local
        acc_pin = pin.aba(model, data, q, v, np.zeros(8))
        qacc = d.qacc
        acc_mj = np.empty(8)
        acc_mj[:3] = rotation.T @ qacc[:3] - np.cross(v[3:6], v[:3])
        acc_mj[3:6] = qacc[3:6]
        acc_mj[6:] = qacc[plant._mj_dadr]
        np.testing.assert_allclose(acc_mj, acc_pin, rtol=1e-9, atol=1e-9)


def test_floating_base_state_through_step(pendulum):
    """A free flight measured through the bridge: the base falls at g, momentum is kept."""
    plant = MujocoPlant(pendulum, control_period=0.002)
    q = pendulum.robot.neutral()
    q[:3] = [0.0, 0.0, 1.0]
    v = np.zeros(8)
    v[:3] = [0.2, 0.0, 0.0]  # base frame = world frame at identity orientation
    plant.reset(q, v)
    for _ in range(100):
        plant.apply(np.zeros(2))
        state = plant.step()
    assert state.t == pytest.approx(0.2)
    com = pin.centerOfMass(pendulum.robot.model, pendulum.robot.model.createData(), state.q)
    com0 = pin.centerOfMass(pendulum.robot.model, pendulum.robot.model.createData(), q)
    np.testing.assert_allclose(com - com0, [0.2 * 0.2, 0.0, -0.5 * 9.81 * 0.2**2], atol=1e-3)


def test_floating_base_needs_a_unique_free_joint():
    scene = _pendulum_scene()
    scene.objects = {}  # now the ball's free joint is a candidate too, and not named
    spec_names = [scene.mj_model.joint(j).name for j in range(scene.mj_model.njnt)]
    assert "root_joint" in spec_names
    MujocoPlant(scene)  # the joint named like Pinocchio's root joint wins
    robot = RobotModel(pin.buildModelFromXML(_URDF, pin.JointModelFreeFlyer()))
    robot.model.names[1] = "other_root"
    bad = Scene("p", robot, scene.mj_model, list(robot.joint_names))
    with pytest.raises(
        StructureError, match=r"2 candidate free joints \['root_joint', 'ball_joint'\]"
    ):
        MujocoPlant(bad)


def test_structure_errors(pendulum):
    with pytest.raises(StructureError, match=r"differ from the robot's joint names"):
        MujocoPlant(_pendulum_scene(joint_names=["joint_b", "joint_a"]))
    scene = _pendulum_scene(actuators=False)
    with pytest.raises(
        StructureError, match=r"no joint actuator for robot joints \['joint_a', 'joint_b'\]"
    ):
        MujocoPlant(scene)
    robot = RobotModel(
        pin.buildModelFromXML(_URDF.replace("joint_b", "joint_c"), pin.JointModelFreeFlyer())
    )
    scene = Scene("p", robot, pendulum.mj_model, list(robot.joint_names))
    with pytest.raises(
        StructureError,
        match=r"robot joints \['joint_c'\] are not in the MuJoCo model; "
        r"its joints: \['root_joint', 'joint_b', 'joint_a'",
    ):
        MujocoPlant(scene)


def test_bridge_input_errors(trifinger):
    with pytest.raises(
        InvalidInput,
        match=r"control_period 0.0015 s is not a positive integer multiple of the physics "
        r"timestep 0.001 s",
    ):
        MujocoPlant(trifinger, control_period=0.0015)
    with pytest.raises(InvalidInput, match=r"control_period 0.0 s"):
        MujocoPlant(trifinger, control_period=0.0)
    with pytest.raises(InvalidInput, match=r"delay_steps must be an integer >= 0, got 1.5"):
        MujocoPlant(trifinger, delay_steps=1.5)
    with pytest.raises(InvalidInput, match=r"noise_q must be a finite standard deviation >= 0"):
        MujocoPlant(trifinger, noise_q=-1.0)
    plant = MujocoPlant(trifinger)
    plant.apply(np.full(9, 0.1))
    tau = np.full(9, 0.2)
    tau[4] = np.nan
    with pytest.raises(
        InvalidInput, match=r"non-finite entries for joints \['finger_upper_to_middle_joint_120'\]"
    ):
        plant.apply(tau)
    np.testing.assert_array_equal(plant.data.ctrl, np.full(9, 0.1))  # nothing applied
    with pytest.raises(InvalidShape, match=r"tau has shape \(8,\), expected \(9,\)"):
        plant.apply(np.zeros(8))
    with pytest.raises(InvalidInput, match=r"non-finite"):
        plant.apply(np.full(9, np.inf))
    np.testing.assert_array_equal(plant.data.ctrl, np.full(9, 0.1))
    with pytest.raises(
        InvalidInput, match=r"unknown object role 'cube'; valid roles: \['object'\]"
    ):
        plant.object_pose("cube")
    with pytest.raises(InvalidInput, match=r"unknown object role 'table'"):
        plant.set_object_pose("table", np.zeros(3), np.array([1.0, 0, 0, 0]))
    with pytest.raises(InvalidShape, match=r"quaternion_wxyz has shape \(3,\)"):
        plant.set_object_pose("object", np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidInput, match=r"zero norm"):
        plant.set_object_pose("object", np.zeros(3), np.zeros(4))
    with pytest.raises(InvalidShape, match=r"q has shape \(3,\), expected \(9,\)"):
        plant.reset(np.zeros(3))


def test_control_period_substeps_and_torque_limits(trifinger):
    plant = MujocoPlant(trifinger, control_period=0.005)
    assert plant.n_substeps == 5
    plant.reset(HOME_CONFIGURATION)
    for _ in range(4):
        state = plant.step()
    assert state.t == pytest.approx(0.02)
    np.testing.assert_allclose(plant.torque_upper, 0.396)
    plant.apply(np.full(9, 5.0))  # MuJoCo clamps to the motor limit
    plant.step()
    np.testing.assert_allclose(plant.data.actuator_force, 0.396)


def test_object_pose_and_velocity(trifinger):
    plant = MujocoPlant(trifinger)
    quat = np.array([np.cos(0.3), 0.0, 0.0, np.sin(0.3)])  # 0.6 rad about z
    plant.set_object_pose(
        "object", [0.05, -0.02, 0.1], 2.0 * quat, linear_velocity=[0.1, 0, 0],
        angular_velocity=[0.0, 0.0, 1.0],
    )  # fmt: skip
    position, q_wxyz = plant.object_pose("object")
    np.testing.assert_allclose(position, [0.05, -0.02, 0.1])
    np.testing.assert_allclose(q_wxyz, quat)
    linear, angular = plant.object_velocity("object")
    np.testing.assert_allclose(linear, [0.1, 0, 0])
    np.testing.assert_allclose(angular, [0, 0, 1.0], atol=1e-12)
    twist = np.zeros(6)
    body = plant.model.body(trifinger.objects["object"]).id
    mujoco.mj_objectVelocity(plant.model, plant.data, mujoco.mjtObj.mjOBJ_XBODY, body, twist, 0)
    np.testing.assert_allclose(twist, [0, 0, 1.0, 0.1, 0, 0], atol=1e-12)
    plant.step()  # in flight: falls
    assert plant.object_velocity("object")[0][2] == pytest.approx(-9.81e-3, rel=1e-3)


def test_delay_and_noise(trifinger):
    delayed = MujocoPlant(trifinger, delay_steps=3)
    exact = MujocoPlant(trifinger)
    tau = np.full(9, 0.05)
    history = [exact.reset(HOME_CONFIGURATION)]
    delayed.reset(HOME_CONFIGURATION)
    for k in range(10):
        exact.apply(tau)
        delayed.apply(tau)
        history.append(exact.step())
        measured = delayed.step()
        lag = history[max(k + 1 - 3, 0)]
        assert measured.t == pytest.approx(lag.t)
        np.testing.assert_allclose(measured.q, lag.q, atol=1e-15)
        np.testing.assert_allclose(measured.v, lag.v, atol=1e-15)
    assert not np.allclose(history[-1].v, history[-4].v)  # the state did change
    np.testing.assert_allclose(delayed.true_state().q, history[-1].q, atol=1e-15)

    noisy = [MujocoPlant(trifinger, noise_q=0.01, noise_v=0.1, seed=s) for s in (5, 5, 6)]
    samples = []
    for plant in noisy:
        plant.reset(HOME_CONFIGURATION)
        errors = []
        for _ in range(300):
            state = plant.step()
            truth = plant.true_state()
            errors.append(np.concatenate([state.q - truth.q, state.v - truth.v]))
        samples.append(np.array(errors))
    np.testing.assert_array_equal(samples[0], samples[1])  # seeded
    assert not np.allclose(samples[0], samples[2])
    std_q, std_v = samples[0][:, :9].std(), samples[0][:, 9:].std()
    assert std_q == pytest.approx(0.01, rel=0.1) and std_v == pytest.approx(0.1, rel=0.1)
    assert abs(samples[0][:, :9].mean()) < 0.002


def test_camera_rate_and_delay(trifinger):
    plant = MujocoPlant(trifinger)
    plant.reset(HOME_CONFIGURATION)
    camera = ObjectPoseCamera(
        plant, "object", **{**TRIFINGER_CAMERA, "noise_position_m": 0.0, "noise_rotation_rad": 0.0}
    )
    quat = np.array([1.0, 0, 0, 0])
    stamps = []
    for k in range(400):  # 0.4 s; the object is placed at x = t [m] each tick
        t = k * 0.001
        plant.data.time = t
        plant.set_object_pose("object", [t, 0.0, 0.2], quat)
        position, _, stamp = camera.observe()
        stamps.append(stamp)
        if t < 0.09 - 1e-9:  # primed sample, stamped t0 - delay
            assert stamp == pytest.approx(-0.09) and position[0] == pytest.approx(0.0)
        else:
            expected = np.floor((t - 0.09) / 0.1 + 1e-6) * 0.1  # newest 10 Hz sample, 90 ms old
            assert stamp == pytest.approx(expected) and position[0] == pytest.approx(expected)
    assert sorted(set(np.round(stamps, 6))) == [-0.09, 0.0, 0.1, 0.2, 0.3]
    with pytest.raises(InvalidInput, match=r"t must be finite and not before"):
        camera.observe(0.1)
    with pytest.raises(InvalidInput, match=r"unknown object role 'ball'"):
        ObjectPoseCamera(plant, "ball")


def test_camera_noise(trifinger):
    plant = MujocoPlant(trifinger)
    camera = ObjectPoseCamera(
        plant, "object", noise_position_m=0.002, noise_rotation_rad=np.radians(2.0), seed=1
    )
    truth, quat_true = plant.object_pose("object")
    errors, angles = [], []
    for k in range(1, 2001):
        position, quat, _ = camera.observe(k * 1e-3)
        errors.append(position - truth)
        angles.append(2 * np.arccos(min(1.0, abs(float(quat @ quat_true)))))
    assert np.std(errors) == pytest.approx(0.002, rel=0.1)
    # the angle of a rotation vector with N(0, s^2) per axis has mean s * sqrt(8 / pi)
    assert np.mean(angles) == pytest.approx(np.radians(2.0) * np.sqrt(8 / np.pi), rel=0.1)


def _render_or_skip(plant):
    from wbc.render import Renderer

    try:
        return Renderer(plant.model, width=160, height=120, camera="overview")
    except WbcError as err:
        pytest.skip(f"no offscreen GL context: {err}")


def test_render_frame_and_video(trifinger, tmp_path):
    from wbc.render import VideoRecorder, has_mp4, save_png

    plant = MujocoPlant(trifinger)
    plant.reset(HOME_CONFIGURATION)
    with _render_or_skip(plant) as renderer:
        frame = renderer.render(plant.data)
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # not one colour
    png = save_png(tmp_path / "frame.png", frame)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for force_png in [False, True] if has_mp4() else [True]:
        recorder = VideoRecorder(
            plant,
            tmp_path / f"clip{force_png}.mp4",
            fps=50,
            width=160,
            height=120,
            camera="overview",
            force_png=force_png,
        )
        plant.reset(HOME_CONFIGURATION)
        for _ in range(100):  # 0.1 s at 50 fps: frames at t = 0, 0.02, ..., 0.08
            recorder.capture()
            plant.step()
        assert len(recorder.frames) == 5
        output = recorder.close()
        if force_png:
            assert sorted(p.name for p in output.iterdir())[0] == "frame_00000.png"
            assert len(list(output.iterdir())) == 5
        else:
            assert output.suffix == ".mp4" and output.stat().st_size > 1000


def test_viewer_needs_a_display(trifinger, monkeypatch):
    from wbc.render import launch_viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(WbcError, match=r"no display \(DISPLAY is not set\)"):
        launch_viewer(MujocoPlant(trifinger))
    assert os.environ.get("DISPLAY") is None
