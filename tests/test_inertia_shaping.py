"""Inertia shaping of the impedance task: ``J q̈ = Λ_d⁻¹ F`` with decoupled axes.

Checked by numbers on the Panda, against Λ, J, J̇v recomputed here with Pinocchio:

* z decoupled, a pure z force (a z target offset at rest): the realised tip acceleration
  ``J q̈ + J̇v`` has no x / y / rotation part and its z part is ``F_z / Λ_zz``; without the
  option the same command gives ``Λ⁻¹ F`` (an x part of ~40 % of z at the insertion pose);
* all axes decoupled: ``Λ_d = diag(Λ)``, the critical damping ``2 sqrt(Λ_ii k_i)``, and
  ``J q̈ = F / diag(Λ)`` for a general wrench (moving robot);
* a hybrid task decouples in its task frame (rotated 30° about z);
* bad axes are refused with a message and nothing changes; the insertion ``Command``
  carries the axes to the peg-tip task and off leaves the law as before, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, frame_terms, panda

from wbc import InvalidInput, InvalidShape, WholeBodyController
from wbc.tasks import CartesianImpedanceTask, HybridForcePositionTask, PostureTask

HAND = "panda_hand_tcp"
STIFFNESS = np.array([500.0, 600.0, 400.0, 30.0, 40.0, 25.0])  # [N/m]×3, [N·m/rad]×3
Z_ONLY = np.array([0, 0, 1, 0, 0, 0], dtype=bool)


def _terms(robot, q, v):
    """J (LWA), J̇v (classical), Λ (6×6), hand pose, from Pinocchio."""
    J, drift, M, pose = frame_terms(robot, HAND, q, v)
    Lam = np.linalg.inv(J @ np.linalg.solve(M, J.T) + 1e-6 * np.eye(6))
    return J, drift, 0.5 * (Lam + Lam.T), pose


def _solve(task, robot, q, v):
    ctrl = WholeBodyController(robot, dt=1e-3, regularization=1e-10)
    ctrl.add_task(task, level=1)
    hold = PostureTask("posture", robot, kp=10.0, weight=1e-2)
    hold.set_target(PANDA_READY)
    ctrl.add_task(hold, level=2)
    res = ctrl.solve(q, v)
    assert res.found, res.status
    return res


def _z_step(decoupled_axes):
    """At rest, a 2 cm z target offset: the wrench is K_z e_z on z only."""
    robot = panda()
    q, v = PANDA_READY.copy(), np.zeros(7)
    task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS, decoupled_axes=decoupled_axes)
    pose = _terms(robot, q, v)[3]
    task.set_target(pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, 0.02])))
    res = _solve(task, robot, q, v)
    J, drift, Lam, _ = _terms(robot, q, v)
    return task, J @ res.qdd + drift, Lam


def test_decoupled_z_force_accelerates_z_only():
    task, acc, Lam = _z_step(Z_ONLY)
    F = task.wrench
    np.testing.assert_allclose(F, [0, 0, STIFFNESS[2] * 0.02, 0, 0, 0], atol=1e-9)
    # the cascade may move level-1 rows by ~1e-6; the coupled x part is ~1 m/s² (below)
    np.testing.assert_allclose(acc[[0, 1, 3, 4, 5]], 0.0, atol=5e-6)
    np.testing.assert_allclose(acc[2], F[2] / Lam[2, 2], rtol=1e-5)
    # the law's inertia is Λ with z's cross terms zeroed (the rest of Λ kept)
    shaped = task.impedance.inertia
    np.testing.assert_allclose(shaped[2], [0, 0, Lam[2, 2], 0, 0, 0], atol=1e-6)
    keep = [0, 1, 3, 4, 5]
    np.testing.assert_allclose(shaped[np.ix_(keep, keep)], Lam[np.ix_(keep, keep)], rtol=1e-6)


def test_without_shaping_the_z_force_also_moves_the_tip_sideways():
    task, acc, Lam = _z_step(None)
    expected = np.linalg.solve(Lam, task.wrench) - 1e-6 * task.wrench  # J M⁻¹ Jᵀ F (no ε)
    np.testing.assert_allclose(acc, expected, atol=5e-6)
    assert abs(acc[0]) > 0.1 * abs(acc[2])  # the coupling the option removes
    np.testing.assert_allclose(task.impedance.inertia, Lam, rtol=1e-6)


def test_all_axes_decoupled_is_the_diagonal_inertia_with_its_critical_damping():
    robot = panda()
    rng = np.random.default_rng(3)
    q, v = PANDA_READY + rng.uniform(-0.2, 0.2, 7), rng.normal(scale=0.3, size=7)
    task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS, decoupled_axes=np.ones(6))
    pose = _terms(robot, q, v)[3]
    rotation = pin.exp3(np.array([0.1, -0.05, 0.08])) @ pose.rotation
    task.set_target(pin.SE3(rotation, pose.translation + np.array([0.03, -0.02, 0.04])))
    res = _solve(task, robot, q, v)
    J, drift, Lam, _ = _terms(robot, q, v)
    mass = np.diag(Lam)
    np.testing.assert_allclose(task.impedance.inertia, np.diag(mass), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(
        task.impedance.damping, np.diag(2.0 * np.sqrt(mass * STIFFNESS)), rtol=1e-6, atol=1e-9
    )
    np.testing.assert_allclose(J @ res.qdd + drift, task.wrench / mass + drift, atol=5e-6)


def test_hybrid_task_decouples_in_its_task_frame():
    robot = panda()
    q, v = PANDA_READY.copy(), np.zeros(7)
    task = HybridForcePositionTask(
        "hyb", HAND, stiffness=STIFFNESS, position_axes=(1, 1, 0, 1, 1, 1), decoupled_axes=Z_ONLY
    )
    Rz = pin.exp3(np.array([0.0, 0.0, np.pi / 6]))
    task.set_task_rotation(Rz)
    task.set_target(_terms(robot, q, v)[3])
    task.set_force_target([0.0, 0.0, 5.0, 0.0, 0.0, 0.0])  # measured 0: f* + k_f f* on z
    res = _solve(task, robot, q, v)
    J, drift, Lam, _ = _terms(robot, q, v)
    R6 = np.kron(np.eye(2), Rz)
    acc_task = R6.T @ (J @ res.qdd + drift)
    lam_task = R6.T @ Lam @ R6
    np.testing.assert_allclose(acc_task[[0, 1, 3, 4, 5]], 0.0, atol=5e-6)
    np.testing.assert_allclose(acc_task[2], 7.5 / lam_task[2, 2], rtol=1e-5)


def test_bad_axes_are_refused_and_nothing_changes():
    task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS, decoupled_axes=Z_ONLY)
    with pytest.raises(InvalidShape, match=r"task 'imp' decoupled_axes has shape \(3,\)"):
        task.set_decoupled_axes((0, 0, 1))
    with pytest.raises(InvalidInput, match="decoupled_axes must be booleans"):
        task.set_decoupled_axes((0, 0, 0.5, 0, 0, 0))
    np.testing.assert_array_equal(task.decoupled_axes, Z_ONLY)
    with pytest.raises(InvalidShape, match=r"task 'masked' decoupled_axes has shape \(6,\)"):
        CartesianImpedanceTask(
            "masked", HAND, stiffness=400.0, mask=(1, 1, 1, 0, 0, 0), decoupled_axes=Z_ONLY
        )


def test_insertion_command_carries_the_axes_and_off_is_the_plain_law():
    from wbc.insertion import Command, InsertionSystem

    system = InsertionSystem(1.0, seed=0)
    pose = system.tip_pose()
    target = pin.SE3(pose.rotation, pose.translation + np.array([0.0, 0.0, -0.01]))
    stiffness = np.array([500.0, 500.0, 500.0, 50.0, 50.0, 50.0])
    with pytest.raises(InvalidShape, match=r"decoupled_axes has shape \(2,\)"):
        system.apply_command(Command(target, stiffness, decoupled_axes=np.zeros(2, bool)))
    assert not system.task.decoupled_axes.any()

    def torques(decoupled):
        system.reset()
        system.seed_noise(0)
        system.apply_command(Command(target, stiffness, decoupled_axes=decoupled))
        return np.array([system.tick() for _ in range(30)])

    off = torques(np.zeros(6, bool))
    np.testing.assert_array_equal(system.task.decoupled_axes, np.zeros(6, bool))
    np.testing.assert_allclose(system.task.impedance.inertia[0, 2], -3.3, atol=0.3)  # Λ_xz
    on = torques(Z_ONLY)
    np.testing.assert_array_equal(system.task.decoupled_axes, Z_ONLY)
    assert abs(system.task.impedance.inertia[0, 2]) < 1e-12
    assert np.max(np.abs(on - off)) > 0.1  # [N·m]: the shaping changes the command
    system.reset()
    assert not system.task.decoupled_axes.any()  # reset: the plain law again
    np.testing.assert_array_equal(torques(np.zeros(6, bool)), off)  # bit for bit
