"""The joint-limit margin of the fingertip reach check."""

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.models.trifinger import HOME_CONFIGURATION
from wbc.trifinger.episode import make_scene
from wbc.trifinger.reach import FingerReach


def _reach():
    scene = make_scene("cuboid")
    ids = [scene.robot.frame_id(scene.frames[f"fingertip{i}"]) for i in range(3)]
    return scene, FingerReach(scene.robot.model, ids), ids


def test_limit_margin_rejects_a_target_reached_only_at_a_joint_limit():
    scene, reach, ids = _reach()
    model, data = scene.robot.model, scene.robot.model.createData()
    q = HOME_CONFIGURATION.copy()
    q[1] = model.lowerPositionLimit[1]  # finger 0's middle joint at its lower limit
    pin.framesForwardKinematics(model, data, q)
    target = data.oMf[ids[0]].translation.copy()
    free = reach.residuals(HOME_CONFIGURATION, 0, target)
    assert free[0] < 1e-3  # reachable ...
    rejected = reach.residuals(HOME_CONFIGURATION, 0, target, limit_margin=0.02)
    assert rejected[0] == np.inf  # ... but only with the joint at its limit
    # a target in the middle of the workspace keeps its residual under the margin
    q_mid = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)
    pin.framesForwardKinematics(model, data, q_mid)
    mid = data.oMf[ids[0]].translation.copy()
    kept = reach.residuals(HOME_CONFIGURATION, 0, mid, limit_margin=0.02)
    assert kept[0] == pytest.approx(reach.residuals(HOME_CONFIGURATION, 0, mid)[0])
    assert kept[0] < 1e-3


def test_limit_margin_is_validated():
    _, reach, _ = _reach()
    with pytest.raises(InvalidInput, match=r"limit_margin must be a finite angle >= 0"):
        reach.residuals(HOME_CONFIGURATION, 0, np.zeros(3), limit_margin=-0.1)
    with pytest.raises(InvalidInput, match=r"limit_margin must be a finite angle >= 0"):
        reach.residuals(HOME_CONFIGURATION, 0, np.zeros(3), limit_margin=float("nan"))
