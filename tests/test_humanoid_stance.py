"""The G1 stands in MuJoCo under the whole-body QP (floating base, two foot contacts)."""

import numpy as np
from core_models import humanoid_scene

from wbc import WholeBodyController
from wbc.models.humanoid import foot_contacts
from wbc.plant import MujocoPlant
from wbc.tasks import ComTask, PostureTask


def _stance(scene, dt):
    robot = scene.robot
    ctrl = WholeBodyController(robot, dt=dt)
    for contact in foot_contacts(scene, mu=0.7, min_normal_force=0.5):
        ctrl.add_contact(contact)
    com = ComTask(kp=40.0)
    ctrl.add_task(com, level=1)
    ctrl.add_task(PostureTask("posture", robot, kp=40.0), level=2)
    return ctrl, com


def test_g1_stands_and_shifts_its_com_in_mujoco():
    scene = humanoid_scene()
    dt = float(scene.mj_model.opt.timestep)
    plant = MujocoPlant(scene, control_period=dt)
    state = plant.reset(scene.params["q_stand"])
    ctrl, com = _stance(scene, dt)
    ctrl.state.update(state.q, state.v)
    com0 = ctrl.state.com.copy()
    base0 = state.q[:3].copy()
    shift = np.array([0.0, 0.03, -0.02])  # 3 cm toward the left foot, 2 cm down
    duration = 1.0  # [s] a smooth (quintic) CoM trajectory, not a step
    found = 0
    steps = int(3.0 / dt)
    for _ in range(steps):
        s = min(state.t / duration, 1.0)
        pos = 10 * s**3 - 15 * s**4 + 6 * s**5
        vel = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration if s < 1 else 0.0
        acc = (60 * s - 180 * s**2 + 120 * s**3) / duration**2 if s < 1 else 0.0
        com.set_target(com0 + pos * shift, vel * shift, acc * shift)
        res = ctrl.solve(state.q, state.v, state.t)
        found += res.found
        plant.apply(res.tau)
        state = plant.step()
    assert found == steps
    ctrl.state.update(state.q, state.v)
    np.testing.assert_allclose(ctrl.state.com, com0 + shift, atol=3e-3)
    # the feet did not slip and the robot did not fall
    sole = ctrl.state.position(scene.frames["left_foot"])
    assert abs(sole[2]) < 2e-3
    assert np.linalg.norm(state.q[:2] - base0[:2] - shift[:2]) < 0.03
    assert np.max(np.abs(state.v)) < 0.05  # at rest
