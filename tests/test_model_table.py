"""The table on casters: viscous plus Coulomb-like floor friction, as configured."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from wbc.errors import InvalidInput
from wbc.models.humanoid import build_humanoid
from wbc.models.table import HANDLE_SITES, TABLE_BODY, add_table

TIMESTEP = 0.002  # [s]


def table_alone(**options):
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    params = add_table(spec, **({"mass_kg": 30.0, "position": (0.5, -0.2)} | options))
    model = spec.compile()
    return model, mujoco.MjData(model), params


def push(model, data, wrench: np.ndarray, duration_s: float) -> None:
    """Apply a constant world wrench [N, N·m] at the table's centre of mass."""
    data.xfrc_applied[model.body(TABLE_BODY).id] = wrench
    for _ in range(int(duration_s / model.opt.timestep)):
        mujoco.mj_step(model, data)


@pytest.mark.parametrize(
    ("force_N", "c", "b", "axis"),
    [(40.0, 30.0, 10.0, 0), (25.0, 30.0, 10.0, 1), (-60.0, 50.0, 5.0, 0), (12.0, 10.0, 0.0, 1)],
)
def test_steady_velocity_is_force_minus_offset_over_viscous(force_N, c, b, axis):
    model, data, params = table_alone(viscous_Ns_per_m=c, offset_N=b)
    assert params["table_viscous_Ns_per_m"] == c and params["table_offset_N"] == b
    wrench = np.zeros(6)
    wrench[axis] = force_N
    tau_s = params["table_mass_kg"] / c  # velocity time constant [s]
    push(model, data, wrench, 8 * tau_s)
    expected = np.sign(force_N) * (abs(force_N) - b) / c  # [m/s]
    velocity = data.qvel[:2]
    assert velocity[axis] == pytest.approx(expected, rel=0.02)
    assert abs(velocity[1 - axis]) < 1e-9
    assert abs(data.qvel[2]) < 1e-9  # pushing at the CoM does not turn it


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_force_below_offset_does_not_move_it(fraction):
    model, data, params = table_alone(viscous_Ns_per_m=30.0, offset_N=10.0)
    mujoco.mj_forward(model, data)
    start = data.xipos[model.body(TABLE_BODY).id].copy()
    push(model, data, np.array([fraction * params["table_offset_N"], 0, 0, 0, 0, 0]), 3.0)
    moved = np.linalg.norm(data.xipos[model.body(TABLE_BODY).id] - start)
    assert moved < 2e-4  # [m] in 3 s: only the soft-constraint creep
    # and the same force above the offset does move it
    model, data, params = table_alone(viscous_Ns_per_m=30.0, offset_N=10.0)
    force = (2 - fraction) * params["table_offset_N"]
    push(model, data, np.array([force, 0, 0, 0, 0, 0]), 3.0)
    # x(t) = v (t - tau (1 - exp(-t / tau))), v = (F - b) / c, tau = m / c
    v, tau = (force - 10.0) / 30.0, params["table_mass_kg"] / 30.0
    assert data.qpos[0] == pytest.approx(v * (3.0 - tau * (1 - np.exp(-3.0 / tau))), rel=0.02)


def test_turns_under_a_torque():
    model, data, params = table_alone(viscous_Ns_per_m=30.0, offset_N=10.0)
    c_yaw, b_yaw = params["table_yaw_viscous_Nms_per_rad"], params["table_yaw_offset_Nm"]
    half = np.array(params["table_top_half_size_m"])
    r = np.linalg.norm(half)
    assert c_yaw == pytest.approx(30.0 * r**2) and b_yaw == pytest.approx(10.0 * r)
    torque = 3 * b_yaw
    push(model, data, np.array([0, 0, 0, 0, 0, torque]), 10.0)
    assert data.qvel[2] == pytest.approx((torque - b_yaw) / c_yaw, rel=0.02)
    assert data.qpos[2] > 1.0  # it turned [rad]
    np.testing.assert_allclose(data.qvel[:2], 0.0, atol=1e-9)  # about its centre of mass
    # a torque below the offset does not turn it
    model, data, _ = table_alone(viscous_Ns_per_m=30.0, offset_N=10.0)
    push(model, data, np.array([0, 0, 0, 0, 0, 0.8 * b_yaw]), 3.0)
    assert abs(data.qpos[2]) < 1e-3


def test_mass_handles_and_joints():
    model, data, params = table_alone(mass_kg=42.0, handle_height_m=0.9)
    body = model.body(TABLE_BODY).id
    assert model.body_mass[body] == pytest.approx(42.0)
    assert params["table_mass_kg"] == 42.0
    assert model.nq == 3  # planar: x, y, yaw
    assert list(model.jnt_type) == [
        mujoco.mjtJoint.mjJNT_SLIDE,
        mujoco.mjtJoint.mjJNT_SLIDE,
        mujoco.mjtJoint.mjJNT_HINGE,
    ]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xipos[body][:2], [0.5, -0.2])
    left, right = (data.site_xpos[model.site(s).id].copy() for s in HANDLE_SITES)
    assert left[2] == pytest.approx(0.9) and right[2] == pytest.approx(0.9)
    assert left[1] > right[1]
    # the handle sites are in the table body: they follow it
    push(model, data, np.array([40.0, 0, 0, 0, 0, 0]), 1.0)
    np.testing.assert_allclose(
        data.site_xpos[model.site(HANDLE_SITES[0]).id] - left,
        data.xipos[body] - np.array([0.5, -0.2, data.xipos[body][2]]),
        atol=1e-12,
    )


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("mass_kg", 0.0, "table mass_kg must be a finite number > 0, got 0.0"),
        ("mass_kg", -1.0, "table mass_kg must be a finite number > 0, got -1.0"),
        ("viscous_Ns_per_m", 0.0, "viscous_Ns_per_m must be a finite number > 0"),
        ("offset_N", -2.0, "offset_N must be a finite number >= 0, got -2.0"),
        ("position", (1.0,), "table position must be two finite numbers"),
    ],
)
def test_bad_input_is_rejected_and_nothing_added(option, value, message):
    spec = mujoco.MjSpec()
    with pytest.raises(InvalidInput, match=message.replace("(", r"\(")):
        add_table(spec, **({"mass_kg": 10.0} | {option: value}))
    assert spec.compile().nbody == 1  # only the world


def test_humanoid_scene_table_defaults_to_robot_mass_and_hand_height():
    scene = build_humanoid(table=True)
    m = scene.mj_model
    assert scene.objects == {"table": TABLE_BODY}
    assert m.body_mass[m.body(TABLE_BODY).id] == pytest.approx(scene.params["robot_mass_kg"])
    assert scene.params["table_mass_kg"] == pytest.approx(scene.params["robot_mass_kg"])
    heavy = build_humanoid(table=True, table_mass_kg=80.0, table_offset_N=4.0)
    assert heavy.mj_model.body_mass[heavy.mj_model.body(TABLE_BODY).id] == pytest.approx(80.0)
    assert heavy.params["table_offset_N"] == 4.0
    # handles just in front of the hands at q_stand: gap = distance - radii, 0 < gap < 1 cm
    d = mujoco.MjData(m)
    q = scene.params["q_stand"]
    d.qpos[: scene.robot.nq] = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])
    mujoco.mj_forward(m, d)
    for side, handle in zip(("left", "right"), HANDLE_SITES, strict=True):
        hand = d.site_xpos[m.site(scene.sites[f"{side}_hand"]).id]
        grip = d.site_xpos[m.site(handle).id]
        gap = (
            np.linalg.norm(grip - hand)
            - scene.params["hand_radius_m"]
            - scene.params["table_handle_radius_m"]
        )
        assert 0.0 < gap < 0.01
        assert grip[0] > hand[0]
    assert d.ncon == 0  # nothing touches at the start (the feet are exactly on the floor)
