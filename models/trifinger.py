"""TriFinger Pro on its stage, with a cube or a cuboid: controller model and MuJoCo plant.

Both models come from the same installed description (``robot-properties-fingers``,
``urdf/pro/trifingerpro.urdf``):

* controller: :meth:`RobotModel.from_urdf` (fixed base, 9 revolute joints, fingertip frames
  ``finger_tip_link_{0,120,240}``);
* plant: MuJoCo's URDF importer (``fusestatic="false"`` so that the fixed fingertip links and
  their frames are kept, inertias taken as written, no mass/inertia bounding), then edited with
  :class:`mujoco.MjSpec`: table plane at z = 0, arena boundary, torque motors, fingertip
  collision capsules and sensors, the free object.

The arena wall (``high_table_boundary.stl``, visual) collides through 48 boxes that follow
its inner profile: vertical at r = 0.195 m up to z = 0.035 m, then a cone out to r = 0.278 m
at the top, z = 0.175 m. It stops the object and the fingers (lower links that reach out).

Fingertip model. The tip frame ``finger_tip_link_*`` is the centre of the hemispherical tip
(radius 10 mm, measured on ``tip_sim.stl``). Its collision shape is a capsule of radius
10 mm from the tip centre 11.5 mm up the finger (the shape of ``tip_sim.stl``); the other
links collide with the convex hulls of their STL meshes.

Fingertip sensors, per finger ``i`` (names in ``MujocoPlant.read().sensors``):

* ``fingertip{i}_touch`` (1,) [N]: normal contact force on the tip link (MuJoCo ``touch``
  sensor on the site ``fingertip{i}_touch_zone``, a capsule 2 mm wider than the tip's
  collision capsule around its whole axis). ``trifinger_simulation`` sums the normal forces
  of every contact of the tip link (``getContactPoints(linkIndexA=tip)``), so a contact on
  the capsule's side, up the finger, counts as it does there. (Before 2026-12-24 the site
  was a 12 mm sphere around the tip centre: the side of the capsule could press on the
  object unfelt, and an Into pressed on for its 2 s timeout.)
* ``fingertip{i}_force`` (3,) [N]: net contact force that the environment applies on the
  tip geom, world axes (MuJoCo ``contact`` sensor, ``reduce="netforce"``);
* ``fingertip{i}_tip_force`` (1,) [-]: the real robot's normalised reading, modelled as
  ``clip(0.05 + touch / 5 N, 0, 1)``: the real sensor reads about 0.05 without contact and
  is not calibrated; the 5 N full-scale is an assumption, stated in ``params``. It is a
  derived sensor (``params["derived_sensors"]``) computed by the plant bridge.
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np

from wbc.errors import InvalidInput
from wbc.robot import RobotModel

from .assets import fingers_dir
from .scene import Scene

__all__ = ["build_trifinger", "OBJECTS", "FINGER_ANGLES", "HOME_CONFIGURATION"]

#: the finger suffixes in the URDF, in fingertip role order
FINGER_ANGLES = ("0", "120", "240")

#: a configuration with the fingers up and clear of an object at the centre [rad]
HOME_CONFIGURATION = np.array([0.0, 0.9, -2.0] * 3)

#: object name -> (half sizes [m], mass [kg])
OBJECTS: dict[str, tuple[tuple[float, float, float], float]] = {
    "cube": ((0.0325, 0.0325, 0.0325), 0.094),
    "cuboid": ((0.01, 0.04, 0.01), 0.016),
}

_TORQUE_LIMIT_NM = 0.396
_TIP_RADIUS_M = 0.01
_TIP_CAPSULE_HALF_LENGTH_M = 0.00575  # capsule axis from the tip centre 11.5 mm up
_TIP_SITE_RADIUS_M = 0.012
_ARENA_RADIUS_M = 0.195
_BOUNDARY_HEIGHT_M = 0.175
#: inner profile of the wall (r [m], z [m]): vertical, then a cone to the top
_BOUNDARY_PROFILE_M = ((0.195, 0.0), (0.195, 0.035), (0.278, 0.175))
_BOUNDARY_SEGMENTS = 24
_TIP_FORCE_FULL_SCALE_N = 5.0
_TIP_FORCE_NO_CONTACT = 0.05


def _urdf_path() -> Path:
    return fingers_dir() / "urdf" / "pro" / "trifingerpro.urdf"


def _load_spec() -> mujoco.MjSpec:
    """The robot as an MjSpec, from the URDF with package paths resolved."""
    root = fingers_dir()
    text = _urdf_path().read_text()
    text = text.replace("package://robot_properties_fingers/", f"{root}/")
    extension = (
        '<mujoco><compiler fusestatic="false" discardvisual="false" strippath="false" '
        'balanceinertia="false" boundmass="0" boundinertia="0" angle="radian"/></mujoco>'
    )
    text = re.sub(r"(<robot [^>]*>)", lambda m: m.group(1) + extension, text, count=1)
    return mujoco.MjSpec.from_string(text)


def _box_inertia(half: np.ndarray, mass: float) -> np.ndarray:
    """Diagonal inertia [kg m^2] of a uniform box with half sizes ``half`` [m]."""
    a2 = (2 * half) ** 2
    return mass / 12.0 * np.array([a2[1] + a2[2], a2[0] + a2[2], a2[0] + a2[1]])


def _boundary_boxes() -> list[tuple[str, list[float], list[float], list[float]]]:
    """Collision boxes of the arena wall: (name, half sizes [m], position [m], quat wxyz).

    The wall of ``high_table_boundary.stl`` is vertical at r = 0.195 m up to about
    z = 0.035 m, then flares out to r = 0.278 m at its top (z = 0.175 m). Each of the
    ``_BOUNDARY_SEGMENTS`` sectors gets a vertical box and a box tilted along that cone.
    """
    t = 0.02  # wall thickness [m]
    (r0, z0), (r1, z1), (r2, z2) = _BOUNDARY_PROFILE_M
    tilt = np.arctan2(r2 - r1, z2 - z1)  # from vertical [rad]
    length = np.hypot(r2 - r1, z2 - z1)
    half_angle = np.pi / _BOUNDARY_SEGMENTS
    boxes = []
    for k in range(_BOUNDARY_SEGMENTS):
        phi = 2 * np.pi * k / _BOUNDARY_SEGMENTS
        radial = np.array([np.cos(phi), np.sin(phi), 0.0])
        q_phi = np.array([np.cos(phi / 2), 0, 0, np.sin(phi / 2)])
        low_centre = (r0 + t / 2) * radial + [0, 0, (z1 - z0) / 2]
        low_size = [t / 2, (r0 + t) * np.tan(half_angle) + 1e-3, (z1 - z0) / 2]
        boxes.append((f"boundary{k}_low", low_size, low_centre.tolist(), q_phi.tolist()))
        normal = np.cos(tilt) * radial + [0, 0, -np.sin(tilt)]
        mid = (r1 + r2) / 2 * radial + [0, 0, (z1 + z2) / 2]
        q_tilt = np.array([np.cos(tilt / 2), 0, np.sin(tilt / 2), 0])
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, q_phi, q_tilt)
        up_size = [t / 2, (r2 + t) * np.tan(half_angle) + 1e-3, length / 2]
        boxes.append((f"boundary{k}_up", up_size, (mid + normal * t / 2).tolist(), quat.tolist()))
    return boxes


def _controller_model() -> RobotModel:
    """The Pinocchio model with the real motor torque limit: the URDF says 1000 N·m, the
    motors give 0.396 N·m, so the controller's default torque limits must use the latter."""
    model = RobotModel.from_urdf(_urdf_path(), name="trifingerpro").model
    model.effortLimit[:] = _TORQUE_LIMIT_NM
    return RobotModel(model, name="trifingerpro")


def build_trifinger(
    object: str = "cube",
    *,
    timestep: float = 0.001,
    object_position: tuple[float, float, float] | None = None,
    tip_friction: float = 0.8,
    object_friction: float = 0.5,
    table_friction: float = 0.5,
    boundary: bool = True,
) -> Scene:
    """Build the TriFinger Pro scene.

    Friction: MuJoCo takes the larger sliding coefficient of the two geoms in contact, so
    with the defaults tip-object and tip-table contacts have mu = ``tip_friction`` and
    object-table contacts mu = ``max(object_friction, table_friction)``.

    Args:
        object: ``"cube"`` (65 mm, 94 g) or ``"cuboid"`` (20 x 80 x 20 mm, 16 g), uniform
            density, or ``"none"``.
        timestep: physics step [s].
        object_position: initial object centre [m] (default: resting at the arena centre).
        tip_friction: sliding friction coefficient of the fingertips [-].
        object_friction: sliding friction coefficient of the object [-].
        table_friction: sliding friction coefficient of the table and boundary [-].
        boundary: add the arena boundary wall (inner radius 0.195 m, height 0.175 m).

    Returns:
        The scene; ``objects["object"]`` is the object's body name (absent for ``"none"``).
    """
    valid = [*OBJECTS, "none"]
    if object not in valid:
        raise InvalidInput(f"unknown object {object!r}; valid objects: {valid}")
    if not (np.isfinite(timestep) and 0 < timestep <= 0.01):
        raise InvalidInput(f"timestep must be in (0, 0.01] s, got {timestep!r}")
    for name, mu in [("tip", tip_friction), ("object", object_friction), ("table", table_friction)]:
        if not (np.isfinite(mu) and mu >= 0):
            raise InvalidInput(f"{name}_friction must be >= 0, got {mu!r}")

    robot = _controller_model()
    spec = _load_spec()
    spec.modelname = f"trifinger_{object}"
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960

    frames, sites = {}, {}
    for i, angle in enumerate(FINGER_ANGLES):
        tip = spec.body(f"finger_tip_link_{angle}")
        for geom in list(tip.geoms):
            if geom.contype or geom.conaffinity:  # the tip's mesh collision hull
                spec.delete(geom)
        tip.add_geom(
            name=f"fingertip{i}_geom",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[_TIP_RADIUS_M, _TIP_CAPSULE_HALF_LENGTH_M, 0],
            pos=[0, 0, _TIP_CAPSULE_HALF_LENGTH_M],
            friction=[tip_friction, 0.005, 0.0001],
            rgba=[0.33, 0.36, 0.37, 0.0],
            group=3,
            mass=0,
        )
        tip.add_site(
            name=f"fingertip{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[_TIP_SITE_RADIUS_M, 0, 0],
            rgba=[1, 0, 0, 0.3],
            group=4,
        )
        tip.add_site(
            name=f"fingertip{i}_touch_zone",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[_TIP_SITE_RADIUS_M, _TIP_CAPSULE_HALF_LENGTH_M, 0],
            pos=[0, 0, _TIP_CAPSULE_HALF_LENGTH_M],
            rgba=[1, 0, 0, 0.3],
            group=4,
        )
        frames[f"fingertip{i}"] = f"finger_tip_link_{angle}"
        sites[f"fingertip{i}"] = f"fingertip{i}"
        # the joint limits keep a finger off itself; skip the mesh hulls' false contacts
        links = ["upper", "middle", "lower", "tip"]
        for a in range(len(links)):
            for b in range(a + 2, len(links)):
                spec.add_exclude(
                    bodyname1=f"finger_{links[a]}_link_{angle}",
                    bodyname2=f"finger_{links[b]}_link_{angle}",
                )
        spec.add_sensor(
            name=f"fingertip{i}_touch",
            type=mujoco.mjtSensor.mjSENS_TOUCH,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=f"fingertip{i}_touch_zone",
        )
        sensor = spec.add_sensor(
            name=f"fingertip{i}_force",
            type=mujoco.mjtSensor.mjSENS_CONTACT,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname=f"fingertip{i}_geom",
        )
        sensor.intprm[:3] = [2, 3, 1]  # data = force, reduce = netforce, num = 1

    for geom in spec.geoms:  # the links' collision hulls: hidden in renders (group 3)
        if geom.contype or geom.conaffinity:
            geom.group = 3
    for joint in robot.joint_names:
        spec.add_actuator(
            name=joint,
            target=joint,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            ctrlrange=[-_TORQUE_LIMIT_NM, _TORQUE_LIMIT_NM],
            gear=[1, 0, 0, 0, 0, 0],
        )

    world = spec.worldbody
    world.add_light(name="top", pos=[0, 0, 1.2], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_light(name="side", pos=[0.6, -0.6, 0.8], dir=[-1, 1, -1.2], diffuse=[0.4] * 3)
    world.add_camera(name="overview", pos=[0.55, -0.55, 0.55], xyaxes=[1, 1, 0, -0.4, 0.4, 0.8])
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.4, 0.4, 0.01],
        friction=[table_friction, 0.005, 0.0001],
        rgba=[0.31, 0.27, 0.25, 1],
    )
    if boundary:
        spec.add_mesh(
            name="boundary_mesh", file=str(fingers_dir() / "meshes" / "high_table_boundary.stl")
        )
        world.add_geom(
            name="boundary_visual",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname="boundary_mesh",
            contype=0,
            conaffinity=0,
            group=1,
            rgba=[0.95, 0.95, 0.95, 0.35],
        )
        for name, size, pos, quat in _boundary_boxes():
            world.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=size,
                pos=pos,
                quat=quat,
                friction=[table_friction, 0.005, 0.0001],
                rgba=[0.95, 0.95, 0.95, 0.0],
                group=3,
                contype=1,
                conaffinity=1,
            )

    params: dict = {
        "timestep_s": timestep,
        "torque_limit_Nm": _TORQUE_LIMIT_NM,
        "tip_radius_m": _TIP_RADIUS_M,
        "tip_friction": tip_friction,
        "object_friction": object_friction,
        "table_friction": table_friction,
        "tip_object_friction": max(tip_friction, object_friction),
        "object_table_friction": max(object_friction, table_friction),
        "arena_radius_m": _ARENA_RADIUS_M,
        "boundary_height_m": _BOUNDARY_HEIGHT_M if boundary else 0.0,
        "boundary_profile_r_z_m": _BOUNDARY_PROFILE_M if boundary else (),
        "table_height_m": 0.0,
        "contact_solref_timeconst_s_dampratio": (0.02, 1.0),  # MuJoCo defaults
        "contact_solimp_default": (0.9, 0.95, 0.001, 0.5, 2.0),
        "friction_cone": "elliptic",
        "impratio": 10.0,
        "integrator": "implicitfast",
        "joint_damping_Nms_per_rad": 0.0,
        "joint_armature_kgm2": 0.0,
        "joint_frictionloss_Nm": 0.0,
        "tip_force_full_scale_N": _TIP_FORCE_FULL_SCALE_N,
        "tip_force_no_contact": _TIP_FORCE_NO_CONTACT,
        "home_configuration_rad": HOME_CONFIGURATION.copy(),
        # name -> (source sensor, offset, scale, lower, upper): clip(offset + scale * x, lo, hi)
        "derived_sensors": {
            f"fingertip{i}_tip_force": (
                f"fingertip{i}_touch",
                _TIP_FORCE_NO_CONTACT,
                1.0 / _TIP_FORCE_FULL_SCALE_N,
                0.0,
                1.0,
            )
            for i in range(3)
        },
    }
    objects = {}
    if object != "none":
        half, mass = OBJECTS[object]
        half_arr = np.array(half)
        inertia = _box_inertia(half_arr, mass)
        if object_position is None:
            object_position = (0.0, 0.0, half[2])
        body = world.add_body(
            name=object,
            pos=list(object_position),
            mass=mass,
            # the inertial frame at the box centre: without ipos the compiler puts it at the
            # body position (the centre of mass 32.5 mm off, on a face of the cube)
            ipos=[0.0, 0.0, 0.0],
            iquat=[1.0, 0.0, 0.0, 0.0],
            inertia=inertia.tolist(),
            explicitinertial=True,
        )
        body.add_freejoint(name=f"{object}_freejoint")
        body.add_geom(
            name=f"{object}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(half),
            friction=[object_friction, 0.005, 0.0001],
            rgba=[0.9, 0.3, 0.2, 1],
            mass=0,
            contype=3,
            conaffinity=3,
        )
        body.add_site(name=object, size=[0.005, 0, 0], rgba=[0, 0, 1, 1], group=4)
        objects["object"] = object
        params[f"{object}_mass_kg"] = mass
        params[f"{object}_size_m"] = tuple(float(x) for x in 2 * half_arr)
        params[f"{object}_inertia_kgm2"] = tuple(float(x) for x in inertia)

    mj_model = spec.compile()
    for name in robot.joint_names:
        if mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name) < 0:
            raise InvalidInput(f"joint {name!r} of the URDF is missing in the MuJoCo model")
    key_qpos = mj_model.qpos0.copy()
    for name, value in zip(robot.joint_names, HOME_CONFIGURATION, strict=True):
        key_qpos[mj_model.joint(name).qposadr[0]] = value
    spec.add_key(name="home", qpos=key_qpos.tolist())
    mj_model = spec.compile()

    return Scene(
        name="trifinger",
        robot=robot,
        mj_model=mj_model,
        joint_names=list(robot.joint_names),
        frames=frames,
        sites=sites,
        objects=objects,
        params=params,
    )
