"""The humanoid scene: Unitree G1 (29 DoF) on a floor, optionally with a table on casters.

Robot choice: the Unitree G1 of example-robot-data (``g1_description/urdf/
g1_29dof_rev_1_0.urdf``). It works with both libraries: 33.34 kg, 29 revolute joints (legs
6+6, waist 3, arms 7+7), an effort limit on every joint (5 to 139 N·m), and STL meshes that
MuJoCo loads (kept for display only). Talos (``talos_reduced.urdf``: 90.3 kg, nv = 38) would
work too but is three times heavier and larger; it is not needed. By default the six wrist
joints (effort limits of 25, 5, 5 N·m, light links) are locked at 0 in both models, so the
controller has nq = 7 + 23 = 30, nv = 6 + 23 = 29 (``lock_wrists=False`` keeps them:
nq = 36, nv = 35).

Controller model: ``RobotModel`` from the URDF with a free-flyer root (``root_joint``), plus
added operational frames:

* ``left_sole`` / ``right_sole``: centre of the sole rectangle, on the sole plane, with the
  orientation of the ankle-roll link (z up when the foot is flat);
* ``left_sole_corner_0..3`` / ``right_sole_corner_0..3``: the rectangle's corners, in the
  order front-left, front-right, back-right, back-left (``+x+y, +x-y, -x-y, -x+y`` in the
  sole frame);
* ``left_hand`` / ``right_hand``: the palm point, 6 cm along x from the rubber-hand frame.

Plant model: ``mujoco.MjSpec`` from the same URDF (``package://`` meshes resolved), a free
joint ``root_joint`` on the pelvis, the locked joints removed, one torque actuator per joint
(named like the joint, ``ctrlrange`` = ± the URDF effort limit [N·m]), a floor plane, and
a site at every added frame (same parent body, same placement: the URDF importer fuses
fixed links, so frames of fused links are re-created as sites). Velocity limits are not in
the MuJoCo model (the importer drops them). Armature, joint damping and joint friction are
zero in both models.

Contacts: the URDF's mesh collision geoms are kept for display only (no collision). Each
foot has 4 spheres (radius ``foot_sphere_radius_m``) whose lowest points are the 4 corner
frames, the rectangle of the URDF's own foot spheres (x from -0.05 to 0.12 m, y ± 0.03 m in
the ankle-roll frame, sole plane at z = -0.035 m), so the controller's surface contact and
MuJoCo's contacts are at the same points. Collision bit 1: floor and feet. Bit 2: a sphere
at each hand and the table (handles and top). Touch sensors ``<site>_touch`` measure the
normal force [N] at each sole and hand.

Standing configuration ``params["q_stand"]``: knees bent by ``knee_bend_rad``, the hip
pitch solved so that the CoM is above the sole centres, the ankle pitch so that the soles
are level, the base height from forward kinematics so that the soles are at z = 0, arms
raised forward with the elbows bent (hands in front of the torso).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from scipy.optimize import brentq

from wbc.errors import InvalidInput, ModelNotFound
from wbc.robot import RobotModel

from .assets import example_robot_data_dir
from .scene import Scene
from .table import TABLE_COLLISION_BIT, add_table

__all__ = ["build_humanoid", "foot_contacts", "ROBOT_NAMES", "SIDES", "FLOOR_COLLISION_BIT"]

#: left/right prefixes of frames, sites and roles
SIDES = ("left", "right")
#: contype / conaffinity bit of the floor and the feet
FLOOR_COLLISION_BIT = 1


@dataclass(frozen=True)
class _Description:
    """What build_humanoid needs to know about one robot description."""

    urdf: str  # relative to example_robot_data_dir()
    foot_frame: str  # "{side}" is replaced by left / right
    sole_center_m: tuple[float, float, float]  # in the foot frame
    foot_half_length_m: float
    foot_half_width_m: float
    hand_frame: str
    hand_offset_m: tuple[float, float, float]  # palm point in the hand frame
    wrist_joints: tuple[str, ...]
    hip_pitch: str
    knee: str
    ankle_pitch: str
    arm_pose_rad: Mapping[str, float]  # per-side joint (with "{side}") -> angle


_G1 = _Description(
    urdf="g1_description/urdf/g1_29dof_rev_1_0.urdf",
    foot_frame="{side}_ankle_roll_link",
    sole_center_m=(0.035, 0.0, -0.035),
    foot_half_length_m=0.085,
    foot_half_width_m=0.03,
    hand_frame="{side}_rubber_hand",
    hand_offset_m=(0.06, 0.0, 0.0),
    wrist_joints=("{side}_wrist_roll_joint", "{side}_wrist_pitch_joint", "{side}_wrist_yaw_joint"),
    hip_pitch="{side}_hip_pitch_joint",
    knee="{side}_knee_joint",
    ankle_pitch="{side}_ankle_pitch_joint",
    arm_pose_rad={"{side}_shoulder_pitch_joint": -0.5, "{side}_elbow_joint": 1.0},
)

_ROBOTS: dict[str, _Description] = {"g1": _G1}
#: valid values of ``build_humanoid(robot=...)``
ROBOT_NAMES = tuple(_ROBOTS)


def _sided(name: str, side: str) -> str:
    return name.replace("{side}", side)


def _resolve_meshes(spec: mujoco.MjSpec, share_dir: Path) -> None:
    """Replace ``package://<pkg>/<path>`` mesh files by ``<share_dir>/<pkg>/<path>``."""
    for mesh in spec.meshes:
        if mesh.file.startswith("package://"):
            path = share_dir / mesh.file[len("package://") :]
            if not path.is_file():
                raise ModelNotFound(f"mesh {mesh.file!r} not found at {str(path)!r}")
            mesh.file = str(path)


def _add_frames(model: pin.Model, desc: _Description) -> dict[str, list[str]]:
    """Add the sole, corner and hand frames to ``model`` (in place); role -> frame names."""
    roles: dict[str, list[str]] = {}
    hl, hw = desc.foot_half_length_m, desc.foot_half_width_m
    corners = np.array([[hl, hw, 0.0], [hl, -hw, 0.0], [-hl, -hw, 0.0], [-hl, hw, 0.0]])
    for side in SIDES:
        foot = model.frames[model.getFrameId(_sided(desc.foot_frame, side))]
        sole = foot.placement * pin.SE3(np.eye(3), np.array(desc.sole_center_m))
        names = [f"{side}_sole"] + [f"{side}_sole_corner_{i}" for i in range(4)]
        offsets = [np.zeros(3), *corners]
        for name, offset in zip(names, offsets, strict=True):
            placement = sole * pin.SE3(np.eye(3), offset)
            model.addFrame(pin.Frame(name, foot.parentJoint, placement, pin.FrameType.OP_FRAME))
        roles[f"{side}_foot"] = names
        hand = model.frames[model.getFrameId(_sided(desc.hand_frame, side))]
        placement = hand.placement * pin.SE3(np.eye(3), np.array(desc.hand_offset_m))
        model.addFrame(
            pin.Frame(f"{side}_hand", hand.parentJoint, placement, pin.FrameType.OP_FRAME)
        )
        roles[f"{side}_hand"] = [f"{side}_hand"]
    return roles


def _standing_configuration(robot: RobotModel, desc: _Description, knee_rad: float) -> np.ndarray:
    """q with the soles flat at z = 0 and the CoM above the sole centres (x, y)."""
    model, data = robot.model, robot.model.createData()
    sole_ids = [robot.frame_id(f"{side}_sole") for side in SIDES]
    q = robot.neutral()
    for side in SIDES:
        for joint, angle in desc.arm_pose_rad.items():
            q[robot.q_index(_sided(joint, side))] = angle
        q[robot.q_index(_sided(desc.knee, side))] = knee_rad

    def set_hip(hip_rad: float) -> np.ndarray:
        for side in SIDES:
            q[robot.q_index(_sided(desc.hip_pitch, side))] = hip_rad
            # hip, knee and ankle pitch axes are parallel at zero roll / yaw: level sole
            q[robot.q_index(_sided(desc.ankle_pitch, side))] = -(hip_rad + knee_rad)
        pin.framesForwardKinematics(model, data, q)
        return np.mean([data.oMf[i].translation for i in sole_ids], axis=0)

    def com_ahead_of_soles(hip_rad: float) -> float:
        soles = set_hip(hip_rad)
        return float(pin.centerOfMass(model, data, q)[0] - soles[0])

    hip = brentq(com_ahead_of_soles, -1.0, 0.5, xtol=1e-10)
    soles = set_hip(hip)
    q[2] = -soles[2]  # soles at z = 0
    return q


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidInput(f"{name} must be a finite number > 0, got {value!r}")
    return value


def build_humanoid(
    *,
    robot: str = "g1",
    table: bool = True,
    table_mass_kg: float | None = None,
    table_viscous_Ns_per_m: float = 30.0,
    table_offset_N: float = 10.0,
    lock_wrists: bool = True,
    knee_bend_rad: float = 0.4,
    foot_sphere_radius_m: float = 0.005,
    hand_radius_m: float = 0.03,
    floor_friction: float = 1.0,
    timestep_s: float = 0.002,
) -> Scene:
    """Build the humanoid scene (robot, floor and optionally the table on casters).

    Args:
        robot: robot description, one of :data:`ROBOT_NAMES`.
        table: add the table on casters (see :func:`wbc.models.table.add_table`) in front of
            the robot, handles just in front of the hands at ``q_stand``.
        table_mass_kg: mass of the table [kg] (default: the robot's mass).
        table_viscous_Ns_per_m: viscous coefficient c of the table's floor friction [N·s/m].
        table_offset_N: Coulomb-like offset b of the table's floor friction [N].
        lock_wrists: remove the wrist joints (locked at 0 rad) from both models.
        knee_bend_rad: knee angle of the standing configuration [rad].
        foot_sphere_radius_m: radius of the 4 contact spheres of each foot [m].
        hand_radius_m: radius of the collision sphere at each hand point [m].
        floor_friction: sliding friction coefficient of the floor and feet [-].
        timestep_s: MuJoCo physics time step [s].

    Returns:
        The scene. Roles in ``frames`` / ``sites``: ``left_foot``, ``right_foot`` (sole
        centres), ``left_hand``, ``right_hand``, ``left_foot_corner_0..3``,
        ``right_foot_corner_0..3``. ``objects``: ``{"table": "table"}`` with a table. Keys of
        ``params``: ``robot``, ``robot_mass_kg``, ``q_stand``, ``foot_length_m`` and
        ``foot_width_m`` (the sole rectangle's half length and half width [m], also as
        ``foot_half_length_m`` / ``foot_half_width_m``), ``foot_corner_frames``,
        ``foot_sphere_radius_m``, ``hand_radius_m``, ``floor_friction``, ``timestep_s``,
        ``locked_joints``, and the table's true parameters (``table_mass_kg``, ...).

    Raises:
        ModelNotFound: unknown ``robot`` (the message lists the valid names).
        InvalidInput: a mass, radius, friction or time step that is not > 0.
    """
    if robot not in _ROBOTS:
        raise ModelNotFound(f"unknown humanoid robot {robot!r}; valid robots: {list(ROBOT_NAMES)}")
    if table_mass_kg is not None:
        _check_positive("table_mass_kg", table_mass_kg)
    for name, value in (
        ("table_viscous_Ns_per_m", table_viscous_Ns_per_m),
        ("foot_sphere_radius_m", foot_sphere_radius_m),
        ("hand_radius_m", hand_radius_m),
        ("floor_friction", floor_friction),
        ("timestep_s", timestep_s),
    ):
        _check_positive(name, value)
    if not np.isfinite(table_offset_N) or table_offset_N < 0:
        raise InvalidInput(f"table_offset_N must be a finite number >= 0, got {table_offset_N!r}")
    desc = _ROBOTS[robot]
    robots_dir = example_robot_data_dir()
    urdf = robots_dir / desc.urdf
    if not urdf.is_file():
        raise ModelNotFound(f"URDF of {robot!r} not found: {str(urdf)!r}")

    # ---------------------------------------------------------------- controller model
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    roles = _add_frames(full, desc)
    locked = {_sided(j, s): 0.0 for s in SIDES for j in desc.wrist_joints} if lock_wrists else {}
    model = RobotModel(full, name=robot)
    if locked:
        model = model.locked(locked)
    q_stand = _standing_configuration(model, desc, float(knee_bend_rad))
    robot_mass = float(pin.computeTotalMass(model.model))

    # ---------------------------------------------------------------- plant model
    spec = mujoco.MjSpec.from_file(str(urdf))
    _resolve_meshes(spec, robots_dir.parent.parent)
    spec.modelname = f"{robot}_humanoid"
    spec.option.timestep = timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for geom in spec.geoms:  # URDF geometry: display only
        geom.contype, geom.conaffinity, geom.group = 0, 0, 1
    for joint in locked:
        spec.delete(spec.joint(joint))
    root_body = spec.worldbody.first_body()
    root_body.add_freejoint(name="root_joint")
    joint_body = {j.name: b for b in spec.bodies for j in b.joints}
    pm = model.model

    frames: dict[str, str] = {}
    for role, names in roles.items():
        for k, name in enumerate(names):
            frame = pm.frames[pm.getFrameId(name)]
            body = joint_body[pm.names[frame.parentJoint]]
            quat = pin.Quaternion(frame.placement.rotation).coeffs()  # x y z w
            pos = frame.placement.translation
            site = body.add_site(name=name, pos=pos, quat=[quat[3], *quat[:3]], group=3)
            if k == 0:
                key = role
            else:
                key = f"{role}_corner_{k - 1}"
            frames[key] = name
            if role.endswith("_foot") and k > 0:  # corner sphere, touching the sole plane
                z_axis = frame.placement.rotation[:, 2]
                body.add_geom(
                    name=f"{name}_sphere",
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[foot_sphere_radius_m, 0, 0],
                    pos=pos + foot_sphere_radius_m * z_axis,
                    contype=FLOOR_COLLISION_BIT,
                    conaffinity=FLOOR_COLLISION_BIT,
                    condim=3,
                    friction=[floor_friction, 0.005, 0.0001],
                    rgba=[0.9, 0.3, 0.3, 1.0],
                )
            elif role.endswith("_foot"):  # sole site: a box for the touch sensor
                site.type = mujoco.mjtGeom.mjGEOM_BOX
                site.size = [
                    desc.foot_half_length_m + 2 * foot_sphere_radius_m,
                    desc.foot_half_width_m + 2 * foot_sphere_radius_m,
                    2 * foot_sphere_radius_m,
                ]
                spec.add_sensor(
                    name=f"{name}_touch",
                    type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objname=name,
                    objtype=mujoco.mjtObj.mjOBJ_SITE,
                )
            else:  # hand: a colliding sphere and a touch sensor
                body.add_geom(
                    name=f"{name}_sphere",
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[hand_radius_m, 0, 0],
                    pos=pos,
                    contype=TABLE_COLLISION_BIT,
                    conaffinity=TABLE_COLLISION_BIT,
                    condim=3,
                    rgba=[0.3, 0.3, 0.9, 0.5],
                )
                site.type = mujoco.mjtGeom.mjGEOM_SPHERE
                site.size = [hand_radius_m * 1.2, 0, 0]
                spec.add_sensor(
                    name=f"{name}_touch",
                    type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objname=name,
                    objtype=mujoco.mjtObj.mjOBJ_SITE,
                )
    for name, effort in zip(model.joint_names, model.effort_limit, strict=True):
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-effort, effort],
        )
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=FLOOR_COLLISION_BIT,
        conaffinity=FLOOR_COLLISION_BIT,
        friction=[floor_friction, 0.005, 0.0001],
        rgba=[0.8, 0.8, 0.8, 1.0],
    )
    spec.worldbody.add_light(pos=[0, 0, 3], dir=[0, 0, -1])

    params: dict[str, Any] = {
        "robot": robot,
        "robot_mass_kg": robot_mass,
        "q_stand": q_stand,
        "foot_length_m": desc.foot_half_length_m,
        "foot_width_m": desc.foot_half_width_m,
        "foot_half_length_m": desc.foot_half_length_m,
        "foot_half_width_m": desc.foot_half_width_m,
        "foot_corner_frames": {r: n[1:] for r, n in roles.items() if r.endswith("_foot")},
        "foot_sphere_radius_m": foot_sphere_radius_m,
        "hand_radius_m": hand_radius_m,
        "floor_friction": floor_friction,
        "timestep_s": timestep_s,
        "locked_joints": dict(locked),
    }
    objects: dict[str, str] = {}
    if table:
        data = pm.createData()
        pin.framesForwardKinematics(pm, data, q_stand)
        hands = np.array([data.oMf[model.frame_id(f"{s}_hand")].translation for s in SIDES])
        handle_radius, reach, half_length = 0.015, 0.08, 0.3
        handle_x = float(hands[:, 0].mean()) + hand_radius_m + handle_radius + 0.005
        params |= add_table(
            spec,
            mass_kg=robot_mass if table_mass_kg is None else table_mass_kg,
            position=(handle_x + reach + half_length, 0.0),
            viscous_Ns_per_m=table_viscous_Ns_per_m,
            offset_N=table_offset_N,
            top_half_size_m=(half_length, 0.4),
            top_height_m=float(hands[:, 2].mean()),
            handle_half_separation_m=float(abs(hands[:, 1]).mean()),
            handle_reach_m=reach,
            handle_radius_m=handle_radius,
        )
        objects["table"] = params["table_body"]

    mj_model = spec.compile()
    mj_joints = [mj_model.joint(i).name for i in range(mj_model.njnt)]
    robot_joints = mj_joints[1 : 1 + model.na]
    if mj_joints[0] != "root_joint" or robot_joints != model.joint_names:
        raise ModelNotFound(  # a description the two importers read differently
            f"MuJoCo joints {mj_joints} do not match Pinocchio joints {model.joint_names}"
        )
    return Scene(
        name="humanoid",
        robot=model,
        mj_model=mj_model,
        joint_names=list(robot_joints),
        frames=frames,
        sites=dict(frames),
        objects=objects,
        params=params,
    )


def foot_contacts(scene: Scene, **options) -> list:
    """The two soles as :class:`~wbc.contacts.SurfaceContact` s named ``left_foot`` and
    ``right_foot``, sized from the scene; ``options`` go to SurfaceContact (``model``, ``mu``,
    ``min_normal_force``, ...)."""
    from wbc.contacts import SurfaceContact

    return [
        SurfaceContact(
            f"{side}_foot",
            scene.frames[f"{side}_foot"],
            half_length=scene.params["foot_half_length_m"],
            half_width=scene.params["foot_half_width_m"],
            **options,
        )
        for side in ("left", "right")
    ]
