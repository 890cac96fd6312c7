"""The Panda peg-in-hole scene: Pinocchio and MuJoCo agree, and the peg / hole contact is real.

Raw MuJoCo is used (``mj_step``, ``data.ctrl``, ``data.qfrc_applied``) so the tests do not
depend on the plant bridge. Prescribed motions are straight peg-tip paths solved by damped
least-squares IK in Pinocchio and tracked by a computed-torque joint PD (Pinocchio ``M``
and ``h``), so contact forces come only from the peg / hole geometry.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput, InvalidJoint
from wbc.models import load
from wbc.models.panda import (
    CONES,
    EFFORT_LIMITS_NM,
    INTEGRATORS,
    JOINT_NAMES,
    PENETRATION_20N_MM,
    build_panda,
    measure_penetration,
    solve_peg_tip_ik,
)

PEG_SIZES_MM = (25.0, 29.0, 29.5)  # 5, 1 and 0.5 mm clearance in the 30 mm hole
RELATIVE_TOL = 1e-6
GRAVITY = 9.81


@pytest.fixture(scope="module")
def scene():
    return build_panda()


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


# ---------------------------------------------------------------------- model agreement
def test_joint_sets_and_actuators_match(scene):
    m = scene.mj_model
    mj_joints = [m.joint(i).name for i in range(m.njnt)]
    assert mj_joints == list(JOINT_NAMES) == scene.robot.joint_names == scene.joint_names
    assert m.nq == m.nv == scene.robot.nv == 7
    assert [m.actuator(i).name for i in range(m.nu)] == list(JOINT_NAMES)
    limits = np.array([EFFORT_LIMITS_NM[j] for j in JOINT_NAMES])
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], limits)
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 0], -limits)
    np.testing.assert_array_equal(limits, [87, 87, 87, 87, 12, 12, 12])
    # no friction, damping or rotor inertia in either model
    for arr in (m.dof_damping, m.dof_frictionloss, m.dof_armature):
        np.testing.assert_array_equal(arr, 0.0)
    for arr in (scene.robot.model.damping, scene.robot.model.friction, scene.robot.model.armature):
        np.testing.assert_array_equal(arr, 0.0)
    # the joint ranges are the URDF's in both
    np.testing.assert_allclose(m.jnt_range[:, 0], scene.robot.position_lower, atol=1e-12)
    np.testing.assert_allclose(m.jnt_range[:, 1], scene.robot.position_upper, atol=1e-12)


@pytest.mark.parametrize("peg_size_mm", [29.0, None])
def test_pinocchio_and_mujoco_dynamics_agree(peg_size_mm):
    scene = build_panda(peg_size_mm=peg_size_mm)
    m, data = scene.mj_model, scene.make_data()
    model = scene.robot.model
    pdata = model.createData()
    rng = np.random.default_rng(7)
    mass_mj = np.zeros((7, 7))
    for _ in range(20):
        q = scene.robot.random_configuration(rng)
        v = rng.uniform(-2.0, 2.0, 7)
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_forward(m, data)
        mujoco.mj_fullM(m, data, mass_mj)
        mass_pin = pin.crba(model, pdata, q)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        assert _relative_error(mass_mj, mass_pin) < RELATIVE_TOL
        bias_pin = pin.rnea(model, pdata, q, v, np.zeros(7))
        assert _relative_error(data.qfrc_bias, bias_pin) < RELATIVE_TOL
        pin.framesForwardKinematics(model, pdata, q)
        for role in scene.frames.keys() & scene.sites.keys():
            placement = pdata.oMf[scene.robot.frame_id(scene.frames[role])]
            site = data.site(scene.sites[role])
            np.testing.assert_allclose(site.xpos, placement.translation, atol=1e-9)
            np.testing.assert_allclose(site.xmat.reshape(3, 3), placement.rotation, atol=1e-9)
        data.qvel[:] = 0.0
        mujoco.mj_forward(m, data)
        gravity_pin = pin.computeGeneralizedGravity(model, pdata, q)
        assert _relative_error(data.qfrc_bias, gravity_pin) < RELATIVE_TOL
    mass_total_mj = m.body_subtreemass[m.body("panda_link1").id]
    assert abs(mass_total_mj - pin.computeTotalMass(model)) < RELATIVE_TOL * mass_total_mj
    peg_kg = 0.0 if peg_size_mm is None else scene.params["peg_mass_kg"]
    # link1..link7 + hand + 2 fingers of the URDF, plus the peg
    assert mass_total_mj == pytest.approx(16.822132 + peg_kg, rel=1e-12)


def test_roles_are_frames_and_sites(scene):
    assert {"hand", "peg_tip", "wrist_ft"} <= scene.frames.keys() & scene.sites.keys()
    assert scene.sites["hole"] == "hole"
    for frame in scene.frames.values():
        assert scene.robot.has_frame(frame)
    hole = scene.make_data()
    mujoco.mj_forward(scene.mj_model, hole)
    np.testing.assert_allclose(hole.site("hole").xpos, scene.params["hole_position_m"], atol=1e-12)
    # the peg tip is peg_length below the sensor site, along the hand's z axis
    model, pdata = scene.robot.model, scene.robot.model.createData()
    pin.framesForwardKinematics(model, pdata, scene.robot.neutral())
    tip = pdata.oMf[scene.robot.frame_id("peg_tip")]
    ft = pdata.oMf[scene.robot.frame_id("wrist_ft")]
    np.testing.assert_allclose(
        ft.actInv(tip).translation, [0, 0, scene.params["peg_length_mm"] / 1000], atol=1e-12
    )


def test_start_posture_puts_the_aligned_peg_above_the_hole(scene):
    model, pdata = scene.robot.model, scene.robot.model.createData()
    pin.framesForwardKinematics(model, pdata, np.asarray(scene.params["q_above_hole_rad"]))
    tip = pdata.oMf[scene.robot.frame_id("peg_tip")]
    hole = np.asarray(scene.params["hole_position_m"])
    np.testing.assert_allclose(tip.translation, hole + [0, 0, 0.05], atol=1e-9)
    np.testing.assert_allclose(tip.rotation, scene.params["hand_rotation_for_insertion"], atol=1e-9)


def test_registry_builds_panda():
    scene = load("panda", peg_size_mm=25.0)
    assert scene.name == "panda"
    assert scene.params["clearance_mm"] == pytest.approx(5.0)


# ---------------------------------------------------------------------- gravity compensation
def test_gravity_compensation_holds_the_robot_for_5_s(scene):
    m, data = scene.mj_model, scene.make_data()
    model, pdata = scene.robot.model, scene.robot.model.createData()
    starts = [
        np.asarray(scene.params["q_above_hole_rad"]),
        np.array([0.5, 0.3, -0.4, -1.8, 0.6, 2.0, -0.3]),
    ]
    for q0 in starts:
        data.qpos[:], data.qvel[:] = q0, 0.0
        mujoco.mj_forward(m, data)
        tip0 = data.site("peg_tip").xpos.copy()
        for _ in range(int(round(5.0 / m.opt.timestep))):
            data.ctrl[:] = pin.computeGeneralizedGravity(model, pdata, data.qpos)
            mujoco.mj_step(m, data)
        drift_m = np.linalg.norm(data.site("peg_tip").xpos - tip0)
        assert drift_m < 1e-3, f"peg tip drifted {1000 * drift_m:.3f} mm in 5 s"
        assert data.ncon == 0


# ---------------------------------------------------------------------- contact
def test_penetration_under_20_N_is_well_below_the_clearance(scene):
    result = measure_penetration(scene, load_n=20.0)
    assert result["normal_force_n"] == pytest.approx(20.0, rel=0.01)
    assert 0.0 < result["penetration_mm"] < 0.1 * 0.5  # 10 % of the smallest clearance
    # the figure stated in params is the measured one
    assert scene.params["penetration_20N_mm"] == PENETRATION_20N_MM
    assert result["penetration_mm"] == pytest.approx(PENETRATION_20N_MM, rel=0.1)


def test_default_mujoco_contact_would_be_too_soft():
    """MuJoCo's default solref / solimp penetrate > 250x more: the chosen values matter."""
    soft = build_panda(solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
    assert soft.params["penetration_20N_mm"] is None
    assert measure_penetration(soft)["penetration_mm"] > 250 * PENETRATION_20N_MM


def _straight_path(scene, waypoints_m, step_m=0.001):
    """IK solutions every ``step_m`` along a polyline of peg-tip positions (hand down)."""
    points = [waypoints_m[0]]
    for a, b in zip(waypoints_m[:-1], waypoints_m[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        points += [a + (b - a) * s for s in np.arange(1, n + 1) / n]
    q, path = None, []
    for p in points:
        q = solve_peg_tip_ik(scene, p, q_init=q)
        path.append(q)
    return np.array(path)


def _track(scene, waypoints_m, *, speed_m_s=0.02, settle_s=0.5, kp=400.0):
    """Track a peg-tip polyline (relative to the hole entrance) with a computed-torque joint PD.

    Returns the final peg tip / top positions relative to the entrance, the largest peg
    penetration during the run, and the final contact and wrist forces (world frame).
    """
    m, data = scene.mj_model, scene.make_data()
    model, pdata = scene.robot.model, scene.robot.model.createData()
    hole = np.asarray(scene.params["hole_position_m"])
    path = _straight_path(scene, np.asarray(waypoints_m, float) + hole)
    times = np.arange(len(path)) * 0.001 / speed_m_s
    data.qpos[:] = path[0]
    kd = 2.0 * np.sqrt(kp)
    peg = m.geom("peg").id
    penetration_m = 0.0
    for _ in range(int(round((times[-1] + settle_s) / m.opt.timestep))):
        k = min(np.searchsorted(times, data.time), len(path) - 1)
        q_ref = path[k]
        q, v = data.qpos.copy(), data.qvel.copy()
        mass = pin.crba(model, pdata, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        data.ctrl[:] = mass @ (kp * (q_ref - q) - kd * v) + pin.rnea(model, pdata, q, v, 0 * v)
        mujoco.mj_step(m, data)
        contacts = data.contact[: data.ncon]
        dists = [c.dist for c in contacts if peg in (c.geom1, c.geom2)]
        penetration_m = max(penetration_m, -min(dists, default=0.0))
    contact_force_world = np.zeros(3)
    wrench = np.zeros(6)
    for i in range(data.ncon):
        c = data.contact[i]
        if peg in (c.geom1, c.geom2):
            mujoco.mj_contactForce(m, data, i, wrench)
            f = c.frame.reshape(3, 3).T @ wrench[:3]  # on geom2, world frame
            contact_force_world += f if c.geom2 == peg else -f
    rotation_ft = data.site("wrist_ft").xmat.reshape(3, 3)
    return {
        "tip_m": data.site("peg_tip").xpos - hole,
        "top_m": data.site("wrist_ft").xpos - hole,
        "penetration_mm": 1000.0 * penetration_m,
        "contact_force_world_n": contact_force_world,
        "ft_force_world_n": rotation_ft @ data.sensor("wrist_force").data,
    }


@pytest.mark.parametrize("peg_size_mm", PEG_SIZES_MM)
@pytest.mark.parametrize("offset_fraction", [0.0, 0.4])
def test_insertion_succeeds_within_the_clearance(peg_size_mm, offset_fraction):
    """A straight descent with a lateral offset below the per-side gap reaches the target."""
    scene = build_panda(peg_size_mm=peg_size_mm)
    offset_m = offset_fraction * scene.params["clearance_mm"] / 1000
    target_m = scene.params["insert_depth_mm"] / 1000
    result = _track(scene, [(offset_m, 0, 0.02), (offset_m, 0, -target_m - 0.005)], settle_s=0.3)
    depth_m = -result["tip_m"][2]
    assert depth_m >= target_m, f"peg reached {1000 * depth_m:.2f} mm, target {1000 * target_m}"
    assert result["penetration_mm"] < 0.1


@pytest.mark.parametrize("peg_size_mm", PEG_SIZES_MM)
def test_insertion_is_blocked_when_misaligned_by_more_than_the_clearance(peg_size_mm):
    scene = build_panda(peg_size_mm=peg_size_mm)
    offset_m = 1.5 * scene.params["clearance_mm"] / 1000
    target_m = scene.params["insert_depth_mm"] / 1000
    result = _track(scene, [(offset_m, 0, 0.02), (offset_m, 0, -target_m - 0.005)])
    assert -result["tip_m"][2] < 0.001, f"peg went {-1000 * result['tip_m'][2]:.2f} mm deep"
    assert result["penetration_mm"] < 0.1
    # the wall top carries the push (> 50 N), and the wrist sensor sees it: at rest the hand's
    # force on the peg balances the contact force and the peg's weight
    contact = result["contact_force_world_n"]
    assert contact[2] > 50.0
    weight = np.array([0.0, 0.0, -scene.params["peg_mass_kg"] * GRAVITY])
    np.testing.assert_allclose(
        result["ft_force_world_n"], -contact - weight, atol=0.02 * contact[2]
    )


@pytest.mark.parametrize("peg_size_mm", PEG_SIZES_MM)
def test_hole_walls_confine_the_peg_to_the_clearance(peg_size_mm):
    """Inside the hole a 4 mm lateral command moves the peg's axis by half the clearance only.

    The peg tilts against the entrance edge, so its axis is measured where it crosses the
    entrance plane: there it must sit ``clearance / 2`` from the hole centre.
    """
    scene = build_panda(peg_size_mm=peg_size_mm)
    result = _track(scene, [(0, 0, 0.01), (0, 0, -0.02), (0.004, 0, -0.02)])
    tip, top = result["tip_m"], result["top_m"]
    axis_x_at_entrance_m = tip[0] + (top[0] - tip[0]) * (-tip[2]) / (top[2] - tip[2])
    half_gap_m = scene.params["clearance_mm"] / 2000
    assert abs(axis_x_at_entrance_m - half_gap_m) < 2e-5, (
        f"axis at {1000 * axis_x_at_entrance_m:.4f} mm, half clearance {1000 * half_gap_m} mm"
    )
    assert result["penetration_mm"] < 0.1


def test_wrist_sensor_reads_the_peg_weight_in_free_space(scene):
    m, data = scene.mj_model, scene.make_data()
    hole = np.asarray(scene.params["hole_position_m"])
    data.qpos[:] = solve_peg_tip_ik(scene, hole + [0.0, 0.0, 0.1])
    # gravity compensation: no acceleration, so the sensor sees the static load only
    model = scene.robot.model
    data.ctrl[:] = pin.computeGeneralizedGravity(model, model.createData(), data.qpos)
    mujoco.mj_forward(m, data)
    np.testing.assert_allclose(data.qacc, 0.0, atol=1e-9)
    weight_n = scene.params["peg_mass_kg"] * GRAVITY
    np.testing.assert_allclose(data.sensor("wrist_force").data, [0, 0, -weight_n], atol=1e-6)
    np.testing.assert_allclose(data.sensor("wrist_torque").data, 0.0, atol=1e-9)


# ---------------------------------------------------------------------- options and errors
def test_plant_friction_is_in_mujoco_only():
    scene = build_panda(plant_friction=True, frictionloss_nm={"panda_joint1": 2.0})
    m = scene.mj_model
    expected = [2.0, 1.5, 1.5, 1.5, 0.5, 0.5, 0.5]
    np.testing.assert_array_equal(m.dof_frictionloss, expected)
    np.testing.assert_array_equal(m.dof_damping, [0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1])
    assert list(scene.params["plant_frictionloss_nm"].values()) == expected
    np.testing.assert_array_equal(scene.robot.model.friction, 0.0)
    np.testing.assert_array_equal(scene.robot.model.damping, 0.0)
    # per-joint values without plant_friction would be silently unused: refused
    with pytest.raises(InvalidInput, match="only used with plant_friction=True"):
        build_panda(frictionloss_nm={"panda_joint1": 2.0})


@pytest.mark.parametrize("peg_size_mm", [30.0, 31.0])
def test_peg_that_does_not_fit_is_rejected(peg_size_mm):
    with pytest.raises(InvalidInput, match=rf"peg_size_mm {peg_size_mm} does not fit.*30\.0"):
        build_panda(peg_size_mm=peg_size_mm, hole_size_mm=30.0)


@pytest.mark.parametrize(("option", "valid"), [("cone", CONES), ("integrator", INTEGRATORS)])
def test_unknown_option_names_the_valid_choices(option, valid):
    with pytest.raises(InvalidInput, match=f"unknown {option} 'bogus'") as info:
        build_panda(**{option: "bogus"})
    for name in valid:
        assert repr(name) in str(info.value)


def test_bad_values_are_rejected():
    with pytest.raises(InvalidInput, match="peg_size_mm must be a positive"):
        build_panda(peg_size_mm=-1.0)
    with pytest.raises(InvalidInput, match=r"solref .* 2 \* timestep"):
        build_panda(solref=(0.001, 1.0))
    with pytest.raises(InvalidInput, match="noslip_iterations must be"):
        build_panda(noslip_iterations=-1)
    with pytest.raises(InvalidInput, match="deeper than the hole"):
        build_panda(insert_depth_mm=50.0)
    with pytest.raises(InvalidJoint, match="panda_joint1") as info:
        build_panda(plant_friction=True, frictionloss_nm={"panda_finger_joint1": 1.0})
    assert "panda_finger_joint1" in str(info.value)
    with pytest.raises(InvalidInput, match="no IK solution"):
        solve_peg_tip_ik(build_panda(), np.array([2.0, 0.0, 0.0]))


def test_plant_bridge_runs_the_scene(scene):
    """The scene plugs into MujocoPlant: joints map by name, wrist sensors are read."""
    from wbc.plant import MujocoPlant

    plant = MujocoPlant(scene, control_period=0.002)
    q0 = np.asarray(scene.params["q_above_hole_rad"])
    plant.reset(q0, np.zeros(7))
    model, pdata = scene.robot.model, scene.robot.model.createData()
    for _ in range(250):
        state = plant.read()
        plant.apply(pin.computeGeneralizedGravity(model, pdata, state.q))
        plant.step()
    state = plant.read()
    assert state.t == pytest.approx(0.5)
    np.testing.assert_allclose(state.q, q0, atol=1e-9)
    weight_n = scene.params["peg_mass_kg"] * GRAVITY
    np.testing.assert_allclose(state.sensors["wrist_force"], [0, 0, -weight_n], atol=1e-6)
    hole = np.asarray(scene.params["hole_position_m"])
    np.testing.assert_allclose(plant.site_position("peg_tip"), hole + [0, 0, 0.05], atol=1e-9)


def test_hole_base_is_a_mocap_body_that_moves_the_hole(scene):
    m, data = scene.mj_model, scene.make_data()
    body = m.body(scene.params["hole_body"])
    assert body.mocapid[0] >= 0
    data.mocap_pos[body.mocapid[0]] += [0.002, -0.001, 0.0]
    mujoco.mj_forward(m, data)
    hole = np.asarray(scene.params["hole_position_m"])
    np.testing.assert_allclose(data.site("hole").xpos, hole + [0.002, -0.001, 0.0], atol=1e-12)
    wall_centre_m = (scene.params["hole_size_mm"] + scene.params["hole_wall_mm"]) / 2000
    wall_x_m = data.geom("hole_wall_px").xpos[0] - data.site("hole").xpos[0]
    assert wall_x_m == pytest.approx(wall_centre_m, abs=1e-12)
