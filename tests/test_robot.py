"""RobotModel: loading URDF / MJCF, names, limits, locked joints, errors."""

import numpy as np
import pytest
from core_models import panda

from wbc import InvalidFrame, InvalidJoint, ModelNotFound, RobotModel
from wbc.models.assets import example_robot_data_dir

PENDULUM_MJCF = """
<mujoco model="double_pendulum">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base" pos="0 0 1">
      {free}
      <geom type="sphere" size="0.05" mass="{base_mass}"/>
      <body name="link1">
        <joint name="j1" type="hinge" axis="0 1 0" range="-1.5 1.5" limited="true"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" mass="1.0"/>
        <body name="link2" pos="0 0 -0.5">
          <joint name="j2" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.5" size="0.03" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_urdf_names_and_limits_by_joint():
    robot = panda()
    assert robot.joint_names[0] == "panda_joint1" and robot.na == 7 and not robot.floating_base
    i4 = robot.joint_names.index("panda_joint4")
    assert robot.position_upper[i4] == pytest.approx(-0.0698)
    assert robot.effort_limit[0] == pytest.approx(87.0) and robot.effort_limit[6] == pytest.approx(
        12.0
    )
    assert robot.velocity_limit[0] == pytest.approx(2.175)
    vec = robot.joint_vector({"panda_joint2": 0.5})
    assert vec[1] == 0.5 and np.count_nonzero(vec) == 1


def test_floating_base_urdf():
    path = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    robot = RobotModel.from_urdf(path, floating_base=True)
    assert robot.floating_base and robot.nq == robot.na + 7 and robot.nv == robot.na + 6
    assert robot.q_joints == slice(7, 7 + robot.na) and robot.v_joints == slice(6, 6 + robot.na)


@pytest.mark.parametrize("free", [False, True])
def test_mjcf_fixed_and_floating(tmp_path, free):
    path = tmp_path / "pendulum.xml"
    path.write_text(
        PENDULUM_MJCF.format(free='<freejoint name="root"/>' if free else "", base_mass=2.0)
    )
    robot = RobotModel.from_mjcf(path)
    assert robot.floating_base is free
    assert robot.joint_names == ["j1", "j2"]
    assert robot.nv == (8 if free else 2)
    assert robot.position_lower[0] == pytest.approx(-1.5)
    total = sum(inertia.mass for inertia in robot.model.inertias)
    assert total == pytest.approx(
        3.5
    )  # base 2 kg (welded to the world without a freejoint) + links


def test_errors_name_the_valid_choices(tmp_path):
    robot = panda()
    with pytest.raises(InvalidFrame, match="unknown frame 'hand'; valid frames: .*'panda_hand'"):
        robot.frame_id("hand")
    with pytest.raises(InvalidJoint, match="unknown joint 'elbow'; valid joints: .*'panda_joint4'"):
        robot.joint_vector({"elbow": 1.0})
    with pytest.raises(ModelNotFound, match="URDF file not found"):
        RobotModel.from_urdf(tmp_path / "missing.urdf")
    with pytest.raises(InvalidJoint, match="'nope'"):
        robot.locked({"nope": 0.0})
