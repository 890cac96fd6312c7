"""10 Hz insertion policies: fixed-gain PD / PID, variable stiffness, hybrid force-position, reset.

A policy maps an :class:`~wbc.insertion.system.Observation` to a
:class:`~wbc.insertion.system.Command` (target pose, stiffness, integral gain, force axes)
every policy period (100 ms); the 1 kHz controller of
:class:`~wbc.insertion.system.InsertionSystem` tracks it. Every policy knows the hole geometry
(:class:`HoleGeometry`) and the goal: the peg tip at the insertion depth on the hole axis, hand
pointing down.

* :class:`FixedGainPolicy`: target = goal, constant stiffness, K_I = 0 (PD) or > 0 (PID).
* :class:`VariableStiffnessPolicy`: target = goal; per translational axis the stiffness grows
  linearly as the distance to the goal on that axis shrinks, up to ``k_max``; if the force on
  that axis exceeds ``f_lim`` the axis's stiffness (and with it its critical damping) drops to
  zero; it rises again by at most ``dk`` per step (the classic sawtooth).
* :class:`HybridPolicy`: rise above the surface if needed, move over the hole, align laterally
  and in rotation by correcting the set point with the measured pose (10 Hz, removes the
  friction offset the impedance leaves), then descend with the hole axis **force controlled**
  (a small downward force) and the lateral axes impedance controlled; landing on the rim
  sends it back to aligning.
* :class:`ResetPolicy`: rise straight up (along the hole axis, compliant sideways) to a
  minimum height, then a straight line to the home pose.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput

from .system import INTEGRAL_GAIN_MAX, STIFFNESS_MAX, Command, InsertionSystem, Observation

__all__ = [
    "HoleGeometry",
    "Policy",
    "FixedGainPolicy",
    "VariableStiffnessPolicy",
    "HybridPolicy",
    "HybridPhase",
    "ResetPolicy",
    "POLICIES",
    "make_policy",
]

ROTATION_STIFFNESS = 50.0  # [N·m/rad]
PID_INTEGRAL_GAIN = INTEGRAL_GAIN_MAX.copy()  # 10 N/(m·s), 5 N·m/(rad·s)


@dataclass(frozen=True)
class HoleGeometry:
    """Where things are [m], world frame: the hole entrance, its size, the base around it."""

    hole_position: np.ndarray  # entrance centre (3,)
    surface_z: float  # top of the hole base
    hole_half: float  # half side of the hole
    base_half: float  # half side of the base (hole + walls)
    peg_half: float  # half side of the peg
    insert_depth: float  # target depth of the tip below the entrance
    goal: pin.SE3

    @classmethod
    def of(cls, system: InsertionSystem) -> HoleGeometry:
        return cls(
            system.hole_position.copy(),
            system.surface_z,
            system.hole_half_m,
            system.base_half_m,
            system.peg_half_m,
            system.insert_depth_m,
            system.goal.copy(),
        )

    @property
    def gap(self) -> float:
        """Per-side clearance [m]."""
        return self.hole_half - self.peg_half


class Policy:
    """Base: ``reset(obs)`` at the episode start, ``__call__(obs) -> Command`` every 100 ms."""

    name = "policy"

    def __init__(self, geometry: HoleGeometry):
        self.geometry = geometry

    def reset(self, obs: Observation) -> None:
        """Start an episode from ``obs``."""

    def __call__(self, obs: Observation) -> Command:
        raise NotImplementedError

    @property
    def done(self) -> bool:
        """The policy has finished (only the reset policy ever finishes)."""
        return False


def _stiffness(translation: float | np.ndarray, rotation: float = ROTATION_STIFFNESS):
    out = np.empty(6)
    out[:3] = translation
    out[3:] = rotation
    return out


class FixedGainPolicy(Policy):
    """Target = goal with constant gains: PD (``integral=False``) or PID.

    Args:
        stiffness: translational stiffness [N/m] (≤ 1000); rotation 50 N·m/rad.
        integral: add the clipped integral, K_I = 10 N/(m·s) and 5 N·m/(rad·s).
    """

    def __init__(self, geometry: HoleGeometry, *, stiffness: float = 1000.0, integral=False):
        super().__init__(geometry)
        if not 0.0 < stiffness <= STIFFNESS_MAX[0]:
            raise InvalidInput(f"stiffness must be in (0, {STIFFNESS_MAX[0]}] N/m, got {stiffness}")
        self.stiffness = _stiffness(stiffness)
        self.integral_gain = PID_INTEGRAL_GAIN.copy() if integral else np.zeros(6)
        self.name = "pid" if integral else "pd"

    def __call__(self, obs: Observation) -> Command:
        return Command(self.geometry.goal, self.stiffness.copy(), self.integral_gain.copy())


class VariableStiffnessPolicy(Policy):
    """The hand-coded variable-stiffness policy (per translational axis, world axes).

    ``k_i = k_min + (k_max − k_min) clip(1 − |e_i| / ramp_m, 0, 1)``, limited to
    ``k_prev_i + dk``; ``k_i = 0`` while ``|f_i| > f_lim``.

    Args:
        k_min: stiffness far from the goal [N/m].
        k_max: stiffness at the goal [N/m] (≤ 1000).
        ramp_m: distance [m] over which the stiffness grows.
        f_lim: force threshold [N].
        dk: largest stiffness increase per step [N/m].
        integral: add the clipped integral (variable-stiffness PID).
    """

    def __init__(
        self,
        geometry: HoleGeometry,
        *,
        k_min: float = 200.0,
        k_max: float = 1000.0,
        ramp_m: float = 0.05,
        f_lim: float = 5.0,
        dk: float = 100.0,
        integral: bool = False,
    ):
        super().__init__(geometry)
        if not 0.0 <= k_min <= k_max <= STIFFNESS_MAX[0]:
            raise InvalidInput(
                f"need 0 <= k_min <= k_max <= {STIFFNESS_MAX[0]} N/m, got {k_min}, {k_max}"
            )
        for name, value in (("ramp_m", ramp_m), ("f_lim", f_lim), ("dk", dk)):
            if not value > 0:
                raise InvalidInput(f"{name} must be > 0, got {value}")
        self.k_min, self.k_max, self.ramp_m = float(k_min), float(k_max), float(ramp_m)
        self.f_lim, self.dk = float(f_lim), float(dk)
        self.integral_gain = PID_INTEGRAL_GAIN.copy() if integral else np.zeros(6)
        self.name = "vs_pid" if integral else "vs_pd"
        self.k = np.full(3, self.k_min)

    def reset(self, obs: Observation) -> None:
        self.k = np.full(3, self.k_min)

    def __call__(self, obs: Observation) -> Command:
        error = np.abs(self.geometry.goal.translation - obs.position)
        law = self.k_min + (self.k_max - self.k_min) * np.clip(1.0 - error / self.ramp_m, 0, 1)
        k = np.minimum(law, self.k + self.dk)
        k[np.abs(obs.force) > self.f_lim] = 0.0
        self.k = k
        return Command(self.geometry.goal, _stiffness(k), self.integral_gain.copy())


class HybridPhase(enum.Enum):
    RISE = "rise"
    TRANSFER = "transfer"
    ALIGN = "align"
    DESCEND = "descend"


def _toward(start: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    delta = goal - start
    dist = float(np.linalg.norm(delta))
    return goal.copy() if dist <= max_step else start + delta * (max_step / dist)


class HybridPolicy(Policy):
    """Hybrid force-position insertion that also starts from below the base's surface.

    Phases (:class:`HybridPhase`): RISE straight up to ``clear_height_m`` above the surface
    (only if the tip is below ``surface + margin`` and not over the hole), TRANSFER along a
    straight line to the hover point ``hover_height_m`` above the entrance, ALIGN (set-point
    correction ``target += gain (goal − measured)`` on x, y and the rotation until the lateral
    error is below ``align_tol_m`` and the rotation error below ``align_tol_rad``), DESCEND
    (z force controlled: ``push_force_n`` downward until the tip is in the hole, with the
    lateral set-point correction going on, so a peg that lands on the rim slides over the
    hole while pressed and drops in; inside the hole ``insert_force_n`` downward and the
    lateral stiffness at ``inside_stiffness`` so the walls guide the peg).

    Args:
        speed_m_s: transfer and rise speed of the target [m/s].
        correction_gain: set-point correction per step [-] (0..1).
    """

    name = "hybrid"

    def __init__(
        self,
        geometry: HoleGeometry,
        *,
        clear_height_m: float = 0.015,
        hover_height_m: float = 0.003,
        speed_m_s: float = 0.2,
        correction_gain: float = 0.6,
        settled_speed_m_s: float = 0.005,
        align_tol_m: float = 0.001,
        align_tol_rad: float = np.radians(0.5),
        push_force_n: float = 5.0,
        approach_damping: float = 250.0,
        insert_force_n: float = 8.0,
        insert_damping: float = 100.0,
        inside_stiffness: float = 300.0,
        max_align_s: float = 0.6,
    ):
        super().__init__(geometry)
        if not 0.0 < correction_gain <= 1.0:
            raise InvalidInput(f"correction_gain must be in (0, 1], got {correction_gain}")
        self.clear_height_m = float(clear_height_m)
        self.hover_height_m = float(hover_height_m)
        self.step_m = float(speed_m_s) * 0.1
        self.correction_gain = float(correction_gain)
        self.settled_speed_m_s = float(settled_speed_m_s)
        self.max_offset_m = 0.008  # friction (joints + surface) at 1000 N/m: < ~7 mm
        self.max_offset_rad = np.radians(3.0)
        self.align_tol_m = float(align_tol_m)
        self.align_tol_rad = float(align_tol_rad)
        self.push_force_n = float(push_force_n)
        self.insert_force_n = float(insert_force_n)
        self.approach_damping = float(approach_damping)
        self.insert_damping = float(insert_damping)
        self.inside_stiffness = float(inside_stiffness)
        self.max_align_s = float(max_align_s)
        self.phase = HybridPhase.TRANSFER
        self.history: list[HybridPhase] = []

    # geometry helpers
    def _over_hole(self, position: np.ndarray) -> bool:
        lateral = np.abs(position[:2] - self.geometry.hole_position[:2])
        return bool(np.all(lateral <= self.geometry.gap + 0.5e-3))

    def _set_phase(self, phase: HybridPhase, obs: Observation) -> None:
        self.phase = phase
        self.phase_start = obs.t
        self.history.append(phase)

    def reset(self, obs: Observation) -> None:
        g = self.geometry
        self.history = []
        self.target_position = obs.position.copy()
        self.target_rotation = obs.rotation.copy()
        self.at_hover = False
        self.at_above = False
        self.target_above = False
        self.transfer_z = max(obs.position[2], g.surface_z + self.clear_height_m)
        below = obs.position[2] < g.surface_z + 0.003
        if below and self._over_hole(obs.position):
            self.target_position[:2] = g.hole_position[:2]
            self._set_phase(HybridPhase.DESCEND, obs)
        elif below:
            self._set_phase(HybridPhase.RISE, obs)
        else:
            self._set_phase(HybridPhase.TRANSFER, obs)

    def __call__(self, obs: Observation) -> Command:
        g = self.geometry
        hover = np.r_[g.hole_position[:2], g.surface_z + self.hover_height_m]
        stiffness = _stiffness(STIFFNESS_MAX[0])
        if self.phase is HybridPhase.RISE:
            top = np.r_[self.target_position[:2], g.surface_z + self.clear_height_m]
            self.target_position = _toward(self.target_position, top, self.step_m)
            self.target_rotation = g.goal.rotation.copy()
            if obs.position[2] >= g.surface_z + 0.5 * self.clear_height_m:
                self._set_phase(HybridPhase.TRANSFER, obs)
        if self.phase is HybridPhase.TRANSFER:
            # sideways at the clearance height until over the hole, then down to the hover point
            above = np.r_[g.hole_position[:2], max(hover[2], self.transfer_z)]
            if not self.at_above:
                if not self.target_above:
                    self.target_position = _toward(self.target_position, above, self.step_m)
                    self.target_rotation = g.goal.rotation.copy()
                    self.target_above = bool(np.linalg.norm(self.target_position - above) < 1e-9)
                else:
                    self._correct(obs, above, vertical=True)
                    lateral = np.linalg.norm(obs.position[:2] - above[:2])
                    self.at_above = bool(lateral < 0.002)
            elif not self.at_hover:
                self.target_position = _toward(self.target_position, hover, self.step_m)
                self.at_hover = bool(np.linalg.norm(self.target_position - hover) < 1e-9)
            else:  # target at the hover point: remove the friction offset on every axis
                self._correct(obs, hover, vertical=True)
            settled = np.linalg.norm(obs.velocity[:3]) < 2 * self.settled_speed_m_s
            if self.at_hover and (np.linalg.norm(obs.position - hover) < 0.002 or settled):
                self._set_phase(HybridPhase.ALIGN, obs)
        if self.phase is HybridPhase.ALIGN:
            self._correct(obs, hover, vertical=False)
            lateral = np.abs(obs.position[:2] - hover[:2])
            rotation_error = np.linalg.norm(pin.log3(g.goal.rotation @ obs.rotation.T))
            slow = np.linalg.norm(obs.velocity[:3]) < 2 * self.settled_speed_m_s
            aligned = np.all(lateral < self.align_tol_m) and rotation_error < self.align_tol_rad
            if (aligned and slow) or obs.t - self.phase_start > self.max_align_s:
                self._set_phase(HybridPhase.DESCEND, obs)
        if self.phase is HybridPhase.DESCEND:
            depth = g.surface_z - obs.position[2]
            push, damping = self.push_force_n, self.approach_damping
            lateral = np.abs(obs.position[:2] - g.hole_position[:2])
            entering = depth > 0.0005 and bool(np.all(lateral <= g.gap + 0.0002))
            if not entering:  # above or on the rim: align while pressing
                self._correct(obs, hover, vertical=False)
            else:  # entering or inside: compliant sideways, the walls guide the peg
                stiffness[:2] = self.inside_stiffness
                self.target_position[:2] = g.hole_position[:2]
                self.target_rotation = g.goal.rotation.copy()
                push, damping = self.insert_force_n, self.insert_damping
            self.target_position[2] = g.goal.translation[2]
            force_axes = np.array([0, 0, 1, 0, 0, 0], dtype=bool)
            force_target = np.array([0.0, 0.0, -push, 0.0, 0.0, 0.0])
            target = pin.SE3(self.target_rotation, self.target_position.copy())
            return Command(
                target, stiffness, np.zeros(6), force_axes, force_target, np.full(6, damping)
            )
        target = pin.SE3(self.target_rotation, self.target_position.copy())
        return Command(target, stiffness)

    def _correct(self, obs: Observation, point: np.ndarray, *, vertical: bool) -> None:
        """Set-point correction: move the target by ``gain × (desired − measured)``."""
        if np.linalg.norm(obs.velocity[:3]) > self.settled_speed_m_s:
            return  # the arm is still moving: correcting now would wind the set point up
        a = self.correction_gain
        axes = slice(0, 3 if vertical else 2)
        self.target_position[axes] += a * (point[axes] - obs.position[axes])
        offset = self.target_position[:2] - point[:2]
        self.target_position[:2] = point[:2] + np.clip(
            offset, -self.max_offset_m, self.max_offset_m
        )
        rotation_error = pin.log3(self.geometry.goal.rotation @ obs.rotation.T)
        rotation = pin.exp3(a * rotation_error) @ self.target_rotation
        offset_rad = pin.log3(rotation @ self.geometry.goal.rotation.T)
        angle = np.linalg.norm(offset_rad)
        if angle > self.max_offset_rad:
            offset_rad *= self.max_offset_rad / angle
        self.target_rotation = pin.exp3(offset_rad) @ self.geometry.goal.rotation


class ResetPolicy(Policy):
    """Safe reset: straight up to ``min_height_m`` above the surface, then a line to home.

    Rising is along the vertical through the start point (the hole axis when the peg is in
    the hole), with the lateral stiffness at ``inside_stiffness`` while the tip is below the
    surface so the hole walls guide the peg instead of jamming it. ``done`` once the tip is
    within ``tolerance_m`` of home and nearly at rest.

    Args:
        home: home pose of the peg tip (world).
        min_height_m: height above the base's surface [m] reached before moving sideways.
        speed_m_s: target speed [m/s].
    """

    name = "reset"

    def __init__(
        self,
        geometry: HoleGeometry,
        home: pin.SE3,
        *,
        min_height_m: float = 0.02,
        speed_m_s: float = 0.2,
        inside_stiffness: float = 200.0,
        tolerance_m: float = 0.002,
    ):
        super().__init__(geometry)
        if not isinstance(home, pin.SE3):
            raise InvalidInput(f"home must be a pinocchio.SE3, got {home!r}")
        if home.translation[2] < geometry.surface_z + min_height_m - 1e-9:
            raise InvalidInput(
                f"home height {home.translation[2]:.3f} m is below the minimum height "
                f"{geometry.surface_z + min_height_m:.3f} m (surface + min_height_m)"
            )
        self.home = home.copy()
        self.min_z = geometry.surface_z + float(min_height_m)
        self.step_m = float(speed_m_s) * 0.1
        self.max_rotation_step_rad = 0.05
        self.inside_stiffness = float(inside_stiffness)
        self.tolerance_m = float(tolerance_m)
        self.rising = True
        self._done = False

    def reset(self, obs: Observation) -> None:
        self.target_position = obs.position.copy()
        self.target_rotation = obs.rotation.copy()
        self.rising = obs.position[2] < self.min_z - 0.002
        self.at_home = False
        self._done = False

    @property
    def done(self) -> bool:
        return self._done

    def __call__(self, obs: Observation) -> Command:
        stiffness = _stiffness(STIFFNESS_MAX[0])
        surface = self.geometry.surface_z
        if self.rising:
            top = np.r_[self.target_position[:2], self.min_z]
            self.target_position = _toward(self.target_position, top, self.step_m)
            if obs.position[2] < surface:
                stiffness[:2] = self.inside_stiffness
            # out of the hole and clear of the surface (friction may hold the tip a few mm
            # below the target): from here a straight line to home stays above the surface
            target_up = np.linalg.norm(self.target_position - top) < 1e-9
            clear = obs.position[2] > surface + 0.5 * (self.min_z - surface)
            self.rising = not (target_up and clear)
            return Command(pin.SE3(self.target_rotation, self.target_position.copy()), stiffness)
        if not self.at_home:
            self.target_position = _toward(self.target_position, self.home.translation, self.step_m)
            rotation_step = pin.log3(self.target_rotation.T @ self.home.rotation)
            angle = np.linalg.norm(rotation_step)
            if angle > self.max_rotation_step_rad:
                rotation_step *= self.max_rotation_step_rad / angle
            self.target_rotation = self.target_rotation @ pin.exp3(rotation_step)
            self.at_home = bool(
                np.linalg.norm(self.target_position - self.home.translation) < 1e-9 and angle < 1e-9
            )
        elif np.linalg.norm(obs.velocity[:3]) < 0.005:  # settled: remove the friction offset
            offset = self.target_position + 0.6 * (self.home.translation - obs.position)
            self.target_position = self.home.translation + np.clip(
                offset - self.home.translation, -0.008, 0.008
            )
        close = np.linalg.norm(obs.position - self.home.translation) < self.tolerance_m
        self._done = bool(close and np.linalg.norm(obs.velocity[:3]) < 0.01)
        return Command(pin.SE3(self.target_rotation, self.target_position.copy()), stiffness)


#: policy names of the experiments
POLICIES = ("pd", "pid", "vs_pd", "vs_pid", "hybrid")


def make_policy(name: str, geometry: HoleGeometry, **kwargs) -> Policy:
    """A policy by name (one of :data:`POLICIES`); ``kwargs`` go to its constructor."""
    if name == "pd":
        return FixedGainPolicy(geometry, integral=False, **kwargs)
    if name == "pid":
        return FixedGainPolicy(geometry, integral=True, **kwargs)
    if name == "vs_pd":
        return VariableStiffnessPolicy(geometry, integral=False, **kwargs)
    if name == "vs_pid":
        return VariableStiffnessPolicy(geometry, integral=True, **kwargs)
    if name == "hybrid":
        return HybridPolicy(geometry, **kwargs)
    raise InvalidInput(f"unknown policy {name!r}; valid choices: {list(POLICIES)}")
