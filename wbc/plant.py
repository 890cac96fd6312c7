"""The MuJoCo plant bridge: Pinocchio-ordered state in, joint torques out.

:class:`MujocoPlant` runs the MuJoCo model of a :class:`~wbc.models.scene.Scene` at a fixed
control period (an integer number of physics steps) and speaks the controller's language:

* joints are matched **by name** between ``scene.robot.joint_names`` (Pinocchio) and
  ``scene.joint_names`` (MuJoCo), checked once at construction;
* a floating base is converted between conventions. MuJoCo free joint:
  ``qpos = [x y z qw qx qy qz]``, ``qvel = [v_world (3), ω_local (3)]``. Pinocchio free flyer:
  ``q = [x y z qx qy qz qw]``, ``v = [v_local (3), ω_local (3)]`` with
  :math:`v_{local} = R^T v_{world}` (velocity of the base origin, base axes);
* torques go to the actuator acting on each joint (``ctrl = τ / gear``; MuJoCo clamps them to
  ``ctrlrange``);
* the measured state can be noisy (Gaussian, seeded) and delayed (whole control periods).

Sensor readings are every named MuJoCo sensor (``sensordata`` slices), plus the derived
sensors a scene declares in ``scene.params["derived_sensors"]`` as
``name -> (source, offset, scale, lower, upper)``, read as
``clip(offset + scale * source, lower, upper)``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import pinocchio as pin

from .errors import InvalidInput, InvalidShape, StructureError

if TYPE_CHECKING:  # pragma: no cover
    from wbc.models.scene import Scene

__all__ = ["PlantState", "MujocoPlant"]

_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_HINGE_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass
class PlantState:
    """One measurement of the plant.

    Attributes:
        t: simulation time of the measurement [s].
        q: configuration (robot.nq,), Pinocchio convention and joint order.
        v: velocity (robot.nv,), Pinocchio convention and joint order.
        sensors: sensor name -> reading (copies), in the sensor's units.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    sensors: dict[str, np.ndarray] = field(default_factory=dict)


def _names(model: mujoco.MjModel, objtype: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, objtype, i) or "" for i in range(count)]


class MujocoPlant:
    """A MuJoCo scene stepped at a fixed control period, with Pinocchio-ordered I/O.

    Args:
        scene: the scene (robot model, MuJoCo model, joint names, object roles).
        control_period: [s], an integer multiple of ``scene.mj_model.opt.timestep``.
        noise_q: standard deviation of the configuration noise [rad or m], applied in the
            tangent space (``pin.integrate``) so a base quaternion stays unit.
        noise_v: standard deviation of the velocity noise [rad/s or m/s].
        delay_steps: measurement delay [control periods].
        seed: seed of the noise generator.

    Raises:
        InvalidInput: bad period, noise or delay.
        StructureError: the robot's joints, base or actuators are not found in the MuJoCo
            model (the message lists the names that exist).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        control_period: float = 0.001,
        noise_q: float = 0.0,
        noise_v: float = 0.0,
        delay_steps: int = 0,
        seed: int = 0,
    ):
        self.scene = scene
        self.model: mujoco.MjModel = scene.mj_model
        self.data: mujoco.MjData = mujoco.MjData(self.model)
        self.robot = scene.robot
        timestep = float(self.model.opt.timestep)
        ratio = float(control_period) / timestep if np.isfinite(control_period) else math.nan
        n_sub = round(ratio) if np.isfinite(ratio) else 0
        if n_sub < 1 or abs(ratio - n_sub) > 1e-6:
            raise InvalidInput(
                f"control_period {control_period!r} s is not a positive integer multiple of the "
                f"physics timestep {timestep!r} s (ratio {ratio:.6g}); choose k * {timestep!r} s"
            )
        self.n_substeps = int(n_sub)
        self.control_period = self.n_substeps * timestep
        for name, value in [("noise_q", noise_q), ("noise_v", noise_v)]:
            if not (np.isfinite(value) and value >= 0.0):
                raise InvalidInput(
                    f"{name} must be a finite standard deviation >= 0, got {value!r}"
                )
        if isinstance(delay_steps, bool) or int(delay_steps) != delay_steps or delay_steps < 0:
            raise InvalidInput(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
        self.noise_q = float(noise_q)
        self.noise_v = float(noise_v)
        self.delay_steps = int(delay_steps)
        self._rng = np.random.default_rng(seed)

        self._map_joints()
        self._map_actuators()
        self._map_sensors()
        self._objects = {
            role: self._object_joint(role, body) for role, body in scene.objects.items()
        }
        self._buffer: deque[PlantState] = deque(maxlen=self.delay_steps + 1)
        self.reset()

    # ------------------------------------------------------------------ structure checks
    def _map_joints(self) -> None:
        m, robot = self.model, self.robot
        mj_joints = _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
        if list(self.scene.joint_names) != list(robot.joint_names):
            raise StructureError(
                f"scene.joint_names {list(self.scene.joint_names)} differ from the robot's "
                f"joint names {robot.joint_names} (they must be the same names, same order)"
            )
        missing = [n for n in robot.joint_names if n not in mj_joints]
        if missing:
            raise StructureError(
                f"robot joints {missing} are not in the MuJoCo model; its joints: {mj_joints}"
            )
        ids = np.array([mj_joints.index(n) for n in robot.joint_names], dtype=int)
        bad = [robot.joint_names[k] for k, j in enumerate(ids) if m.jnt_type[j] not in _HINGE_SLIDE]
        if bad:
            raise StructureError(f"MuJoCo joints {bad} are not hinge or slide joints")
        self._joint_ids = ids
        self._mj_qadr = m.jnt_qposadr[ids].copy()
        self._mj_dadr = m.jnt_dofadr[ids].copy()
        self._pin_q = robot.actuated_q.copy()
        self._pin_v = robot.actuated_v.copy()
        self._base_joint = -1
        if robot.floating_base:
            object_bodies = set(self.scene.objects.values())
            free = [
                j
                for j in range(m.njnt)
                if m.jnt_type[j] == _FREE and m.body(m.jnt_bodyid[j]).name not in object_bodies
            ]
            root_name = self.robot.model.names[1]
            named = [j for j in free if mj_joints[j] == root_name]
            if named:
                free = named
            if len(free) != 1:
                raise StructureError(
                    "the robot has a floating base but the MuJoCo model has "
                    f"{len(free)} candidate free joints {[mj_joints[j] for j in free]} (free "
                    "joints of scene.objects bodies excluded); name the base joint "
                    f"{root_name!r}"
                )
            self._base_joint = free[0]
            self._base_qadr = int(m.jnt_qposadr[free[0]])
            self._base_dadr = int(m.jnt_dofadr[free[0]])

    def _map_actuators(self) -> None:
        m = self.model
        act_ids = np.full(self.robot.na, -1, dtype=int)
        for a in range(m.nu):
            if m.actuator_trntype[a] != int(mujoco.mjtTrn.mjTRN_JOINT):
                continue
            hits = np.flatnonzero(self._joint_ids == m.actuator_trnid[a, 0])
            if hits.size:
                act_ids[hits[0]] = a
        missing = [n for n, a in zip(self.robot.joint_names, act_ids, strict=True) if a < 0]
        if missing:
            names = _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
            raise StructureError(
                f"no joint actuator for robot joints {missing}; MuJoCo actuators: {names}"
            )
        direct = (
            (m.actuator_dyntype[act_ids] == int(mujoco.mjtDyn.mjDYN_NONE))
            & (m.actuator_gaintype[act_ids] == int(mujoco.mjtGain.mjGAIN_FIXED))
            & (m.actuator_biastype[act_ids] == int(mujoco.mjtBias.mjBIAS_NONE))
            & (m.actuator_gainprm[act_ids, 0] == 1.0)
        )
        if not np.all(direct):
            bad = [self.robot.joint_names[k] for k in np.flatnonzero(~direct)]
            raise StructureError(
                f"actuators of joints {bad} are not torque motors (gain 1, no bias, no dynamics)"
            )
        self._act_ids = act_ids
        self._gear = m.actuator_gear[act_ids, 0].copy()
        limited = m.actuator_ctrllimited[act_ids].astype(bool)
        lo = np.where(limited, m.actuator_ctrlrange[act_ids, 0], -np.inf) * self._gear
        hi = np.where(limited, m.actuator_ctrlrange[act_ids, 1], np.inf) * self._gear
        #: torque limits [N m] (robot.na,), from the actuators' ctrlrange and gear
        self.torque_lower = np.minimum(lo, hi)
        self.torque_upper = np.maximum(lo, hi)

    def _map_sensors(self) -> None:
        m = self.model
        self._sensor_slices: dict[str, slice] = {}
        for s in range(m.nsensor):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, s) or f"sensor{s}"
            adr, dim = int(m.sensor_adr[s]), int(m.sensor_dim[s])
            self._sensor_slices[name] = slice(adr, adr + dim)
        self._derived = {}
        for name, spec in self.scene.params.get("derived_sensors", {}).items():
            source, offset, scale, lower, upper = spec
            if source not in self._sensor_slices:
                raise StructureError(
                    f"derived sensor {name!r} reads {source!r}, which is not a sensor of the "
                    f"MuJoCo model; sensors: {sorted(self._sensor_slices)}"
                )
            self._derived[name] = (self._sensor_slices[source], offset, scale, lower, upper)

    def _object_joint(self, role: str, body_name: str) -> tuple[int, int, int]:
        m = self.model
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if body < 0:
            raise StructureError(f"object {role!r}: body {body_name!r} is not in the MuJoCo model")
        jnt = int(m.body_jntadr[body])
        if m.body_jntnum[body] == 1 and m.jnt_type[jnt] == _FREE:
            return body, int(m.jnt_qposadr[jnt]), int(m.jnt_dofadr[jnt])
        # a jointed object (e.g. a table on planar slide/hinge joints): its pose is read from
        # the body frame; it cannot be placed with set_object_pose (qpos address -1)
        return body, -1, -1

    # ------------------------------------------------------------------ conventions
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def to_pinocchio(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Robot (q, v) in Pinocchio convention from MuJoCo ``qpos`` (nq_mj,), ``qvel`` (nv_mj,)."""
        q = np.empty(self.robot.nq)
        v = np.empty(self.robot.nv)
        q[self._pin_q] = qpos[self._mj_qadr]
        v[self._pin_v] = qvel[self._mj_dadr]
        if self._base_joint >= 0:
            a, d = self._base_qadr, self._base_dadr
            quat_wxyz = qpos[a + 3 : a + 7]
            q[:3] = qpos[a : a + 3]
            q[3:6] = quat_wxyz[1:]
            q[6] = quat_wxyz[0]
            rotation = np.empty(9)
            mujoco.mju_quat2Mat(rotation, quat_wxyz / np.linalg.norm(quat_wxyz))
            v[:3] = rotation.reshape(3, 3).T @ qvel[d : d + 3]
            v[3:6] = qvel[d + 3 : d + 6]
        return q, v

    def to_mujoco(self, q: np.ndarray, v: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write the robot part of Pinocchio (q, v) into MuJoCo ``qpos`` and ``qvel`` (in place)."""
        qpos[self._mj_qadr] = q[self._pin_q]
        qvel[self._mj_dadr] = v[self._pin_v]
        if self._base_joint >= 0:
            a, d = self._base_qadr, self._base_dadr
            quat_xyzw = q[3:7] / np.linalg.norm(q[3:7])
            qpos[a : a + 3] = q[:3]
            qpos[a + 3] = quat_xyzw[3]
            qpos[a + 4 : a + 7] = quat_xyzw[:3]
            rotation = pin.Quaternion(quat_xyzw).toRotationMatrix()
            qvel[d : d + 3] = rotation @ v[:3]
            qvel[d + 3 : d + 6] = v[3:6]

    # ------------------------------------------------------------------ simulation
    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> PlantState:
        """Reset time, objects and robot; return the (noisy) measurement of the new state.

        Objects go to the model's ``home`` keyframe if there is one, else to ``qpos0``.

        Args:
            q: robot configuration (robot.nq,) (default: the keyframe or ``robot.neutral()``).
            v: robot velocity (robot.nv,) (default: zero).
        """
        if q is not None:
            q = np.asarray(q, dtype=float)
            self.robot.check_configuration(q, None if v is None else np.asarray(v, dtype=float))
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape != (self.robot.nv,):
                raise InvalidShape("v", v.shape, (self.robot.nv,))
            if not np.all(np.isfinite(v)):
                raise InvalidInput(f"v has non-finite entries: {v}")
        m, d = self.model, self.data
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(m, d, key)
        else:
            mujoco.mj_resetData(m, d)
            q_default, _ = self.to_pinocchio(d.qpos, d.qvel)
            if q is None:
                q = self.robot.neutral()
                if self._base_joint >= 0:  # keep the base pose written in the model
                    q[:7] = q_default[:7]
        if q is None:
            q, _ = self.to_pinocchio(d.qpos, d.qvel)
        self.to_mujoco(q, np.zeros(self.robot.nv) if v is None else v, d.qpos, d.qvel)
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        self._buffer.clear()
        state = self._measure()
        self._buffer.extend([state] * (self.delay_steps + 1))
        return self.read()

    def true_state(self) -> PlantState:
        """The current state and sensors, without noise or delay."""
        q, v = self.to_pinocchio(self.data.qpos, self.data.qvel)
        return PlantState(self.t, q, v, self._read_sensors())

    def read(self) -> PlantState:
        """The measurement delivered now: taken ``delay_steps`` control periods ago, noisy."""
        return self._buffer[0]

    def apply(self, tau: np.ndarray) -> None:
        """Set the joint torques (robot.na,) [N m], in ``robot.joint_names`` order.

        Held until the next call (zero-order hold). MuJoCo clamps them to the actuator limits
        (:attr:`torque_lower`, :attr:`torque_upper`).

        Raises:
            InvalidShape: ``tau`` is not (robot.na,). Nothing is applied.
            InvalidInput: ``tau`` has NaN or inf entries. Nothing is applied.
        """
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.robot.na,):
            raise InvalidShape("tau", tau.shape, (self.robot.na,))
        if not np.all(np.isfinite(tau)):
            bad = [self.robot.joint_names[k] for k in np.flatnonzero(~np.isfinite(tau))]
            raise InvalidInput(f"tau has non-finite entries for joints {bad}: {tau}; not applied")
        self.data.ctrl[self._act_ids] = tau / self._gear

    def step(self) -> PlantState:
        """Advance one control period (``n_substeps`` physics steps); return :meth:`read`.

        After the physics steps ``mj_forward`` refreshes positions and sensors so that the
        measurement, the sensors and :meth:`object_pose` describe the same instant.
        """
        mujoco.mj_step(self.model, self.data, nstep=self.n_substeps)
        mujoco.mj_forward(self.model, self.data)
        self._buffer.append(self._measure())
        return self.read()

    def _read_sensors(self) -> dict[str, np.ndarray]:
        data = self.data.sensordata
        out = {name: data[s].copy() for name, s in self._sensor_slices.items()}
        for name, (s, offset, scale, lower, upper) in self._derived.items():
            out[name] = np.clip(offset + scale * data[s], lower, upper)
        return out

    def _measure(self) -> PlantState:
        state = self.true_state()
        if self.noise_q > 0.0:
            dq = self._rng.normal(0.0, self.noise_q, self.robot.nv)
            state.q = pin.integrate(self.robot.model, state.q, dq)
        if self.noise_v > 0.0:
            state.v = state.v + self._rng.normal(0.0, self.noise_v, self.robot.nv)
        return state

    # ------------------------------------------------------------------ objects
    def _object(self, role: str) -> tuple[int, int, int]:
        try:
            return self._objects[role]
        except KeyError:
            raise InvalidInput(
                f"unknown object role {role!r}; valid roles: {sorted(self._objects)}"
            ) from None

    def set_object_pose(
        self,
        role: str,
        position: np.ndarray,
        quaternion_wxyz: np.ndarray,
        *,
        linear_velocity: np.ndarray | None = None,
        angular_velocity: np.ndarray | None = None,
    ) -> None:
        """Place a free object; its velocity is set to the given values (default zero).

        Args:
            role: object role in ``scene.objects``.
            position: (3,) [m], world frame.
            quaternion_wxyz: (4,) orientation, normalised here.
            linear_velocity: (3,) [m/s], world frame.
            angular_velocity: (3,) [rad/s], world frame.
        """
        _, qadr, dadr = self._object(role)
        if qadr < 0:
            raise InvalidInput(
                f"object {role!r} is not a free body (it moves on its own joints): set those "
                "joints' qpos through plant.data instead of set_object_pose"
            )
        values = {
            "position": (position, 3),
            "quaternion_wxyz": (quaternion_wxyz, 4),
            "linear_velocity": (np.zeros(3) if linear_velocity is None else linear_velocity, 3),
            "angular_velocity": (np.zeros(3) if angular_velocity is None else angular_velocity, 3),
        }
        arrays = {}
        for name, (value, size) in values.items():
            arr = np.asarray(value, dtype=float)
            if arr.shape != (size,):
                raise InvalidShape(name, arr.shape, (size,))
            if not np.all(np.isfinite(arr)):
                raise InvalidInput(f"{name} has non-finite entries: {arr}")
            arrays[name] = arr
        norm = np.linalg.norm(arrays["quaternion_wxyz"])
        if norm < 1e-9:
            raise InvalidInput(f"quaternion_wxyz {arrays['quaternion_wxyz']} has zero norm")
        quat = arrays["quaternion_wxyz"] / norm
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, quat)
        d = self.data
        d.qpos[qadr : qadr + 3] = arrays["position"]
        d.qpos[qadr + 3 : qadr + 7] = quat
        d.qvel[dadr : dadr + 3] = arrays["linear_velocity"]
        d.qvel[dadr + 3 : dadr + 6] = rotation.reshape(3, 3).T @ arrays["angular_velocity"]
        mujoco.mj_forward(self.model, d)

    def object_pose(self, role: str) -> tuple[np.ndarray, np.ndarray]:
        """True pose of an object: position (3,) [m] and unit quaternion (4,) wxyz, world frame."""
        body, qadr, _ = self._object(role)
        if qadr < 0:
            return self.data.xpos[body].copy(), self.data.xquat[body].copy()
        quat = self.data.qpos[qadr + 3 : qadr + 7].copy()
        return self.data.qpos[qadr : qadr + 3].copy(), quat / np.linalg.norm(quat)

    def object_velocity(self, role: str) -> tuple[np.ndarray, np.ndarray]:
        """True velocity of an object origin: linear (3,) [m/s], angular (3,) [rad/s], world."""
        body, qadr, dadr = self._object(role)
        if qadr < 0:
            vel = np.empty(6)  # [angular; linear] of the body frame origin, world axes
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_XBODY, body, vel, 0)
            return vel[3:].copy(), vel[:3].copy()
        rotation = np.empty(9)
        quat = self.data.qpos[qadr + 3 : qadr + 7]
        mujoco.mju_quat2Mat(rotation, quat / np.linalg.norm(quat))
        linear = self.data.qvel[dadr : dadr + 3].copy()
        return linear, rotation.reshape(3, 3) @ self.data.qvel[dadr + 3 : dadr + 6]

    @property
    def object_roles(self) -> list[str]:
        return sorted(self._objects)

    def site_position(self, role: str) -> np.ndarray:
        """World position (3,) [m] of the MuJoCo site of a role in ``scene.sites``."""
        if role not in self.scene.sites:
            raise InvalidInput(
                f"unknown site role {role!r}; valid roles: {sorted(self.scene.sites)}"
            )
        return self.data.site(self.scene.sites[role]).xpos.copy()
