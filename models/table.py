"""A table on casters: a planar body with viscous plus Coulomb-like floor friction.

The table is attached to the world by three joints, in this order: a slide along world x
(``table_x``), a slide along world y (``table_y``) and a hinge about the vertical axis through
its centre of mass (``table_yaw``). It cannot tip or leave the floor, so no floor contact is
simulated. Each slide has MuJoCo ``damping`` :math:`c` [N·s/m] and ``frictionloss``
:math:`b` [N], so pushing it along a world axis with a force :math:`F` gives

.. math::  m \\dot v = F - c\\, v - b\\, \\mathrm{sign}(v),

hence a steady velocity :math:`(F - b)/c` for :math:`F > b` and no motion for :math:`F < b`.
The hinge has a rotational damping [N·m·s/rad] and offset [N·m]; by default they are the
values of four casters at the corners of the top, each taking a quarter of :math:`c` and
:math:`b`: :math:`c_\\psi = c\\, r^2`, :math:`b_\\psi = b\\, r` with :math:`r` the half
diagonal of the top.

Note: MuJoCo's ``frictionloss`` acts per joint, so for a motion along a diagonal the offset
force is :math:`b` on each of x and y (magnitude up to :math:`\\sqrt 2\\, b`); along a world
axis it is exactly :math:`b`. MuJoCo enforces it as a soft constraint (``solreffriction``), so
a force below :math:`b` leaves only a creep velocity (about 3e-5 m/s at 0.9 b).

Two handles (horizontal capsules along y) stick out of the table's near edge (the ``-x`` side
in the table frame) at a given height; their sites ``table_handle_left`` (``+y``) and
``table_handle_right`` (``-y``) sit at the capsule centres. Handles and top collide with
geoms of collision group 2 (``contype``/``conaffinity`` bit 2, e.g. the humanoid's hands);
nothing of the table collides with the floor or the robot's feet (bit 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from wbc.errors import InvalidInput

__all__ = ["add_table", "TABLE_BODY", "TABLE_JOINTS", "HANDLE_SITES", "TABLE_COLLISION_BIT"]

#: name of the table's body in the MuJoCo model
TABLE_BODY = "table"
#: the table's joints, in order: slide x [m], slide y [m], hinge z [rad]
TABLE_JOINTS = ("table_x", "table_y", "table_yaw")
#: handle sites (left = +y side of the table, right = -y side)
HANDLE_SITES = ("table_handle_left", "table_handle_right")
#: contype / conaffinity bit of the table's colliding geoms (handles and top)
TABLE_COLLISION_BIT = 2


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidInput(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _non_negative(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise InvalidInput(f"{name} must be a finite number >= 0, got {value!r}")
    return value


def add_table(
    spec: mujoco.MjSpec,
    *,
    mass_kg: float,
    position: Sequence[float] = (0.8, 0.0),
    viscous_Ns_per_m: float = 30.0,
    offset_N: float = 10.0,
    yaw_viscous_Nms_per_rad: float | None = None,
    yaw_offset_Nm: float | None = None,
    top_half_size_m: Sequence[float] = (0.3, 0.4),
    top_height_m: float = 0.75,
    handle_height_m: float | None = None,
    handle_half_separation_m: float = 0.2,
    handle_reach_m: float = 0.08,
    handle_radius_m: float = 0.015,
) -> dict[str, Any]:
    """Add the table on casters to ``spec`` (in place) and return its true parameters.

    Args:
        spec: the MuJoCo spec to add the table to (its world body gets a child ``table``).
        mass_kg: total mass of the table [kg], > 0.
        position: (x, y) of the table's centre (and centre of mass) on the floor [m].
        viscous_Ns_per_m: viscous coefficient c of each slide [N·s/m], > 0.
        offset_N: Coulomb-like offset b of each slide [N], >= 0.
        yaw_viscous_Nms_per_rad: rotational damping of the hinge [N·m·s/rad]; default
            :math:`c r^2` (r: half diagonal of the top).
        yaw_offset_Nm: rotational offset of the hinge [N·m]; default :math:`b r`.
        top_half_size_m: half length (x) and half width (y) of the top [m].
        top_height_m: height of the top's upper face above the floor [m].
        handle_height_m: height of the handle axes above the floor [m]; default: the top's
            height.
        handle_half_separation_m: y of the handle centres in the table frame [m] (+/-).
        handle_reach_m: how far the handle axes stand out of the near edge (-x) [m].
        handle_radius_m: radius of the handle capsules [m].

    Returns:
        The table's true parameters with units in the keys (``table_mass_kg``,
        ``table_viscous_Ns_per_m``, ``table_offset_N``, ``table_yaw_viscous_Nms_per_rad``,
        ``table_yaw_offset_Nm``, ``table_handle_positions_m`` (handle centres in the table
        frame, rows left, right), ...). No controller should read them: they are for tests
        and reports.

    Raises:
        InvalidInput: a mass, coefficient or size that is not positive (or negative offset),
            or a position that is not two finite numbers. Nothing is added then.
    """
    mass = _positive("table mass_kg", mass_kg)
    c = _positive("viscous_Ns_per_m", viscous_Ns_per_m)
    b = _non_negative("offset_N", offset_N)
    xy = np.asarray(position, dtype=float)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise InvalidInput(
            f"table position must be two finite numbers (x, y) [m], got {position!r}"
        )
    half = np.asarray(top_half_size_m, dtype=float)
    if half.shape != (2,) or not np.all(np.isfinite(half)) or np.any(half <= 0):
        raise InvalidInput(f"top_half_size_m must be two numbers > 0 [m], got {top_half_size_m!r}")
    top_z = _positive("top_height_m", top_height_m)
    handle_z = top_z if handle_height_m is None else _positive("handle_height_m", handle_height_m)
    sep = _positive("handle_half_separation_m", handle_half_separation_m)
    reach = _non_negative("handle_reach_m", handle_reach_m)
    radius = _positive("handle_radius_m", handle_radius_m)
    if sep >= half[1]:
        raise InvalidInput(
            f"handle_half_separation_m={sep} must be less than the top's half width {half[1]} [m]"
        )
    r = float(np.hypot(*half))
    c_yaw = c * r**2 if yaw_viscous_Nms_per_rad is None else yaw_viscous_Nms_per_rad
    b_yaw = b * r if yaw_offset_Nm is None else yaw_offset_Nm
    c_yaw = _positive("yaw_viscous_Nms_per_rad", c_yaw)
    b_yaw = _non_negative("yaw_offset_Nm", b_yaw)

    thickness = 0.03  # [m] of the top
    com_z = top_z - thickness / 2
    body = spec.worldbody.add_body(name=TABLE_BODY, pos=[xy[0], xy[1], 0.0])
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [0.0, 0.0, com_z]
    # a solid box of the top's footprint and the table's height, for the inertia
    lx, ly, lz = 2 * half[0], 2 * half[1], top_z
    body.inertia = mass / 12.0 * np.array([ly**2 + lz**2, lx**2 + lz**2, lx**2 + ly**2])
    # a near-hard friction constraint: creep below the offset < 1e-4 m/s
    stiction = {"solref_friction": [0.02, 1.0], "solimp_friction": [0.99, 0.999, 0.001, 0.5, 2]}
    for name, axis in zip(TABLE_JOINTS[:2], ([1, 0, 0], [0, 1, 0]), strict=True):
        body.add_joint(
            name=name,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=axis,
            damping=c,
            frictionloss=b,
            **stiction,
        )
    body.add_joint(
        name=TABLE_JOINTS[2],
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 0, 1],
        damping=c_yaw,
        frictionloss=b_yaw,
        **stiction,
    )

    collide = {"contype": TABLE_COLLISION_BIT, "conaffinity": TABLE_COLLISION_BIT}
    visual = {"contype": 0, "conaffinity": 0, "group": 1}
    wood = [0.6, 0.45, 0.3, 1.0]
    body.add_geom(
        name="table_top",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half[0], half[1], thickness / 2],
        pos=[0.0, 0.0, com_z],
        rgba=wood,
        **collide,
    )
    caster_r = 0.03
    leg_len = com_z - 2 * caster_r
    for sx in (-1, 1):
        for sy in (-1, 1):
            corner = [sx * (half[0] - 0.03), sy * (half[1] - 0.03)]
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[0.015, leg_len / 2, 0],
                pos=[*corner, 2 * caster_r + leg_len / 2],
                rgba=wood,
                **visual,
            )
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[caster_r, 0, 0],
                pos=[*corner, caster_r],
                rgba=[0.1, 0.1, 0.1, 1.0],
                **visual,
            )
    handles = np.array([[-half[0] - reach, sy * sep, handle_z] for sy in (1, -1)])
    for site, p in zip(HANDLE_SITES, handles, strict=True):
        body.add_geom(
            name=site.replace("table_handle", "table_handle_geom"),
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[radius, 0.05, 0],
            pos=p,
            quat=[np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0],  # capsule axis along y
            rgba=[0.8, 0.8, 0.8, 1.0],
            **collide,
        )
        body.add_site(name=site, pos=p, size=[0.01, 0, 0])
        # a post from the top down/up to the handle (visual)
        post_len = abs(handle_z - com_z) + 1e-3
        body.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[reach / 2, 0.01, post_len / 2],
            pos=[-half[0] - reach / 2, p[1], (handle_z + com_z) / 2],
            rgba=[0.8, 0.8, 0.8, 1.0],
            **visual,
        )
    return {
        "table_body": TABLE_BODY,
        "table_joints": list(TABLE_JOINTS),
        "table_mass_kg": mass,
        "table_viscous_Ns_per_m": c,
        "table_offset_N": b,
        "table_yaw_viscous_Nms_per_rad": c_yaw,
        "table_yaw_offset_Nm": b_yaw,
        "table_position_m": xy.tolist(),
        "table_top_half_size_m": half.tolist(),
        "table_top_height_m": top_z,
        "table_handle_positions_m": handles.tolist(),
        "table_handle_radius_m": radius,
    }
