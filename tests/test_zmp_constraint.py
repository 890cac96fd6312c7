"""The ZMP constraint keeps the centre of pressure inside the support polygon."""

import numpy as np
import pytest
from core_models import humanoid_scene

from wbc import InvalidInput, SurfaceContact, WholeBodyController
from wbc.constraints import ZmpConstraint, convex_hull_2d
from wbc.tasks import ComTask, PostureTask, ZmpTask


def test_convex_hull_is_ccw_and_drops_inner_points():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.8]], dtype=float)
    hull = convex_hull_2d(pts)
    assert len(hull) == 4
    area = 0.5 * np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    assert area == pytest.approx(1.0)  # positive: counter-clockwise


def _zmp(ctrl, res):
    Fz, Nx, Ny = 0.0, 0.0, 0.0
    for c in ctrl.contacts.values():
        Phi_f, Phi_t = c.world_force_map(ctrl.state)
        f, n = Phi_f @ res.forces[c.name], Phi_t @ res.forces[c.name]
        Fz, Nx, Ny = Fz + f[2], Nx + n[0], Ny + n[1]
    return np.array([-Ny / Fz, Nx / Fz])


@pytest.mark.parametrize("polygon", [None, "fixed"])
def test_zmp_task_pulled_outside_is_stopped_at_the_polygon_edge(polygon):
    scene = humanoid_scene()
    robot = scene.robot
    ctrl = WholeBodyController(robot)
    for side in ("left", "right"):
        ctrl.add_contact(
            SurfaceContact(
                side,
                f"{side}_sole",
                half_length=scene.params["foot_half_length_m"],
                half_width=scene.params["foot_half_width_m"],
            )
        )
    q = scene.params["q_stand"]
    ctrl.state.update(q, np.zeros(robot.nv))
    p_left, p_right = ctrl.state.position("left_sole"), ctrl.state.position("right_sole")
    x_front = max(p_left[0], p_right[0]) + scene.params["foot_half_length_m"]
    box = None
    if polygon == "fixed":  # a smaller polygon: 2 cm behind the toes
        y = 0.1
        box = np.array([[-0.05, -y], [x_front - 0.02, -y], [x_front - 0.02, y], [-0.05, y]])
    ctrl.add_constraint(ZmpConstraint(box))
    ctrl.add_task(ComTask(kp=10.0))
    ctrl.add_task(PostureTask("posture", robot, kp=10.0, weight=1e-2))
    zmp = ZmpTask("zmp", weight=10.0)
    zmp.set_target([x_front + 0.2, 0.0])  # far beyond the toes
    ctrl.add_task(zmp)
    ctrl.tasks["com"][0].set_target(ctrl.state.com)
    res = ctrl.solve(q, np.zeros(robot.nv))
    assert res.found, res.status
    z = _zmp(ctrl, res)
    edge = x_front if polygon is None else x_front - 0.02
    assert z[0] <= edge + 1e-6
    assert z[0] > edge - 1e-3  # pushed against it


def test_bad_polygon():
    with pytest.raises(
        InvalidInput, match=r"polygon must be \(m >= 3, 2\) vertices, got shape \(2, 2\)"
    ):
        ZmpConstraint(np.zeros((2, 2)))
