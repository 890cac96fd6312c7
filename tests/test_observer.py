"""MomentumObserver on the MuJoCo Panda: it estimates the joint friction and an external wrench.

Measured (3 s of 0.5 Hz joint sine under a PD, tip 0.35 m high, no contact, K_O = 50 1/s): the
estimate equals the first-order low-pass (bandwidth K_O) of the plant's friction torque
``qfrc_constraint + qfrc_passive`` (frictionloss + damping, up to 1.9 N·m) within 0.013 N·m
rms and 0.09 N·m max; with the friction off it stays within 0.01 N·m of zero.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput, InvalidShape
from wbc.models.panda import build_panda, solve_peg_tip_ik
from wbc.observer import MomentumObserver
from wbc.plant import MujocoPlant

GAIN = 50.0  # [1/s]
DT = 0.001


def _run(plant_friction: bool, ticks: int, wrench=None, amplitude: float = 0.2):
    """PD + gravity on a joint sine; returns (estimates, friction torques, J^T w) per tick."""
    scene = build_panda(peg_size_mm=29, plant_friction=plant_friction)
    plant = MujocoPlant(scene, control_period=DT)
    q_home = np.asarray(scene.params["q_above_hole_rad"])
    q0 = solve_peg_tip_ik(scene, np.array([0.45, 0.0, 0.35]), q_init=q_home)
    state = plant.reset(q0)
    model = scene.robot.model
    data = model.createData()
    observer = MomentumObserver(model, gain=GAIN)
    observer.reset(state.q, state.v)
    dofs = plant._mj_dadr
    peg = scene.mj_model.body("peg").id
    peg_frame = model.getFrameId("peg")  # the peg's centre of mass: where xfrc_applied acts
    signs = np.array([1, 1, 1, -1, 1, 1, 1])
    mj = plant.data
    if wrench is not None:
        mj.xfrc_applied[peg] = wrench
    estimates, friction, external, other_rows = [], [], [], 0
    for k in range(ticks):
        jac = pin.computeFrameJacobian(
            model, data, state.q, peg_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        external.append(jac.T @ (np.zeros(6) if wrench is None else wrench))
        gravity = pin.computeGeneralizedGravity(model, data, state.q)
        target = q0 + amplitude * np.sin(np.pi * k * DT) * signs
        tau = gravity + 30.0 * (target - state.q) - 5.0 * state.v
        plant.apply(tau)
        state = plant.step()  # the friction of this step, then the estimate after it
        friction.append(mj.qfrc_constraint[dofs] + mj.qfrc_passive[dofs])
        other_rows += mj.ncon + int(
            np.sum(mj.efc_type != mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF)
        )
        estimates.append(observer.update(state.q, state.v, tau, DT))
    return np.array(estimates), np.array(friction), np.array(external), other_rows


def _low_pass(signal: np.ndarray) -> np.ndarray:
    out, state = np.empty_like(signal), np.zeros(signal.shape[1])
    for k, value in enumerate(signal):
        state = state + GAIN * DT * (value - state)
        out[k] = state
    return out


def test_estimate_is_the_low_passed_plant_friction():
    estimates, friction, _, other_rows = _run(True, 3000)
    assert other_rows == 0  # free motion: only the joint friction rows, no contact or limit
    assert np.max(np.abs(friction[300:, :4])) > 1.5  # it does move: dry friction 1.5 N·m
    error = (estimates - _low_pass(friction))[300:]
    assert np.sqrt(np.mean(error**2)) < 0.02  # measured 0.009 N·m rms
    assert np.max(np.abs(error)) < 0.15  # measured 0.09 N·m (at the friction sign changes)
    # where the friction changes slowly (1.1-1.4 s: no velocity reversal) it is the friction
    # itself (measured within 0.017 N·m)
    steady = slice(1100, 1400)
    assert np.allclose(estimates[steady], friction[steady], atol=0.03)


def test_no_friction_no_estimate():
    estimates, friction, _, _ = _run(False, 1000)
    assert np.max(np.abs(friction)) == 0.0
    assert np.max(np.abs(estimates)) < 0.02  # model vs plant: measured 0.009 N·m


def test_estimate_is_the_external_wrench_torque():
    wrench = np.array([4.0, -3.0, -6.0, 0.3, -0.2, 0.1])  # [N; N·m], world, at the peg's COM
    estimates, _, external, _ = _run(False, 600, wrench=wrench, amplitude=0.05)
    assert np.max(np.abs(external[-1])) > 1.0
    # after 10 time constants the estimate is J^T w (which moves slowly with the arm)
    error = estimates[300:] - _low_pass(external)[300:]
    assert np.max(np.abs(error)) < 0.005  # measured 3e-4 N·m (0.03 N·m from J^T w unfiltered)


def test_bad_input_raises_and_changes_nothing():
    scene = build_panda(peg_size_mm=29)
    model = scene.robot.model
    with pytest.raises(InvalidInput, match="gain must be finite and > 0"):
        MomentumObserver(model, gain=-1.0)
    observer = MomentumObserver(model, gain=GAIN)
    q = np.asarray(scene.params["q_above_hole_rad"])
    observer.reset(q, np.zeros(7))
    with pytest.raises(InvalidShape, match="tau"):
        observer.update(q, np.zeros(7), np.zeros(6), DT)
    with pytest.raises(InvalidInput, match="gain \\* dt < 1"):
        observer.update(q, np.zeros(7), np.zeros(7), 0.05)
    with pytest.raises(InvalidInput, match="finite"):
        observer.update(q, np.full(7, np.nan), np.zeros(7), DT)
    assert np.array_equal(observer.r, np.zeros(7))
