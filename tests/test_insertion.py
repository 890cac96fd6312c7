"""Panda peg-in-hole system: torque continuity, insertion outcomes, the safe reset, errors.

Short fixed-seed episodes on the plant with joint friction and a noisy wrist force sensor.
The outcomes asserted are the ones the experiment script measures (see the closing note).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.insertion import (
    SCENARIOS,
    Command,
    HoleGeometry,
    HybridPhase,
    InsertionSystem,
    Observation,
    home_pose,
    make_policy,
    run_episode,
    run_reset,
    run_to_target,
    sample_start,
)
from wbc.models.panda import HAND_DOWN_ROTATION


@pytest.fixture(scope="module")
def system():
    return InsertionSystem(1.0, seed=0)


@pytest.fixture(scope="module")
def geometry(system):
    return HoleGeometry.of(system)


def _hold(system: InsertionSystem, ticks: int) -> np.ndarray:
    return np.array([system.tick() for _ in range(ticks)])


def test_stiffness_change_keeps_the_torque_continuous(system):
    """A commanded 200 -> 1000 N/m step on a 2 cm error: the torque ramps, it never jumps."""
    system.reset()
    home = home_pose(system)
    target = pin.SE3(HAND_DOWN_ROTATION, home.translation + np.array([0.02, 0.0, 0.0]))
    low = np.array([200.0, 200.0, 200.0, 50.0, 50.0, 50.0])
    system.apply_command(Command(target, low))
    _hold(system, 200)  # rate limit: 1000 -> 200 N/m takes 16 ms, then settle
    error_before = np.linalg.norm(target.translation - system.true_tip_pose().translation)
    assert error_before > 0.005  # friction: the soft spring leaves a large error
    tau_before = _hold(system, 30)
    system.apply_command(Command(target, np.r_[np.full(3, 1000.0), np.full(3, 50.0)]))
    tau_after = _hold(system, 40)
    assert system.stiffness[0] == pytest.approx(1000.0)
    steady_jump = np.max(np.abs(np.diff(tau_before, axis=0)))
    change_jump = np.max(np.abs(np.diff(np.vstack([tau_before[-1:], tau_after]), axis=0)))
    # an unramped step would add (1000 - 200) N/m * error at the tip, > 4 N: ~2 N·m on joint 2
    step_force_n = 800.0 * error_before
    assert step_force_n > 4.0
    assert change_jump < 0.5, f"max |Δτ| per tick {change_jump:.3f} N·m across the change"
    assert steady_jump < 0.1
    # and the stiffer spring does pull: the error shrinks
    error_after = np.linalg.norm(target.translation - system.true_tip_pose().translation)
    assert error_after < error_before


def test_hybrid_inserts_at_1mm_from_a_straight_start(system, geometry):
    """Measured with the defaults (inertia shaping, the landing's approach field): in 1.07 s
    without touching the rim (10 ms-averaged peak 0.25 N; before the shaping was on by
    default 1.04 s and 8.4 N, 1.40 s and 7.7 N without the friction compensation): the peg
    enters the 1 mm clearance directly."""
    start = sample_start("straight", geometry, np.random.default_rng(0))
    system.seed_noise(0)
    policy = make_policy("hybrid", geometry)
    result = run_episode(system, policy, start, time_limit_s=4.0)
    assert result.success, result
    assert result.final_depth_mm >= 29.9
    assert result.time_s < 1.5
    assert policy.history == [HybridPhase.DESCEND, HybridPhase.INSERT]
    assert result.peak_force_10ms_n < 20.0


def test_hybrid_inserts_at_1mm_from_below_the_surface(system, geometry):
    """Below the base's surface beside it: rise first, then across, then down (measured with
    the friction compensation, the transfer feed-forward and the force-controlled landing:
    1.45 s straight into the hole, 10 ms-averaged peak 9.8 N; with the inertia shaping on
    1.52 s, 0.7 N, touching nothing; round 5: 1.66 s, 11.0 N; the defaults now (shaping,
    the one-step rise prediction, the landing's approach field): 1.38 s, 0.7 N)."""
    rng = np.random.default_rng([0, 10, SCENARIOS.index("below")])  # the table's first start
    start = sample_start("below", geometry, rng)
    assert start[0][2] < geometry.surface_z
    policy = make_policy("hybrid", geometry)
    system.seed_noise(0)  # independent of the tests before
    result = run_episode(system, policy, start, time_limit_s=5.0)
    assert result.success, result
    assert policy.history[:2] == [HybridPhase.RISE, HybridPhase.TRANSFER]
    assert HybridPhase.INSERT in policy.history
    assert result.time_s < 2.0
    assert result.peak_force_10ms_n < 20.0


def test_variable_stiffness_pid_inserts_at_1mm_from_a_straight_start(system, geometry):
    """The source's PID result at 1 mm is for the variable-stiffness policy: measured here 6/10
    from straight starts (seed 0, 6 s; VS-PD 6/10 too): 3 failures stay on the rim 0.8-1.2 mm
    off the axis (the friction lag the K_I <= 10 N/(m·s) integral cannot remove), one stops
    at 29.8 mm. This is the table's first start, one that succeeds (in ~3.8 s)."""
    rng = np.random.default_rng([0, 10, SCENARIOS.index("straight")])
    start = sample_start("straight", geometry, rng)
    system.seed_noise(0)
    result = run_episode(system, make_policy("vs_pid", geometry), start, time_limit_s=5.0)
    assert result.success, result
    assert result.final_depth_mm >= 29.9
    assert result.final_lateral_mm < 0.5  # within the 0.5 mm per-side gap


@pytest.mark.parametrize("policy", ["pd", "pid"])
def test_fixed_gains_at_1mm_stick_on_the_rim(system, geometry, policy):
    """Measured 0/10 for both from straight starts (seed 0, 6 s): with fixed gains the friction
    offset (4.6-7.4 mm from the axis at the end) exceeds the 0.5 mm gap, the peg lands on the
    rim and stays there; K_I <= 10 N/(m·s) is far too weak to slide it. (The source's "PID
    100 % at 1 mm" is the variable-stiffness PID: see the test above.)"""
    start = sample_start("straight", geometry, np.random.default_rng(0))
    result = run_episode(system, make_policy(policy, geometry), start, time_limit_s=2.0)
    assert not result.success
    assert abs(result.final_depth_mm) < 0.5  # on the surface, not in the hole
    assert result.final_lateral_mm > 0.5  # beside the hole axis by more than the gap


def test_reset_returns_home_from_inside_the_hole(system, geometry):
    depth = 0.02
    position = geometry.hole_position - np.array([0.0, 0.0, depth])
    system.reset_to_tip(position)
    assert system.insertion_depth() == pytest.approx(depth, abs=1e-6)
    report = run_reset(system, record=True)
    assert report["done"], report
    assert report["final_error_m"] < 0.003
    heights = np.array(report["heights_m"])
    laterals = np.array(report["laterals_m"])
    # straight up first: while in the hole the tip stays within the clearance of the axis ...
    in_hole = heights < 0.0
    assert in_hole.sum() >= 1
    gap_m = geometry.gap
    assert np.all(laterals[in_hole] <= np.sqrt(2.0) * gap_m + 1e-4)
    # ... and once out it never comes back down below 5 mm above the surface
    out = np.flatnonzero(heights > 0.005)[0]
    assert heights[out:].min() > 0.005


def test_reset_returns_home_from_below_the_surface(system, geometry):
    start = sample_start("below", geometry, np.random.default_rng(3))
    system.reset_to_tip(*start)
    assert system.true_tip_pose().translation[2] < geometry.surface_z
    system.peak_force_n = 0.0
    report = run_reset(system, record=True)
    assert report["done"], report
    assert report["final_error_m"] < 0.003
    # never touched the base: the true wrist force stays at the peg's inertial load
    assert system.peak_force_n < 2.0


def test_bad_inputs_name_the_choices(system, geometry):
    with pytest.raises(InvalidInput, match=r"clearance_mm 2.0 .*0.5, 1.0, 5.0"):
        InsertionSystem(2.0)
    with pytest.raises(InvalidInput, match=r"unknown policy 'foo'.*hybrid"):
        make_policy("foo", geometry)
    with pytest.raises(InvalidInput, match=r"unknown scenario 'bar'.*below"):
        sample_start("bar", geometry, np.random.default_rng(0))
    system.reset()
    before = system.command
    with pytest.raises(InvalidInput, match="stiffness must be <="):
        system.apply_command(Command(home_pose(system), np.full(6, 2000.0)))
    with pytest.raises(InvalidInput, match="integral_gain must be <="):
        system.apply_command(Command(home_pose(system), np.full(6, 40.0), np.full(6, 50.0)))
    assert system.command is before  # nothing half-applied
    with pytest.raises(InvalidInput, match=r"descend_decel_m_s2 must be a finite number > 0.*-1"):
        make_policy("hybrid", geometry, descend_decel_m_s2=-1.0)
    with pytest.raises(InvalidInput, match=r"max_hold_s must be a finite number >= 0.*nan"):
        make_policy("hybrid", geometry, max_hold_s=float("nan"))
    with pytest.raises(InvalidInput, match=r"rise_overshoot_m must be a finite number >= 0.*-0.01"):
        make_policy("hybrid", geometry, rise_overshoot_m=-0.01)
    with pytest.raises(InvalidInput, match=r"insert_rotation_stiffness must be in \(0, 50.0\].*80"):
        make_policy("hybrid", geometry, insert_rotation_stiffness=80.0)
    with pytest.raises(
        InvalidInput, match=r"unknown phase 'hole'; valid choices: \['search', 'insert'\]"
    ):
        make_policy("hybrid", geometry, free_tilt_phases=("insert", "hole"))
    with pytest.raises(InvalidInput, match=r"tilt_damping must be a finite number > 0.*-2"):
        make_policy("hybrid", geometry, tilt_damping=-2.0)


def test_a_system_with_another_command_period_is_refused():
    """The policies turn speeds into per-step distances with their 10 Hz period: an episode or
    a reset on a 20 Hz system is refused before anything moves."""
    fast = InsertionSystem(1.0, seed=0, policy_period_s=0.05)
    geometry = HoleGeometry.of(fast)
    q_before = fast.plant.data.qpos.copy()
    with pytest.raises(InvalidInput, match=r"'hybrid' is written for a 0.1 s .* every 0.05 s"):
        run_episode(fast, make_policy("hybrid", geometry), time_limit_s=0.2)
    with pytest.raises(InvalidInput, match=r"'reset' is written for a 0.1 s .* every 0.05 s"):
        run_reset(fast)
    np.testing.assert_array_equal(fast.plant.data.qpos, q_before)


def _observation(geometry: HoleGeometry, offset_m, t: float = 1.0) -> Observation:
    """A synthetic observation at rest: the tip at ``hole entrance + offset_m``, aligned."""
    position = geometry.hole_position + np.asarray(offset_m, dtype=float)
    return Observation(
        t, position, geometry.goal.rotation.copy(), np.zeros(6), np.zeros(3), np.zeros(6),
        geometry.goal.copy(), geometry.goal.copy(),
    )  # fmt: skip


def test_hybrid_correction_flips_the_offset_after_an_overshoot(geometry):
    """Stuck 1 mm past the axis with the set point 5 mm ahead (the friction it needed to get
    there): the offset changes sign (-0.8 x 5 mm) and adds the usual correction step."""
    policy = make_policy("hybrid", geometry)
    obs = _observation(geometry, (0.001, -0.0002, 0.003))
    policy.reset(obs)
    policy.offset_xy = np.array([0.005, -0.0003])
    policy._correct(obs)
    a = policy.correction_gain
    # x overshot by more than the gap: flipped; y error 0.2 mm < gap: integrated only
    np.testing.assert_allclose(policy.offset_xy, [-0.004 - a * 0.001, -0.0003 + a * 0.0002])


def test_hybrid_falls_back_to_search_when_back_on_the_surface(geometry):
    """Opt-in: INSERT that finds the tip on the surface for fallback_s goes back to SEARCH; a
    tip that dipped into the hole on the rim (an edge caught) goes to INSERT."""
    policy = make_policy("hybrid", geometry, caught_depth_m=5e-5, fallback_s=0.3)
    below = _observation(geometry, (0.0, 0.0, -0.01), t=0.0)
    policy.reset(below)
    assert policy.phase is HybridPhase.INSERT
    on_surface = (0.0008, 0.0, 0.0001)
    for k in range(4):
        policy(_observation(geometry, on_surface, t=0.1 * (k + 1)))
    assert policy.phase is HybridPhase.SEARCH
    assert policy.history == [HybridPhase.INSERT, HybridPhase.SEARCH]
    policy(_observation(geometry, (0.0008, 0.0, -0.0002), t=0.6))  # dipped 0.2 mm, 0.8 mm off
    assert policy.phase is HybridPhase.INSERT


def test_hybrid_free_tilt_force_controls_the_rotation_in_the_hole(geometry):
    """Opt-in free_tilt_phases: in INSERT the rotation axes x, y are force controlled to zero
    moment with tilt_damping, z (yaw) stays position controlled; by default all rotation
    axes are position controlled."""
    inside = _observation(geometry, (0.0, 0.0, -0.01), t=0.0)
    free = make_policy("hybrid", geometry, free_tilt_phases=("insert",), tilt_damping=2.0)
    default = make_policy("hybrid", geometry)
    for policy in (free, default):
        policy.reset(inside)
        assert policy.phase is HybridPhase.INSERT
    command = free(inside)
    np.testing.assert_array_equal(command.force_axes, [False, False, True, True, True, False])
    np.testing.assert_allclose(command.force_target[3:], 0.0)
    np.testing.assert_allclose(command.force_damping[3:5], 2.0)
    np.testing.assert_array_equal(default(inside).force_axes, [0, 0, 1, 0, 0, 0])


def test_hybrid_rise_target_overshoots_the_rise_path(geometry):
    """From below the surface the RISE target is ``rise_overshoot_m`` above the rise path
    (surface + clear height + z friction offset), straight above the start."""
    start = _observation(geometry, [0.09, 0.0, -0.015], t=0.0)
    for overshoot in (0.0, 0.02):
        policy = make_policy("hybrid", geometry, rise_overshoot_m=overshoot)
        policy.reset(start)
        command = policy(start)
        assert policy.phase is HybridPhase.RISE
        top = geometry.surface_z + policy.clear_height_m + policy.z_friction_offset_m
        np.testing.assert_allclose(command.target.translation[2], top + overshoot, atol=1e-12)
        np.testing.assert_allclose(command.target.translation[:2], start.position[:2], atol=1e-12)


def _contact_wrench_about_tip(system: InsertionSystem) -> tuple[np.ndarray, np.ndarray]:
    """Force [N] and moment about the peg tip [N·m] the peg applies through its MuJoCo
    contacts (world), summed from ``mj_contactForce``."""
    import mujoco

    m, d = system.plant.model, system.plant.data
    peg = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "peg")
    tip = system._tip_site.xpos.copy()
    force, moment, f6 = np.zeros(3), np.zeros(3), np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if peg not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        f_world = (1.0 if c.geom1 == peg else -1.0) * (c.frame.reshape(3, 3).T @ f6[:3])
        force += f_world
        moment += np.cross(c.pos - tip, f_world)
    return force, moment


def test_wrist_moment_about_the_tip_matches_the_contacts():
    """A tilted peg pressed onto the hole's edge: the wrench from the wrist sensor (moved to
    the tip, the peg's weight removed) equals the contact wrench (measured: 2e-5 N·m)."""
    system = InsertionSystem(1.0, seed=0, force_noise_std_n=0.0, moment_noise_std_nm=0.0)
    start = system.hole_position + np.array(
        [system.hole_half_m + 0.2 * system.peg_half_m, 0.003, 0.01]
    )
    system.reset_to_tip(start)
    tilted = HAND_DOWN_ROTATION @ pin.exp3(np.array([0.0, 0.08, 0.0]))
    stiffness = np.array([800.0, 800.0, 800.0, 40.0, 40.0, 40.0])
    system.apply_command(Command(pin.SE3(tilted, start - [0.0, 0.0, 0.02]), stiffness))
    _hold(system, 600)
    force, moment = _contact_wrench_about_tip(system)
    assert np.linalg.norm(moment) > 0.1  # an off-centre contact: a real moment
    np.testing.assert_allclose(system.force_true, force, atol=0.01)
    np.testing.assert_allclose(system.moment_true, moment, atol=1e-3)
    obs = system.observe()
    np.testing.assert_array_equal(obs.moment, system.moment_measured)


def test_moment_noise_has_its_own_generator():
    """The force readings (and so every episode of the policies, which use force only) are
    the same with and without moment noise."""
    noisy, clean = (InsertionSystem(1.0, seed=4, moment_noise_std_nm=std) for std in (0.05, 0.0))
    forces = []
    for system in (noisy, clean):
        system.reset()
        readings = []
        for _ in range(5):
            system.tick()
            readings.append(system.force_measured.copy())
        forces.append(readings)
    np.testing.assert_array_equal(np.array(forces[0]), np.array(forces[1]))
    assert not np.allclose(noisy.moment_measured, noisy.moment_true)
    np.testing.assert_array_equal(clean.moment_measured, clean.moment_true)
    with pytest.raises(InvalidInput, match=r"moment_noise_std_nm must be >= 0 \[N·m\], got -1"):
        InsertionSystem(1.0, moment_noise_std_nm=-1.0)


def _plant_joint_friction(system: InsertionSystem) -> np.ndarray:
    """The plant's joint friction torque now (7,) [N·m]: the dry-friction constraint rows
    (not the contacts) plus the joint damping."""
    import mujoco

    m, d = system.plant.model, system.plant.data
    friction = np.zeros(m.nv)
    rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF
    np.add.at(friction, d.efc_id[rows], d.efc_force[rows])
    return (friction + d.qfrc_passive)[system.plant._mj_dadr]


def test_friction_estimate_in_contact_is_the_joint_friction():
    """Pressing 10 N on the base's top (J^T f up to 4.8 N·m on joint 2): the observer, given
    the wrist wrench, estimates the joint friction only, within 0.33 N·m (measured) of its
    low-pass at K_O = 50 1/s (at the default 500 1/s the 1 N force noise passes: 1.8 N·m)."""
    system = InsertionSystem(1.0, seed=0, observer_gain=50.0)
    start = system.hole_position + np.array([0.0, system.hole_half_m + 0.01, 0.005])
    system.reset_to_tip(start)
    command = Command(
        pin.SE3(HAND_DOWN_ROTATION, start - [0.0, 0.0, 0.03]),
        np.array([1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]),
        force_axes=np.array([0, 0, 1, 0, 0, 0], dtype=bool),
        force_target=np.array([0.0, 0.0, -10.0, 0.0, 0.0, 0.0]),
        friction_compensation=True,
    )
    system.apply_command(command)
    low_pass, errors = np.zeros(7), []
    alpha = system.observer.gain * system.control_period_s  # the observer's low-pass
    for k in range(800):
        system.tick()
        low_pass += alpha * (_plant_joint_friction(system) - low_pass)
        if k >= 400:
            errors.append(system.friction_estimate - low_pass)
    assert system.force_true[2] == pytest.approx(-10.0, abs=0.5)  # on the surface, pressing
    jac = pin.computeFrameJacobian(
        system.scene.robot.model,
        system._pdata,
        system.plant.read().q,
        system._tip_frame,
        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
    )
    assert np.max(np.abs(jac.T @ np.r_[system.force_true, system.moment_true])) > 4.0
    assert np.max(np.abs(errors)) < 0.45
    assert np.all(np.abs(system.friction_estimate) <= system.friction_limit_nm)


def test_friction_compensation_removes_the_pd_miss():
    """PD at 200 N/m, a target 3 cm away, held 2 s: the friction stops it centimetres short;
    with the compensation it arrives within 2 mm (measured 20.6 -> 0.63 mm)."""
    system = InsertionSystem(1.0, seed=0)
    home = home_pose(system)
    target = pin.SE3(HAND_DOWN_ROTATION, home.translation + np.array([0.03, 0.0, 0.0]))
    stiffness = np.array([200.0, 200.0, 200.0, 50.0, 50.0, 50.0])
    errors = []
    for compensate in (False, True):
        system.reset()
        command = Command(target, stiffness, friction_compensation=compensate)
        pose, _ = run_to_target(system, command, 2.0)
        errors.append(np.linalg.norm(pose.translation - target.translation))
        if not compensate:
            np.testing.assert_array_equal(system.friction_estimate, 0.0)
    assert errors[0] > 0.01
    assert errors[1] < 0.002


def test_friction_limit_is_validated():
    with pytest.raises(InvalidInput, match="friction_limit_nm must be finite and >= 0"):
        InsertionSystem(1.0, friction_limit_nm=-1.0)
    with pytest.raises(InvalidInput, match="gain must be finite and > 0"):
        InsertionSystem(1.0, observer_gain=0.0)


def test_default_friction_limit_is_nominal_not_the_plants():
    """The feed-forward clip is a fixed nominal bound: a plant with 3x the friction gets the
    same clip (the controller does not read ``scene.params``); an explicit clip is kept."""
    from wbc.insertion.system import NOMINAL_FRICTION_LIMIT_NM
    from wbc.models.panda import JOINT_NAMES, build_panda

    scene = build_panda(
        peg_size_mm=29.0,
        plant_friction=True,
        frictionloss_nm=dict.fromkeys(JOINT_NAMES, 4.5),
    )
    np.testing.assert_array_equal(
        InsertionSystem(scene=scene).friction_limit_nm, NOMINAL_FRICTION_LIMIT_NM
    )
    np.testing.assert_array_equal(
        InsertionSystem(1.0, friction_limit_nm=1.5).friction_limit_nm, 1.5
    )


def test_tick_returns_the_applied_torque_with_friction_compensation(system):
    """With the friction feed-forward on, ``tick()`` returns what the plant got: the QP torque
    minus the clipped friction estimate (not the bare QP torque)."""
    system.reset()
    home = home_pose(system)
    target = pin.SE3(HAND_DOWN_ROTATION, home.translation + np.array([0.03, 0.0, 0.0]))
    system.apply_command(
        Command(target, np.r_[np.full(3, 1000.0), np.full(3, 50.0)], friction_compensation=True)
    )
    for _ in range(100):  # moving: the observer's estimate of the joint friction is non-zero
        tau = system.tick()
    qp_tau = system.controller.last_result.tau
    assert np.max(np.abs(system.friction_estimate)) > 0.1
    np.testing.assert_allclose(tau, qp_tau - system.friction_estimate, atol=1e-12)
    np.testing.assert_allclose(tau, system.last_tau, atol=0)
