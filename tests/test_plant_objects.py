"""Jointed objects (the table on casters) through the plant bridge."""

import mujoco
import numpy as np
import pytest

from wbc import InvalidInput
from wbc.models.humanoid import build_humanoid
from wbc.plant import MujocoPlant


def test_table_on_planar_joints_is_read_through_the_plant():
    scene = build_humanoid(table=True)
    plant = MujocoPlant(scene, control_period=scene.mj_model.opt.timestep)
    plant.reset(scene.params["q_stand"])
    # move the table 3 m away so that the (uncontrolled, falling) robot cannot touch it
    slide_x = scene.params["table_joints"][0]
    plant.data.qpos[plant.model.joint(slide_x).qposadr[0]] += 3.0
    mujoco.mj_forward(plant.model, plant.data)
    p0, quat0 = plant.object_pose("table")
    np.testing.assert_allclose(quat0, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    body = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, scene.objects["table"])
    c = scene.params["table_viscous_Ns_per_m"]
    b = scene.params["table_offset_N"]
    force = b + 0.5 * c  # steady speed 0.5 m/s
    for _ in range(int(8.0 / plant.control_period)):  # time constant m / c = 1.1 s
        plant.data.xfrc_applied[body, :3] = [force, 0.0, 0.0]
        plant.step()
    linear, angular = plant.object_velocity("table")
    assert linear[0] == pytest.approx(0.5, rel=0.02)
    assert abs(linear[1]) < 1e-6 and np.all(np.abs(angular) < 1e-6)
    assert plant.object_pose("table")[0][0] > p0[0] + 1.0
    with pytest.raises(InvalidInput, match="'table' is not a free body"):
        plant.set_object_pose("table", np.zeros(3), np.array([1.0, 0, 0, 0]))
