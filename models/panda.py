"""Franka Emika Panda holding a square peg above a square hole: the peg-in-hole scene.

Both models come from the same file, ``panda_description/urdf/panda.urdf`` of
example-robot-data:

* **Controller** (Pinocchio, 7 DoF): the URDF with the two finger joints locked at the peg's
  half width, plus the peg's mass and inertia appended to ``panda_joint7`` and the frames
  ``peg`` (peg centre), ``wrist_ft`` (peg top centre, where the force-torque sensor sits) and
  ``peg_tip`` (peg bottom centre), all with the orientation of ``panda_hand``.
* **Plant** (MuJoCo, built with :class:`mujoco.MjSpec` from the same URDF): visual ``.dae``
  meshes dropped, collision STL meshes loaded from the installed folder, fixed links kept as
  bodies (``fusestatic`` off), the finger joints turned into fixed joints at the same
  opening, URDF joint damping removed. Then: torque motors (ctrlrange 87 N·m on joints 1-4,
  12 N·m on joints 5-7), the peg as a welded child body of ``panda_hand`` (so the wrist
  force / torque sensors at its top measure everything the peg touches), a table whose top
  is the plane ``z = 0`` (the robot stands on it) and a blind square hole made of four
  boxes (MuJoCo collides meshes by their convex hull, so a hole cannot be one mesh) on a
  mocap body ``hole_base`` (move it with ``data.mocap_pos`` to model hole-pose errors).

Both models have exactly the same 7 joints, the same inertias and zero armature, damping
and friction, unless ``plant_friction=True``, which adds joint friction (``frictionloss``)
and viscous damping to the MuJoCo plant only: the controller does not know about them.

Contact model, chosen so that a 0.5 mm clearance is real: ``margin = 0``, elliptic friction
cones, a stiff contact reference (``solref`` time constant 4 ms = 4 time steps, critically
damped) with a high impedance (``solimp`` 0.99 → 0.999 over 1 mm). With the defaults the
peg pressed onto the top of the hole base with 20 N penetrates it by
:data:`PENETRATION_20N_MM` (measured by :func:`measure_penetration`; the tests re-measure
it). Wrist sensors ``wrist_force`` / ``wrist_torque`` (site ``wrist_ft``, hand axes, at the
peg's top centre) read the force / torque the hand exerts on the peg, in the site frame: in
free space with the hand pointing down, ``(0, 0, -m_peg g)``; pressing down on a surface adds
a positive z force. Geoms of the robot do not collide with each other or with the peg (the
peg is held rigidly between the fingers); the robot, the peg, the table and the hole base
collide with each other.

Coordinates: world frame = robot base frame (``panda_link0``), z up. The hole's entrance
centre (site ``hole``, z axis up) is at ``hole_position_m`` (default ``(0.5, 0, 0.04)``:
0.5 m in front of the robot, 40 mm deep hole standing on the table). The peg's edges are
aligned with the ``panda_hand`` axes, the hole's with the world axes, so the peg fits when
the hand's z axis points down and its x axis along world x (:data:`HAND_DOWN_ROTATION`).
"""

from __future__ import annotations

import numbers
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput, InvalidJoint, ModelNotFound
from wbc.robot import RobotModel

from .assets import example_robot_data_dir
from .scene import Scene

__all__ = [
    "build_panda",
    "measure_penetration",
    "solve_peg_tip_ik",
    "panda_urdf_path",
    "JOINT_NAMES",
    "EFFORT_LIMITS_NM",
    "HAND_DOWN_ROTATION",
    "PENETRATION_20N_MM",
    "CONES",
    "INTEGRATORS",
]

JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
#: torque limits [N·m] of the Panda's joints (the actuators' ctrlrange)
EFFORT_LIMITS_NM = dict(zip(JOINT_NAMES, (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0), strict=True))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: hand orientation in the world frame for insertion: hand z down, hand x along world x
HAND_DOWN_ROTATION = np.diag([1.0, -1.0, -1.0])
#: the Panda's "ready" posture [rad] (hand pointing down), used as the IK seed
Q_READY_RAD = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}

# Contact defaults (see the module docstring).
DEFAULT_TIMESTEP_S = 0.001
DEFAULT_SOLREF = (0.004, 1.0)  # (time constant [s], damping ratio [-])
DEFAULT_SOLIMP = (0.99, 0.999, 0.001, 0.5, 2.0)  # (d0, dwidth, width [m], midpoint, power)
DEFAULT_FRICTION = 0.3  # sliding friction coefficient, peg / hole / table [-]
#: penetration [mm] of the peg pressed with 20 N onto the top of the hole base, measured with
#: :func:`measure_penetration` on ``build_panda()`` (default timestep, solref and solimp)
PENETRATION_20N_MM = 3.7e-4  # (MuJoCo defaults solref (0.02, 1), solimp (0.9, 0.95, 0.001): 0.10)

# plant_friction=True defaults (MuJoCo only, unknown to the controller)
DEFAULT_FRICTIONLOSS_NM = dict(zip(JOINT_NAMES, (1.5, 1.5, 1.5, 1.5, 0.5, 0.5, 0.5), strict=True))
DEFAULT_DAMPING_NMS = dict(zip(JOINT_NAMES, (0.5, 0.5, 0.5, 0.5, 0.1, 0.1, 0.1), strict=True))

# Geometry in the panda_hand frame [m]. The fingers' rubber pads span z = 0.094 .. 0.113.
_PEG_TOP_IN_HAND_M = 0.09
_FINGER_MAX_OPENING_M = 0.04
_HOLE_WALL_M = 0.04  # width of each of the four boxes around the hole
# collision bits: robot links hit the world only; peg and world hit each other
_ROBOT_BITS = (2, 0)
_PEG_BITS = (1, 1)
_WORLD_BITS = (1, 3)


def panda_urdf_path() -> Path:
    """The Panda URDF of example-robot-data."""
    return example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"


# ---------------------------------------------------------------------- validation
def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidInput(f"{name} must be a positive finite number, got {value!r}")
    return value


def _choice(name: str, value: str, valid: Mapping[str, Any]) -> Any:
    if value not in valid:
        raise InvalidInput(f"unknown {name} {value!r}; valid choices: {sorted(valid)}")
    return valid[value]


def _per_joint(
    name: str, values: Mapping[str, float] | None, default: Mapping[str, float]
) -> dict[str, float]:
    out = dict(default)
    for joint, value in (values or {}).items():
        if joint not in out:
            raise InvalidJoint(joint, JOINT_NAMES)
        if not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0.0:
            raise InvalidInput(f"{name}[{joint!r}] must be a number >= 0, got {value!r}")
        out[joint] = float(value)
    return out


# ---------------------------------------------------------------------- controller model
def _box_inertia(mass_kg: float, size_m: np.ndarray) -> np.ndarray:
    """Principal moments [kg·m²] of a solid box of full side lengths ``size_m``."""
    x2, y2, z2 = np.square(size_m)
    return mass_kg / 12.0 * np.array([y2 + z2, x2 + z2, x2 + y2])


def _build_pin_model(urdf: Path, finger_opening_m: float, peg: dict[str, Any] | None) -> pin.Model:
    full = pin.buildModelFromUrdf(str(urdf))
    q_lock = pin.neutral(full)
    for name in FINGER_JOINTS:
        q_lock[full.joints[full.getJointId(name)].idx_q] = finger_opening_m
    model = pin.buildReducedModel(full, [full.getJointId(n) for n in FINGER_JOINTS], q_lock)
    hand = model.frames[model.getFrameId("panda_hand")]
    joint7 = hand.parentJoint
    if peg is not None:
        centre = hand.placement * pin.SE3(np.eye(3), np.array([0, 0, peg["centre_z_m"]]))
        inertia = pin.Inertia(
            peg["mass_kg"], np.zeros(3), np.diag(_box_inertia(peg["mass_kg"], peg["size_m"]))
        )
        model.appendBodyToJoint(joint7, inertia, centre)
        hand_id = model.getFrameId("panda_hand")
        model.addBodyFrame("peg", joint7, centre, hand_id)
        for name, z in (("wrist_ft", peg["top_z_m"]), ("peg_tip", peg["tip_z_m"])):
            placement = hand.placement * pin.SE3(np.eye(3), np.array([0, 0, z]))
            model.addFrame(pin.Frame(name, joint7, hand_id, placement, pin.FrameType.OP_FRAME))
    # the controller's model has no joint friction, damping or rotor inertia
    model.damping[:] = 0.0
    model.friction[:] = 0.0
    model.armature[:] = 0.0
    return model


# ---------------------------------------------------------------------- plant model
def _urdf_for_mujoco(urdf: Path, finger_opening_m: float) -> str:
    """The URDF text MuJoCo can load: no visuals, absolute STL paths, fingers fixed."""
    meshes = urdf.parent.parent / "meshes" / "collision"
    root = ET.parse(urdf).getroot()
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    for mesh in root.iter("mesh"):
        mesh.set("filename", str(meshes / mesh.get("filename", "").rsplit("/", 1)[-1]))
    for joint in root.findall("joint"):
        if joint.get("name") in FINGER_JOINTS:
            axis_tag, origin = joint.find("axis"), joint.find("origin")
            if axis_tag is None or origin is None:
                raise ModelNotFound(f"{urdf}: finger joint {joint.get('name')!r} lacks axis/origin")
            axis = np.array([float(a) for a in axis_tag.get("xyz", "1 0 0").split()])
            xyz = np.array([float(a) for a in origin.get("xyz", "0 0 0").split()])
            xyz += finger_opening_m * axis
            origin.set("xyz", " ".join(repr(float(a)) for a in xyz))
            joint.set("type", "fixed")
            for child in list(joint):
                if child.tag in ("axis", "limit", "dynamics", "mimic"):
                    joint.remove(child)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"fusestatic": "false", "strippath": "false"})
    return ET.tostring(root, encoding="unicode")


def _add_box(body: mujoco.MjsBody, name: str, half_m, pos_m, bits, friction: float, rgba):
    geom = body.add_geom()
    geom.name = name
    geom.type = mujoco.mjtGeom.mjGEOM_BOX
    geom.size = np.asarray(half_m, float)
    geom.pos = np.asarray(pos_m, float)
    geom.contype, geom.conaffinity = bits
    geom.friction = np.array([friction, 0.005, 0.0001])
    geom.rgba = np.asarray(rgba, float)
    return geom


def _build_mj_spec(
    urdf: Path,
    *,
    finger_opening_m: float,
    peg: dict[str, Any] | None,
    hole: dict[str, Any],
    friction: float,
    frictionloss_nm: Mapping[str, float] | None,
    damping_nms: Mapping[str, float] | None,
) -> mujoco.MjSpec:
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(urdf, finger_opening_m))
    spec.modelname = "panda_peg_in_hole"
    for joint in spec.joints:
        # MuJoCo 4: damping is (linear, higher-order...) coefficients; only the linear one is used
        joint.damping = np.array(
            [0.0 if damping_nms is None else damping_nms[joint.name], 0.0, 0.0]
        )
        joint.frictionloss = 0.0 if frictionloss_nm is None else frictionloss_nm[joint.name]
        joint.armature = 0.0
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = _ROBOT_BITS
        geom.friction = np.array([friction, 0.005, 0.0001])
    for name in JOINT_NAMES:
        act = spec.add_actuator()
        act.name = name
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.set_to_motor()
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = np.array([-1.0, 1.0]) * EFFORT_LIMITS_NM[name]

    hand = spec.body("panda_hand")
    site = hand.add_site()
    site.name = "hand"
    tcp = spec.body("panda_hand_tcp").add_site()
    tcp.name = "tcp"
    if peg is not None:
        body = hand.add_body()
        body.name = "peg"
        body.pos = np.array([0.0, 0.0, peg["top_z_m"]])
        body.explicitinertial = True
        body.mass = peg["mass_kg"]
        body.ipos = np.array([0.0, 0.0, peg["centre_z_m"] - peg["top_z_m"]])
        body.inertia = _box_inertia(peg["mass_kg"], peg["size_m"])
        _add_box(body, "peg", peg["size_m"] / 2, body.ipos, _PEG_BITS, friction, (0.8, 0.5, 0.2, 1))
        for name, z in (("wrist_ft", 0.0), ("peg_tip", peg["tip_z_m"] - peg["top_z_m"])):
            s = body.add_site()
            s.name = name
            s.pos = np.array([0.0, 0.0, z])
        force = spec.add_sensor()
        force.name, force.type = "wrist_force", mujoco.mjtSensor.mjSENS_FORCE
        force.objtype, force.objname = mujoco.mjtObj.mjOBJ_SITE, "wrist_ft"
        torque = spec.add_sensor()
        torque.name, torque.type = "wrist_torque", mujoco.mjtSensor.mjSENS_TORQUE
        torque.objtype, torque.objname = mujoco.mjtObj.mjOBJ_SITE, "wrist_ft"

    # table: top face is z = 0 (the robot base stands on it)
    _add_box(
        spec.worldbody,
        "table",
        (0.6, 0.6, 0.025),
        (0.3, 0.0, -0.025),
        _WORLD_BITS,
        friction,
        (0.6, 0.6, 0.6, 1),
    )
    # hole base: four boxes around a square hole; the body frame is the hole's entrance centre
    base = spec.worldbody.add_body()
    base.name = "hole_base"
    base.mocap = True
    base.pos = np.asarray(hole["position_m"], float)
    h, w, d = hole["size_m"] / 2, _HOLE_WALL_M, hole["depth_m"]  # half side, wall, depth
    walls = {
        "hole_wall_px": ((w / 2, h + w, d / 2), (h + w / 2, 0.0, -d / 2)),
        "hole_wall_nx": ((w / 2, h + w, d / 2), (-h - w / 2, 0.0, -d / 2)),
        "hole_wall_py": ((h, w / 2, d / 2), (0.0, h + w / 2, -d / 2)),
        "hole_wall_ny": ((h, w / 2, d / 2), (0.0, -h - w / 2, -d / 2)),
    }
    for name, (half, pos) in walls.items():
        _add_box(base, name, half, pos, _WORLD_BITS, friction, (0.3, 0.4, 0.8, 1))
    hole_site = base.add_site()
    hole_site.name = "hole"
    return spec


# ---------------------------------------------------------------------- builder
def build_panda(
    *,
    peg_size_mm: float | None = 29.0,
    hole_size_mm: float = 30.0,
    peg_length_mm: float = 80.0,
    peg_mass_kg: float = 0.1,
    hole_depth_mm: float = 40.0,
    hole_xy_m: Sequence[float] = (0.5, 0.0),
    insert_depth_mm: float = 30.0,
    timestep: float = DEFAULT_TIMESTEP_S,
    solref: Sequence[float] = DEFAULT_SOLREF,
    solimp: Sequence[float] = DEFAULT_SOLIMP,
    friction: float = DEFAULT_FRICTION,
    cone: str = "elliptic",
    integrator: str = "implicitfast",
    impratio: float = 1.0,
    noslip_iterations: int = 0,
    plant_friction: bool = False,
    frictionloss_nm: Mapping[str, float] | None = None,
    damping_nms: Mapping[str, float] | None = None,
) -> Scene:
    """Build the Panda peg-in-hole scene.

    Args:
        peg_size_mm: side of the square peg [mm] (25, 29, 29.5 give 5, 1, 0.5 mm clearance in
            the 30 mm hole); ``None`` for the bare hand (fingers closed, no peg).
        hole_size_mm: side of the square hole [mm].
        peg_length_mm: peg length [mm]; its top is held 90 mm below the hand frame, between
            the finger pads, so with 80 mm it sticks out 57 mm below the fingers.
        peg_mass_kg: peg mass [kg] (solid box inertia).
        hole_depth_mm: depth of the blind hole [mm]; its bottom is the table (z = 0).
        hole_xy_m: (x, y) [m] of the hole centre in the robot base frame.
        insert_depth_mm: depth [mm] of the peg tip below the entrance at which the peg counts
            as inserted (``params["insert_depth_mm"]``).
        timestep: physics time step [s].
        solref: contact (time constant [s], damping ratio), time constant >= 2 * timestep.
        solimp: contact impedance (d0, dwidth, width [m], midpoint, power).
        friction: sliding friction coefficient of every contact [-].
        cone: friction cone, one of :data:`CONES`.
        integrator: MuJoCo integrator, one of :data:`INTEGRATORS`.
        impratio: ratio of frictional to normal constraint impedance [-].
        noslip_iterations: MuJoCo noslip solver iterations (0 = off).
        plant_friction: add joint friction and damping to the MuJoCo plant only.
        frictionloss_nm: per-joint dry friction [N·m] used when ``plant_friction`` (defaults:
            1.5 on joints 1-4, 0.5 on joints 5-7).
        damping_nms: per-joint viscous damping [N·m·s/rad] used when ``plant_friction``
            (defaults: 0.5 on joints 1-4, 0.1 on joints 5-7).

    Returns:
        The scene: ``robot`` (7 DoF, peg included), ``mj_model``, frames / sites for the roles
        ``hand``, ``tcp``, ``peg_tip``, ``wrist_ft`` (plus the site ``hole``), no free objects
        (the hole base is the mocap body ``params["hole_body"]``) and every chosen parameter
        in ``params``, including
        ``q_above_hole_rad``: joint angles [rad] with the peg tip 50 mm above the hole
        entrance, peg aligned with the hole (hand down).

    Raises:
        InvalidInput: a non-positive size, a peg that does not fit the hole or the gripper,
            an unknown ``cone`` / ``integrator``, a ``solref`` time constant below
            ``2 * timestep``.
        InvalidJoint: a per-joint dict with a name that is not a Panda arm joint.
    """
    hole_m = _positive("hole_size_mm", hole_size_mm) / 1000.0
    depth_m = _positive("hole_depth_mm", hole_depth_mm) / 1000.0
    timestep = _positive("timestep", timestep)
    cone_value = _choice("cone", cone, CONES)
    integrator_value = _choice("integrator", integrator, INTEGRATORS)
    solref = tuple(float(x) for x in solref)
    solimp = tuple(float(x) for x in solimp)
    if len(solref) != 2 or solref[0] < 2 * timestep or solref[1] <= 0:
        raise InvalidInput(
            f"solref {solref} must be (time constant >= 2 * timestep = {2 * timestep} s, "
            "damping ratio > 0); MuJoCo would silently clamp a smaller time constant"
        )
    if len(solimp) != 5 or not (0 < solimp[0] < 1 and 0 < solimp[1] < 1 and solimp[2] > 0):
        raise InvalidInput(f"solimp {solimp} must be (d0, dwidth in (0, 1), width > 0 [m], ...)")
    friction = _positive("friction", friction)
    hole_xy = np.asarray(hole_xy_m, float)
    if hole_xy.shape != (2,) or not np.all(np.isfinite(hole_xy)):
        raise InvalidInput(f"hole_xy_m must be two finite numbers [m], got {hole_xy_m!r}")
    insert_m = _positive("insert_depth_mm", insert_depth_mm) / 1000.0
    if insert_m > depth_m:
        raise InvalidInput(
            f"insert_depth_mm {insert_depth_mm} is deeper than the hole ({hole_depth_mm} mm)"
        )
    if not isinstance(plant_friction, bool):
        raise InvalidInput(f"plant_friction must be True or False, got {plant_friction!r}")
    if not plant_friction and (frictionloss_nm or damping_nms):
        raise InvalidInput(
            "frictionloss_nm / damping_nms are only used with plant_friction=True "
            f"(got plant_friction={plant_friction})"
        )
    if isinstance(noslip_iterations, bool) or not isinstance(noslip_iterations, numbers.Integral):
        raise InvalidInput(f"noslip_iterations must be an int >= 0, got {noslip_iterations!r}")
    if noslip_iterations < 0:
        raise InvalidInput(f"noslip_iterations must be >= 0, got {noslip_iterations}")
    frictionloss = _per_joint("frictionloss_nm", frictionloss_nm, DEFAULT_FRICTIONLOSS_NM)
    damping = _per_joint("damping_nms", damping_nms, DEFAULT_DAMPING_NMS)

    peg: dict[str, Any] | None = None
    finger_opening_m = 0.0
    peg_mm, length_mm = float("nan"), float("nan")
    if peg_size_mm is not None:
        peg_mm, length_mm = float(peg_size_mm), float(peg_length_mm)
        side_m = _positive("peg_size_mm", peg_size_mm) / 1000.0
        if side_m >= hole_m:
            raise InvalidInput(
                f"peg_size_mm {peg_size_mm} does not fit the hole: it must be smaller than "
                f"hole_size_mm {hole_size_mm} (e.g. 25, 29 or 29.5 for a 30 mm hole)"
            )
        if side_m / 2 > _FINGER_MAX_OPENING_M:
            raise InvalidInput(
                f"peg_size_mm {peg_size_mm} is wider than the gripper opens "
                f"({2000 * _FINGER_MAX_OPENING_M:.0f} mm)"
            )
        length_m = _positive("peg_length_mm", peg_length_mm) / 1000.0
        mass_kg = _positive("peg_mass_kg", peg_mass_kg)
        finger_opening_m = side_m / 2
        peg = {
            "size_m": np.array([side_m, side_m, length_m]),
            "mass_kg": mass_kg,
            "top_z_m": _PEG_TOP_IN_HAND_M,
            "centre_z_m": _PEG_TOP_IN_HAND_M + length_m / 2,
            "tip_z_m": _PEG_TOP_IN_HAND_M + length_m,
        }

    urdf = panda_urdf_path()
    hole_position = np.array([hole_xy[0], hole_xy[1], depth_m])
    hole = {"size_m": hole_m, "depth_m": depth_m, "position_m": hole_position}
    robot = RobotModel(_build_pin_model(urdf, finger_opening_m, peg), name="panda")

    spec = _build_mj_spec(
        urdf,
        finger_opening_m=finger_opening_m,
        peg=peg,
        hole=hole,
        friction=friction,
        frictionloss_nm=frictionloss if plant_friction else None,
        damping_nms=damping if plant_friction else None,
    )
    spec.option.timestep = timestep
    spec.option.cone = cone_value
    spec.option.integrator = integrator_value
    spec.option.impratio = _positive("impratio", impratio)
    spec.option.noslip_iterations = int(noslip_iterations)
    for geom in spec.geoms:
        geom.solref = np.array(solref)
        geom.solimp = np.array(solimp)
        geom.margin = 0.0
        geom.gap = 0.0
    mj_model = spec.compile()
    default_contact = (timestep, solref, solimp, cone) == (
        DEFAULT_TIMESTEP_S,
        DEFAULT_SOLREF,
        DEFAULT_SOLIMP,
        "elliptic",
    )

    frames = {"hand": "panda_hand", "tcp": "panda_hand_tcp"}
    sites = {"hand": "hand", "tcp": "tcp", "hole": "hole"}
    if peg is not None:
        frames |= {"peg": "peg", "wrist_ft": "wrist_ft", "peg_tip": "peg_tip"}
        sites |= {"wrist_ft": "wrist_ft", "peg_tip": "peg_tip"}

    params: dict[str, Any] = {
        "peg_size_mm": None if peg is None else peg_mm,
        "hole_size_mm": float(hole_size_mm),
        "clearance_mm": None if peg is None else float(hole_size_mm) - peg_mm,
        "peg_length_mm": None if peg is None else length_mm,
        "peg_mass_kg": None if peg is None else peg["mass_kg"],
        "peg_top_in_hand_m": None if peg is None else _PEG_TOP_IN_HAND_M,
        "peg_tip_in_hand_m": None if peg is None else peg["tip_z_m"],
        "finger_opening_m": finger_opening_m,
        "hole_position_m": hole_position.tolist(),
        "hole_depth_mm": float(hole_depth_mm),
        "hole_wall_mm": 1000.0 * _HOLE_WALL_M,
        "insert_depth_mm": float(insert_depth_mm),
        "table_top_z_m": 0.0,
        "hand_rotation_for_insertion": HAND_DOWN_ROTATION.tolist(),
        "q_ready_rad": Q_READY_RAD.tolist(),
        "timestep_s": timestep,
        "integrator": integrator,
        "cone": cone,
        "impratio": float(impratio),
        "noslip_iterations": int(noslip_iterations),
        "solref_timeconst_s_dampratio": list(solref),
        "solimp": list(solimp),
        "contact_margin_m": 0.0,
        "contact_friction": friction,
        # measured with the default contact settings only; otherwise call measure_penetration
        "penetration_20N_mm": PENETRATION_20N_MM if default_contact else None,
        "effort_limit_nm": dict(EFFORT_LIMITS_NM),
        "plant_friction": plant_friction,
        "plant_frictionloss_nm": frictionloss
        if plant_friction
        else dict.fromkeys(JOINT_NAMES, 0.0),
        "plant_damping_nms": damping if plant_friction else dict.fromkeys(JOINT_NAMES, 0.0),
        "armature_kgm2": 0.0,
        "hole_body": "hole_base",  # mocap body: move the hole with data.mocap_pos / mocap_quat
        "ft_sensor_site": "wrist_ft" if peg is not None else None,
        "ft_force_sensor": "wrist_force" if peg is not None else None,
        "ft_torque_sensor": "wrist_torque" if peg is not None else None,
    }
    scene = Scene(
        name="panda",
        robot=robot,
        mj_model=mj_model,
        joint_names=list(JOINT_NAMES),
        frames=frames,
        sites=sites,
        objects={},  # the hole base is static (mocap), not a free object
        params=params,
    )
    if peg is not None:  # a start posture: peg tip 50 mm above the entrance, aligned
        q_above = solve_peg_tip_ik(scene, hole_position + np.array([0.0, 0.0, 0.05]))
        params["q_above_hole_rad"] = q_above.tolist()
    else:
        params["q_above_hole_rad"] = None
    return scene


# ---------------------------------------------------------------------- helpers
def solve_peg_tip_ik(
    scene: Scene,
    position_m: np.ndarray,
    *,
    rotation: np.ndarray = HAND_DOWN_ROTATION,
    q_init: np.ndarray | None = None,
    frame: str = "peg_tip",
    tolerance_m: float = 1e-9,
    max_iterations: int = 200,
    damping: float = 1e-6,
) -> np.ndarray:
    """Joint angles [rad] that put ``frame`` at ``position_m`` with ``rotation`` (world frame).

    Damped least squares on the 6-D pose error (``pin.log6``), joints clipped to their limits.

    Raises:
        InvalidInput: no solution within ``max_iterations`` (e.g. out of reach).
    """
    robot = scene.robot
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(frame)
    target = pin.SE3(np.asarray(rotation, float), np.asarray(position_m, float))
    q = np.array(Q_READY_RAD if q_init is None else q_init, float)
    for _ in range(max_iterations):
        pin.framesForwardKinematics(model, data, q)
        error = pin.log6(data.oMf[fid].actInv(target)).vector
        if np.linalg.norm(error) < tolerance_m:
            return q
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL)
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), error)
        q = np.clip(q + step, robot.position_lower, robot.position_upper)
    raise InvalidInput(
        f"no IK solution for {frame!r} at {np.asarray(position_m).tolist()} m "
        f"(pose error {np.linalg.norm(error):.2e} after {max_iterations} iterations)"
    )


def measure_penetration(scene: Scene, *, load_n: float = 20.0, duration_s: float = 1.0) -> dict:
    """Press the peg flat onto the top of the hole base and measure the penetration.

    The robot is held by Pinocchio gravity compensation plus joint damping (2 N·m·s/rad); the
    peg tip is placed on the top face of the +x wall, 1 mm above it, and a downward force
    ``load_n`` [N] is applied at the peg's centre of mass (``xfrc_applied``).

    Returns:
        ``{"penetration_mm": max over the last 20 % of the run of -min(contact.dist),
        "normal_force_n": total normal contact force at the end}``.
    """
    if "peg_tip" not in scene.sites:
        raise InvalidInput("measure_penetration needs a peg (build_panda(peg_size_mm=...))")
    m = scene.mj_model
    data = scene.make_data()
    hole = np.asarray(scene.params["hole_position_m"])
    wall_centre = (scene.params["hole_size_mm"] + scene.params["hole_wall_mm"]) / 2000.0
    q0 = solve_peg_tip_ik(scene, hole + np.array([wall_centre, 0.0, 0.001]))
    data.qpos[:] = q0
    peg_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "peg")
    peg_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "peg")
    model, pdata = scene.robot.model, scene.robot.model.createData()
    steps = int(round(duration_s / m.opt.timestep))
    worst, force = 0.0, np.zeros(6)
    for k in range(steps):
        gravity = pin.computeGeneralizedGravity(model, pdata, data.qpos)
        data.qfrc_applied[:] = gravity - 2.0 * data.qvel
        data.xfrc_applied[peg_body, 2] = -load_n
        mujoco.mj_step(m, data)
        if k >= 0.8 * steps:
            dists = [c.dist for c in data.contact[: data.ncon] if peg_geom in (c.geom1, c.geom2)]
            if dists:
                worst = max(worst, -min(dists))
    normal = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if peg_geom in (c.geom1, c.geom2):
            mujoco.mj_contactForce(m, data, i, force)
            normal += force[0]
    return {"penetration_mm": 1000.0 * worst, "normal_force_n": normal}
