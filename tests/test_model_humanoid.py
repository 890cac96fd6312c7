"""The humanoid scene: Pinocchio and MuJoCo describe the same robot, and it can stand."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput, ModelNotFound
from wbc.models.humanoid import ROBOT_NAMES, build_humanoid

RTOL = 1e-6


@pytest.fixture(scope="module", params=[True, False], ids=["wrists_locked", "wrists_free"])
def scene(request):
    return build_humanoid(table=False, lock_wrists=request.param)


def to_mujoco(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio (q, v) -> MuJoCo (qpos, qvel) and T with qvel = T v.

    Pinocchio: q = [p, qx qy qz qw, joints], v = [v_local, w_local, joints].
    MuJoCo:    qpos = [p, qw qx qy qz, joints], qvel = [v_world, w_local, joints].
    """
    rotation = pin.Quaternion(q[3:7]).toRotationMatrix()  # coeffs x y z w
    qpos = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])
    transform = np.eye(len(v))
    transform[:3, :3] = rotation
    return qpos, transform @ v, transform


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


def random_state(scene, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = scene.robot.random_configuration(rng)
    v = rng.normal(size=scene.robot.nv)
    return q, v


def test_same_joints_and_no_extra_dofs(scene):
    m = scene.mj_model
    assert m.njnt == 1 + scene.robot.na
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert [m.joint(i).name for i in range(1, m.njnt)] == scene.robot.joint_names
    assert scene.joint_names == scene.robot.joint_names
    assert m.nq == scene.robot.nq and m.nv == scene.robot.nv
    assert [m.actuator(i).name for i in range(m.nu)] == scene.robot.joint_names
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], scene.robot.effort_limit)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 0], -scene.robot.effort_limit)
    assert np.all(scene.robot.effort_limit > 0)
    # armature, damping and friction are zero in both models
    for arr in (m.dof_armature, m.dof_damping, m.dof_frictionloss):
        assert np.all(arr == 0)
    for arr in (scene.robot.model.armature, scene.robot.model.damping, scene.robot.model.friction):
        assert np.all(arr == 0)
    lo = m.jnt_range[1:, 0]
    hi = m.jnt_range[1:, 1]
    np.testing.assert_allclose(lo, scene.robot.position_lower)
    np.testing.assert_allclose(hi, scene.robot.position_upper)


@pytest.mark.parametrize("seed", range(5))
def test_dynamics_match(scene, seed):
    pm, m = scene.robot.model, scene.mj_model
    pd, d = pm.createData(), mujoco.MjData(m)
    q, v = random_state(scene, seed)
    qpos, qvel, transform = to_mujoco(q, v)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)

    # mass matrix: qvel = T v  =>  M_pin = T^T M_mj T
    mass_mj = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass_mj)  # mujoco 4 signature
    mass_pin = pin.crba(pm, pd, q)
    mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
    assert rel_err(transform.T @ mass_mj @ transform, mass_pin) < RTOL
    # kinetic energy, convention-free
    assert abs(0.5 * qvel @ mass_mj @ qvel - 0.5 * v @ mass_pin @ v) < RTOL * (v @ mass_pin @ v)

    # bias forces: qvel_dot = T a + T_dot v, T_dot v = [R (w x v_lin); 0]
    rotation = transform[:3, :3]
    tdot_v = np.zeros(m.nv)
    tdot_v[:3] = rotation @ np.cross(v[3:6], v[:3])
    bias_pin = pin.rnea(pm, pd, q, v, np.zeros(pm.nv))
    bias_mj = transform.T @ (d.qfrc_bias + mass_mj @ tdot_v)
    assert rel_err(bias_mj, bias_pin) < RTOL

    # gravity alone
    d.qvel[:] = 0
    mujoco.mj_forward(m, d)
    gravity_pin = pin.computeGeneralizedGravity(pm, pd, q)
    assert rel_err(transform.T @ d.qfrc_bias, gravity_pin) < RTOL


@pytest.mark.parametrize("seed", range(3))
def test_frames_com_and_mass_match(scene, seed):
    pm, m = scene.robot.model, scene.mj_model
    pd, d = pm.createData(), mujoco.MjData(m)
    q, v = random_state(scene, seed)
    d.qpos[:] = to_mujoco(q, v)[0]
    mujoco.mj_forward(m, d)
    pin.framesForwardKinematics(pm, pd, q)
    assert set(scene.frames) == set(scene.sites)
    for role in ("left_foot", "right_foot", "left_hand", "right_hand"):
        assert role in scene.frames
    for role, frame in scene.frames.items():
        placement = pd.oMf[scene.robot.frame_id(frame)]
        site = m.site(scene.sites[role]).id
        assert rel_err(d.site_xpos[site], placement.translation) < RTOL, role
        np.testing.assert_allclose(d.site_xmat[site].reshape(3, 3), placement.rotation, atol=1e-9)
    root = m.body("pelvis").id
    mass = pin.computeTotalMass(pm)
    assert abs(m.body_subtreemass[root] - mass) < RTOL * mass
    assert mass == pytest.approx(scene.params["robot_mass_kg"])
    com = pin.centerOfMass(pm, pd, q)
    assert rel_err(d.subtree_com[root], com) < RTOL


def test_standing_configuration_puts_the_soles_flat_at_zero(scene):
    pm = scene.robot.model
    pd = pm.createData()
    q = scene.params["q_stand"]
    scene.robot.check_configuration(q)
    pin.framesForwardKinematics(pm, pd, q)
    hl, hw = scene.params["foot_length_m"], scene.params["foot_width_m"]
    for side in ("left", "right"):
        sole = pd.oMf[scene.robot.frame_id(scene.frames[f"{side}_foot"])]
        assert abs(sole.translation[2]) < 1e-9
        np.testing.assert_allclose(sole.rotation[:, 2], [0, 0, 1], atol=1e-9)
        corners = np.array(
            [
                pd.oMf[scene.robot.frame_id(scene.frames[f"{side}_foot_corner_{i}"])].translation
                for i in range(4)
            ]
        )
        np.testing.assert_allclose(corners[:, 2], 0.0, atol=1e-9)
        extent = corners.max(axis=0) - corners.min(axis=0)
        np.testing.assert_allclose(np.sort(extent[:2]), np.sort([2 * hl, 2 * hw]), atol=1e-9)
    # the CoM is above the middle of the two sole centres (x) and between the feet (y)
    com = pin.centerOfMass(pm, pd, q)
    soles = [
        pd.oMf[scene.robot.frame_id(scene.frames[f"{s}_foot"])].translation
        for s in ("left", "right")
    ]
    assert abs(com[0] - np.mean(soles, axis=0)[0]) < 1e-6
    assert abs(com[1]) < 0.01
    knees = [q[scene.robot.q_index(f"{s}_knee_joint")] for s in ("left", "right")]
    assert all(k > 0.2 for k in knees)
    # in MuJoCo, lowered by 0.1 mm, exactly the 8 foot spheres touch the floor, 0.1 mm deep
    m = scene.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = to_mujoco(q, np.zeros(scene.robot.nv))[0]
    d.qpos[2] -= 1e-4
    mujoco.mj_forward(m, d)
    floor = m.geom("floor").id
    n = d.ncon
    pairs = np.stack([d.contact.geom1[:n], d.contact.geom2[:n]], axis=1)
    assert np.all(np.any(pairs == floor, axis=1))
    touching = set(pairs[pairs != floor].tolist())
    spheres = {
        m.geom(f"{s}_sole_corner_{i}_sphere").id for s in ("left", "right") for i in range(4)
    }
    assert touching == spheres and n == 8
    np.testing.assert_allclose(d.contact.dist[:n], -1e-4, atol=1e-9)


def test_unknown_robot_lists_valid_names():
    with pytest.raises(ModelNotFound, match=r"'atlas'.*valid robots: \['g1'\]"):
        build_humanoid(robot="atlas")
    assert ROBOT_NAMES == ("g1",)


@pytest.mark.parametrize("mass", [0.0, -3.0, float("nan")])
def test_bad_table_mass(mass):
    with pytest.raises(InvalidInput, match="table_mass_kg must be a finite number > 0"):
        build_humanoid(table_mass_kg=mass)


def from_mujoco(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo (qpos, qvel) -> Pinocchio (q, v)."""
    q = np.concatenate([qpos[:3], qpos[4:7], [qpos[3]], qpos[7:]])
    v = qvel.copy()
    v[:3] = pin.Quaternion(q[3:7]).toRotationMatrix().T @ qvel[:3]
    return q, v


def standing_torques(scene, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Joint PD around q_stand plus contact-consistent gravity compensation.

    The corner forces lam (3 per corner, world axes) that hold the base against gravity are
    the least-norm solution of J_base^T lam = g_base; the joints then apply
    g_joints - J_joints^T lam (the static torques with the feet carrying the robot).
    """
    robot, pm = scene.robot, scene.robot.model
    q_stand = scene.params["q_stand"]
    gravity = pin.computeGeneralizedGravity(pm, data, q)
    pin.computeJointJacobians(pm, data, q)
    pin.updateFramePlacements(pm, data)
    corners = [f for r, f in scene.frames.items() if "_foot_corner_" in r]
    jac = np.vstack(
        [
            pin.getFrameJacobian(pm, data, robot.frame_id(f), pin.LOCAL_WORLD_ALIGNED)[:3]
            for f in corners
        ]
    )
    lam = np.linalg.lstsq(jac[:, :6].T, gravity[:6], rcond=None)[0]
    kp, kd = 50.0, 0.1  # [N·m/rad], [N·m·s/rad]; kd is small for the light ankle-roll links
    return gravity[6:] - jac[:, 6:].T @ lam + kp * (q_stand[7:] - q[7:]) - kd * v[6:]


def test_stands_on_its_feet_with_contact_consistent_gravity_compensation():
    """At q_stand the robot stays standing for 3 s under a simple controller of this test.

    (A plain joint PD plus the floating-base gravity torques g(q)[6:] does not hold it:
    those torques lift the feet instead of carrying the body; it falls within 1 s.)
    """
    scene = build_humanoid(table=True)
    m, pm = scene.mj_model, scene.robot.model
    d, pd = mujoco.MjData(m), pm.createData()
    q_stand = scene.params["q_stand"]
    d.qpos[: scene.robot.nq] = to_mujoco(q_stand, np.zeros(scene.robot.nv))[0]
    mujoco.mj_forward(m, d)
    nq, nv = scene.robot.nq, scene.robot.nv
    for _ in range(int(3.0 / m.opt.timestep)):
        q, v = from_mujoco(d.qpos[:nq], d.qvel[:nv])
        d.ctrl[:] = standing_torques(scene, pd, q, v)
        mujoco.mj_step(m, d)
    q, v = from_mujoco(d.qpos[:nq], d.qvel[:nv])
    tilt = np.arccos(pin.Quaternion(q[3:7]).toRotationMatrix()[2, 2])
    assert abs(q[2] - q_stand[2]) < 0.005  # base height [m]
    assert np.linalg.norm(q[:2] - q_stand[:2]) < 0.01  # base drift [m]
    assert tilt < 0.02  # [rad]
    assert np.max(np.abs(q[7:] - q_stand[7:])) < 0.03  # [rad]
    # the feet carry the weight: the sole touch sensors sum to m g
    weight = scene.params["robot_mass_kg"] * 9.81
    touch = sum(d.sensor(f"{s}_sole_touch").data[0] for s in ("left", "right"))
    assert touch == pytest.approx(weight, rel=0.05)
    # the table was not touched
    np.testing.assert_allclose(d.qpos[nq:], 0.0, atol=1e-6)
