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
* :class:`HybridPolicy`: rise above the surface if needed, move across (aimed past the hole
  by the friction lag), descend the hole axis without stopping while the lateral and
  rotation set points are corrected from the measured pose (10 Hz; removes the
  joint-friction offset the impedance leaves: a policy-level integral, outside the
  controller's K_I limit), hover just above the entrance only if not aligned within the
  clearance; on a rim landing the hole axis is **force controlled**
  (a small downward force) while the lateral axes keep aligning with a small Lissajous
  search; in the hole, force down and compliant sideways.
* :class:`ResetPolicy`: rise straight up (along the hole axis, compliant sideways) to a
  minimum height, then a straight line to the home pose.
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput

from .system import (
    INTEGRAL_GAIN_MAX,
    STIFFNESS_MAX,
    Approach,
    Command,
    InsertionSystem,
    Observation,
)

__all__ = [
    "HoleGeometry",
    "Policy",
    "FixedGainPolicy",
    "VariableStiffnessPolicy",
    "HybridPolicy",
    "HybridPhase",
    "ResetPolicy",
    "POLICIES",
    "POLICY_PERIOD_S",
    "make_policy",
    "require_finite",
]

ROTATION_STIFFNESS = 50.0  # [N·m/rad]
#: the command period [s] the policies are written for (10 Hz): their speeds become
#: distances per step with it, so a system with another ``policy_period_s`` is refused
POLICY_PERIOD_S = 0.1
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


def require_finite(values: dict[str, float], *, allow_zero: bool = False) -> None:
    """Raise :class:`InvalidInput` naming the first of ``values`` (name -> number) that is not
    finite and > 0 (``allow_zero``: >= 0)."""
    for name, value in values.items():
        if not (np.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
            bound = ">= 0" if allow_zero else "> 0"
            raise InvalidInput(f"{name} must be a finite number {bound}, got {value!r}")


class Policy(ABC):
    """Base: ``reset(obs)`` at the episode start, ``__call__(obs) -> Command`` every 100 ms."""

    name = "policy"
    period_s = POLICY_PERIOD_S  #: the command period [s] the policy is written for

    def __init__(self, geometry: HoleGeometry):
        self.geometry = geometry

    def reset(self, obs: Observation) -> None:  # noqa: B027 - optional hook, no-op by default
        """Start an episode from ``obs`` (policies with state override it)."""

    @abstractmethod
    def __call__(self, obs: Observation) -> Command:
        """The command (target pose, stiffness, force set points) for this 100 ms step."""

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
        require_finite({"ramp_m": ramp_m, "f_lim": f_lim, "dk": dk})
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
    """Phases of :class:`HybridPolicy`."""

    RISE = "rise"  # straight up until the peg clears the base's surface
    TRANSFER = "transfer"  # sideways at the clearance height to above the hole
    DESCEND = "descend"  # down the hole axis, slowing near the surface, aligning on the way
    SEARCH = "search"  # on the rim: press along the axis, align + small lateral search
    INSERT = "insert"  # in the hole: press along the axis, compliant sideways


def _toward(start: np.ndarray, goal: np.ndarray, max_step: float) -> np.ndarray:
    delta = goal - start
    dist = float(np.linalg.norm(delta))
    return goal.copy() if dist <= max_step else start + delta * (max_step / dist)


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)


class HybridPolicy(Policy):
    """Hybrid force-position insertion, also from starts below the base's surface.

    Phases (:class:`HybridPhase`):

    * RISE (start below ``surface + clear_height_m`` and not over the hole): the target goes
      straight up to the clearance height (the target ``rise_overshoot_m`` above that path,
      so the spring pulls harder); sideways motion starts once the tip is above 0.6 of it, or
      above a quarter of it and predicted (one step at its rising speed) to reach it: the
      rise's speed then carries the tip up while it already moves (seed 11, 1 mm below, 20
      episodes: RISE 0.3 -> 0.2 s; waiting for 0.6 of the height it overshot to ~30 mm and
      the descent had 20 mm more to go).
    * TRANSFER: a straight line to the point above the hole at the transfer height (the start
      height, at least the clearance height), at ``transfer_speed_m_s`` braking at
      ``transfer_decel_m_s2``, aimed ``transfer_lead_m`` past the hole along the way of
      travel (that lead is the first lateral set-point offset of DESCEND). Default 0: with the
      joint-friction compensation on the peg no longer stops short (it was 12 mm against the
      friction lag; with the compensation 12 mm overshoots onto the rim). The target runs
      ``transfer_feedforward_s`` times the path velocity ahead of the path: the impedance
      has no velocity feed-forward, so a tip tracking a ramp lags it by ``K⁻¹ D v`` (critical
      damping, ~0.13-0.17 s at 1000 N/m on this arm); without it the tip arrived ~35 mm
      behind and the descent's lateral transient (±2-4 mm at the gate) made the gate hover.
    * DESCEND: down the hole axis with impedance on every axis, no stop above the entrance.
      The target comes down at ``descend_speed_m_s`` and brakes at ``descend_decel_m_s2`` to
      ``contact_speed_m_s`` at ``slow_height_m``; below that it leads the tip by at most
      ``max_lead_m`` (a landing on the rim pushes with at most ``K_z max_lead_m``). Every
      step the lateral set point is corrected, ``offset += descend_gain (axis − predicted)``
      with the tip predicted ``predict_s`` ahead (not while it moves sideways faster than
      ``correction_speed_m_s``): the descent keeps the joints moving, so the friction acts
      the same way and the correction is nearly linear. A one-step-ahead gate at
      ``hold_height_m``: if the tip predicted ``gate_predict_s`` ahead is not within
      ``align_fraction`` of the per-side clearance, the z target stops ``hover_lead_m`` below
      the tip (friction holds it) until aligned or ``max_hold_s``. Once released the hole
      axis is **force controlled** (``landing_force_n`` down, damping
      ``1.5 landing_force_n / landing_speed_m_s``), so whether the peg enters or lands on
      the rim it arrives at about ``landing_speed_m_s`` and cannot push harder than the
      landing force plus the impact (the arm's effective mass along z at the hole is ~9 kg:
      the 10 ms peak is about the landing force + 0.9 N per mm/s). The gate, which looks one
      step ahead, often releases 4-6 mm above the surface; at that speed the landing took
      0.3-0.4 s. So it brakes at 1 kHz (``landing_time_constant_s``): an approach field
      (:class:`~wbc.insertion.system.Approach`) lets the force-controlled axis come down up
      to ``contact_speed_m_s`` faster, the extra fading as ``h / τ`` to zero at
      ``landing_plane_m`` above the surface, so it still reaches the surface at about
      ``landing_speed_m_s`` (landing from 6 mm: 0.4 -> 0.2 s).
      With ``inertia_shaping`` (on by default) all phases command the hole axis
      decoupled, so the z motion does not push the tip sideways.
    * SEARCH (landed on the rim: ``−f_z > contact_force_n``): the hole axis (world z, the
      hole's axis) is force controlled at ``push_force_n`` down; laterally the set-point
      correction continues plus a Lissajous search of amplitude ``search_amplitude_m``.
    * INSERT (tip below the entrance within the clearance): ``insert_force_n`` down the axis,
      lateral stiffness ``inside_stiffness`` so the walls guide the peg (opt-in: the tilt
      force controlled to zero moment, ``free_tilt_phases``).

    Args:
        clear_height_m: tip height above the surface for sideways motion [m]. 8 mm with the
            shaping (12 mm before; 1 mm below, seed 11, 20 episodes: median 1.53 -> 1.48 s; 8
            mm without the shaping: one rim landing at F10 39 N, 6 mm: five over 20 N).
        transfer_speed_m_s: target speed of RISE and TRANSFER [m/s]; transfer_decel_m_s2
            [m/s²]; transfer_lead_m [m]: see TRANSFER.
        descend_speed_m_s, contact_speed_m_s: target descent speed far from / near the surface
            [m/s]; descend_decel_m_s2 [m/s²]; slow_height_m [m]: see DESCEND. Measured (1 mm
            straight, seed 0, 10 episodes; default median 1.56 s, F10 max 12 N): the time
            is the gate's hover at 2.5 mm while the lateral transient of the descent (±2 mm)
            settles, not the z speed; ``slow_height_m`` 6 mm: 1.35 s but F10 max 63 N (the
            tip reaches the rim at speed), with ``max_lead_m`` 5 mm and ``contact_speed_m_s``
            20 mm/s: 1.46 s, 28 N; ``descend_speed_m_s`` 0.15, ``insert_damping`` 50: the same.
        hold_height_m, hover_lead_m [m], max_hold_s [s], align_fraction [-]: the gate above
            the entrance (DESCEND).
        transfer_feedforward_s [s]: velocity feed-forward of the TRANSFER target (see
            TRANSFER); transfer_correction_speed_m_s [m/s]: after a transfer the set-point
            correction waits for the tip to move sideways slower than this (not
            ``correction_speed_m_s``): at 60 mm/s the correction integrated the turning points
            of the arrival swing (offsets of 2.5 mm, the tip then crept 1-2 mm off the axis
            during the gate's hover). Seed 11, the first 20 episodes: 1 mm above median
            1.44 -> 1.36 s, 0.5 mm above 1.83 -> 1.73 s, 1 mm below 1.75 -> 1.75 s, 0.5 mm
            below 2.05 -> 2.00 s; either alone was worse (feed-forward alone: 1 mm above
            1.69 s, below 2.04 s). Straight starts keep ``correction_speed_m_s``.
        landing_force_n [N], landing_speed_m_s [m/s]: the force-controlled landing after the
            gate (DESCEND; the force must exceed ``contact_force_n`` so a rim landing starts
            SEARCH). Seed 11, the first 20 episodes per cell: rim landings at 14-15 mm/s,
            F10 16-17.5 N (they were impedance landings at ~21 mm/s, 23-27 N); 1 mm above
            F10 <= 20 N 80 -> 100 %, median 1.46 -> 1.44 s. Tried and reverted (round 7): a
            landing at the speed that reaches 1 mm in one step (12 mm/s only on the last
            step): seed 11, 1 mm below median 1.62 -> 1.52 s (20 episodes; 1.52 s over 100)
            but one of 100 straight episodes landed on the rim at F10 24.3 N.
        landing_time_constant_s [s] (None: off), landing_plane_m [m]: the landing's
            approach field (see DESCEND). Seed 11, 20 episodes per cell, with the other
            defaults: 1 mm medians straight / above / below 1.08 / 1.27 / 1.48 -> 1.03 / 1.18
            / 1.38 s; F10 max over the 180 episodes 19.2 -> 18.7 N. With the plane at the
            surface (0) the rim landings came at ~22 mm/s (F10 21.4 N at 1 mm above).
        max_lead_m: largest lead [m] of the z target below the measured tip near the surface.
        descend_gain [-], predict_s [s], correction_speed_m_s [m/s], descend_rotation_gain
            [-]: the DESCEND correction; gate_predict_s [s] (0.12: 1 mm below, seed 5, the
            rim landings 1 -> 2 of 10), tilt_fraction [-] (tilt within
            ``tilt_fraction`` gap / peg half side [rad]): the gate. ``descend_gain`` 0.2
            with the compensation (0.6 wound the offset up during the hover and swung the
            peg onto the rim; 0 left the transfer lag uncorrected: 1 mm above seed 0, 10
            episodes: 10 / 4 / 3 direct entries at 0.2 / 0.6 / 0).
            ``straight_descend_gain`` [-]: the same when the episode starts in DESCEND
            (above the hole, no transfer): 0.6 (1 mm straight, seed 5, 10 episodes: 9 / 1
            direct entries at 0.6 / 0.2, median 1.55 / 2.0 s).
        z_friction_offset_m: extra height [m] of the RISE target (the tip stopped below it
            by friction). Kept at 3 mm with the compensation: 0 gave the same 10-episode
            numbers (seed 0, 1 mm / 0.5 mm below) but the test's below start landed on the
            rim at 27 N instead of entering.
        rise_overshoot_m: the RISE target is this much [m] above the rise path (a 20 mm
            stretch pulls the peg up at about twice the force: 1 mm below, seed 0, 10
            episodes: RISE 0.49 -> 0.25 s, median 2.71 -> 2.36 s).
        insert_rotation_stiffness: rotational stiffness [N·m/rad] in the hole straight from
            DESCEND (≤ 50). 10 removed a 96 N jam (0.5 mm below, seed 0, 10 episodes) but
            not the failures at seed 2 (27/30 either way), so off (50) by default.
        correction_gain: set-point correction per step on SEARCH / INSERT and of the rotation
            [-] (0..1].
        push_force_n: downward force on the rim [N]; insert_force_n: in the hole [N] (15:
            INSERT 0.3 -> 0.2 s, F10 unchanged; 20 was no faster).
        contact_force_n: measured downward force [N] that signals a landing on the rim.
        search_amplitude_m: Lissajous amplitude [m] (default: the per-side clearance, ≥ 0.3 mm).
        inside_stiffness: lateral stiffness in the hole [N/m].
        max_offset_m: clip of the lateral set-point correction on the way down [m] (the
            friction lag after a transfer reaches ~10 mm); search_max_offset_m: the same on
            the rim and in the hole (12 mm: 8 mm left 0.5 mm starts from above at 70 %, 15 mm let
            the overshoot flips swing the peg ±8 mm).
        search_gain: set-point correction per step on the rim [-].
        flip_fraction, flip_error_m: the overshoot flip above (0 disables it; default error:
            the per-side clearance).
        caught_depth_m, fallback_s: opt-in: on the rim, a tip dipped this far [m] below the
            surface near the axis counts as entered; in INSERT, a tip back on the surface for
            ``fallback_s`` [s] returns to SEARCH (measured no better, so off by default).
        free_tilt_phases: phases (of ``"search"``, ``"insert"``) whose rotation axes x, y are
            force controlled to zero moment about the tip (the measured wrist moment), so the
            walls square the peg; ``tilt_damping`` [N·m·s/rad] damps them. Off by default:
            insert only, 0.5 mm below, 20 episodes: seed 0 F10 max 99 -> 60 N but seed 1
            75 -> 40 % ≤ 20 N (the free peg tilts ~2° in the hole and wedges at ~50 N);
            search + insert: 17/20 (seed 0).
        friction_compensation: every command asks the system for the momentum observer's
            joint-friction feed-forward (:class:`~wbc.insertion.system.Command`); on by
            default (the fixed-gain and variable-stiffness policies leave it off). Seed 0,
            10 episodes, with transfer lead 0 and ``descend_gain`` 0.2: 1 mm above median
            1.80 -> 1.44 s, F10 max 22 -> 12 N; the old tuning (lead 12 mm, gain 0.6) with
            the compensation overshot onto the rim (F10 ≤ 20 N 90 -> 60 %).
        inertia_shaping: decouple the hole axis z by inertia shaping (every command's
            ``decoupled_axes`` is z: the peg-tip task commands ``J q̈ = Λ_d⁻¹ F`` with the x-z,
            y-z and z-rotation terms of ``Λ`` zeroed), so the rise, the descent and the
            force-controlled landing no longer push the tip sideways through the arm's
            ``Λ_xz`` ≈ -3.3 kg (0.2-0.5 mm per mm of descent). The lateral-tilt block of
            ``Λ`` is kept: all axes decoupled (``Λ_d = diag(Λ)``, also dropping the
            x-ry / y-rx terms of the peg's lever) made the transfer arrive 6-16 mm off and
            15 of 20 episodes land on the rim (1 mm below median 1.75 -> 2.14 s). Seed 11,
            the first 20 episodes, off -> on: 1 mm straight 1.45 -> 1.12 s (F10 max 16.7 ->
            2.2 N, no rim landing), above 1.36 -> 1.22 s, below 1.75 -> 1.62 s (gate hover
            0.25 -> 0.1 s), 0.5 mm above 1.73 -> 1.52 s, below 2.00 -> 1.82 s; all 100 %,
            F10 max 19.5 N. Alone, over the 900 episodes of the table (100 per cell, seed
            11), it was faster (1 mm medians 1.22 / 1.32 / 1.62 s against 1.45 / 1.43 /
            1.65 s off), all succeeded, but one episode (0.5 mm below) landed at F10 22.3 N,
            so it was off by default until the landing brakes at 1 kHz (the approach field);
            on by default since (the table: README, ``benchmarks/results``).
        align_fraction: the gate's lateral tolerance, fraction of the per-side clearance
            (0.5 as 0.8 at 1 mm below, seed 5, 10 episodes: one rim landing at 29 N, released
            aligned but still moving sideways ~4 mm/s).
        max_hold_s: the gate's longest hover [s]; nearly all releases at 1 mm time out
            (tilt 1-4°) and still enter, so 0.25 (0.4 before; 1 mm above, 20 episodes seed 1:
            median 2.00 -> 1.80 s, F10 ≤ 20 N 85 -> 80 %; 1 mm below, 10 episodes seed 0:
            2.45 -> 2.01 s).
    """

    name = "hybrid"

    def __init__(
        self,
        geometry: HoleGeometry,
        *,
        clear_height_m: float = 0.008,
        transfer_speed_m_s: float = 0.3,
        transfer_decel_m_s2: float = 2.0,
        transfer_lead_m: float = 0.0,
        rise_overshoot_m: float = 0.02,
        insert_rotation_stiffness: float = ROTATION_STIFFNESS,
        descend_speed_m_s: float = 0.25,
        descend_decel_m_s2: float = 1.5,
        slow_height_m: float = 0.015,
        contact_speed_m_s: float = 0.03,
        hold_height_m: float = 0.0025,
        hover_lead_m: float = 0.001,
        max_hold_s: float = 0.25,
        z_friction_offset_m: float = 0.003,
        max_lead_m: float = 0.012,
        descend_gain: float = 0.2,
        straight_descend_gain: float = 0.6,
        predict_s: float = 0.1,
        gate_predict_s: float = 0.03,
        align_fraction: float = 0.8,
        tilt_fraction: float = 0.4,
        descend_rotation_gain: float = 0.35,
        correction_gain: float = 0.35,
        correction_speed_m_s: float = 0.06,
        push_force_n: float = 3.0,
        push_damping: float = 150.0,
        contact_force_n: float = 3.5,
        insert_force_n: float = 15.0,
        insert_damping: float = 80.0,
        inside_stiffness: float = 150.0,
        search_amplitude_m: float | None = None,
        search_frequencies_hz: tuple[float, float] = (1.1, 1.7),
        max_offset_m: float = 0.015,
        search_max_offset_m: float = 0.012,
        caught_depth_m: float | None = None,
        caught_lateral_m: float = 6e-4,
        fallback_s: float | None = None,
        search_gain: float = 0.35,
        flip_fraction: float = 0.8,
        flip_error_m: float | None = None,
        free_tilt_phases: tuple[str, ...] = (),
        tilt_damping: float = 1.0,
        friction_compensation: bool = True,
        inertia_shaping: bool = True,
        landing_force_n: float = 5.0,
        landing_speed_m_s: float = 0.012,
        landing_time_constant_s: float | None = 0.1,
        landing_plane_m: float = 0.001,
        transfer_feedforward_s: float = 0.15,
        transfer_correction_speed_m_s: float = 0.02,
    ):
        super().__init__(geometry)
        self.friction_compensation = bool(friction_compensation)
        self.inertia_shaping = bool(inertia_shaping)
        self._decoupled_axes = np.array([0, 0, int(self.inertia_shaping), 0, 0, 0], dtype=bool)
        if not 0.0 < correction_gain <= 1.0:
            raise InvalidInput(f"correction_gain must be in (0, 1], got {correction_gain}")
        require_finite(
            {
                "transfer_speed_m_s": transfer_speed_m_s,
                "transfer_decel_m_s2": transfer_decel_m_s2,
                "descend_speed_m_s": descend_speed_m_s,
                "descend_decel_m_s2": descend_decel_m_s2,
                "contact_speed_m_s": contact_speed_m_s,
                "landing_force_n": landing_force_n,
                "landing_speed_m_s": landing_speed_m_s,
                "push_force_n": push_force_n,
                "insert_force_n": insert_force_n,
                "max_offset_m": max_offset_m,
                "search_max_offset_m": search_max_offset_m,
                "align_fraction": align_fraction,
                "tilt_fraction": tilt_fraction,
                "tilt_damping": tilt_damping,
            }
        )
        require_finite(
            {
                "transfer_lead_m": transfer_lead_m,
                "hold_height_m": hold_height_m,
                "hover_lead_m": hover_lead_m,
                "max_hold_s": max_hold_s,
                "predict_s": predict_s,
                "gate_predict_s": gate_predict_s,
                "descend_gain": descend_gain,
                "straight_descend_gain": straight_descend_gain,
                "descend_rotation_gain": descend_rotation_gain,
                "rise_overshoot_m": rise_overshoot_m,
                "landing_plane_m": landing_plane_m,
            },
            allow_zero=True,
        )
        if landing_time_constant_s is not None:
            require_finite({"landing_time_constant_s": landing_time_constant_s})
        if not 0.0 < insert_rotation_stiffness <= STIFFNESS_MAX[3]:
            raise InvalidInput(
                f"insert_rotation_stiffness must be in (0, {STIFFNESS_MAX[3]}] N·m/rad, got "
                f"{insert_rotation_stiffness!r}"
            )
        self.clear_height_m = float(clear_height_m)
        self.transfer_step_m = float(transfer_speed_m_s) * POLICY_PERIOD_S
        self.transfer_speed_m_s = float(transfer_speed_m_s)
        self.transfer_decel_m_s2 = float(transfer_decel_m_s2)
        self.transfer_lead_m = float(transfer_lead_m)
        self.rise_overshoot_m = float(rise_overshoot_m)
        self.insert_rotation_stiffness = float(insert_rotation_stiffness)
        self.descend_speed_m_s = float(descend_speed_m_s)
        self.descend_decel_m_s2 = float(descend_decel_m_s2)
        self.slow_height_m = float(slow_height_m)
        self.hold_height_m = float(hold_height_m)
        self.hover_lead_m = float(hover_lead_m)
        self.max_hold_s = float(max_hold_s)
        self.z_friction_offset_m = float(z_friction_offset_m)
        self.descend_gain = float(descend_gain)
        self.straight_descend_gain = float(straight_descend_gain)
        self._gain_now = self.descend_gain
        self.descend_rotation_gain = float(descend_rotation_gain)
        self.predict_s = float(predict_s)
        self.gate_predict_s = float(gate_predict_s)
        # aligned: the predicted tip within ``align_fraction`` of the per-side clearance
        self.align_tol_m = max(align_fraction * geometry.gap, 1e-4)
        self.align_tol_rad = tilt_fraction * geometry.gap / geometry.peg_half
        self.contact_speed_m_s = float(contact_speed_m_s)
        self.max_lead_m = float(max_lead_m)
        self.correction_gain = float(correction_gain)
        self.correction_speed_m_s = float(correction_speed_m_s)
        self.max_offset_m = float(max_offset_m)  # friction lag at 1000 N/m: up to ~10 mm
        self.search_max_offset_m = float(search_max_offset_m)
        # opt-in (off by default: 1 mm below 8/10 with, 10/10 without; 0.5 mm no better)
        self.caught_depth_m = np.inf if caught_depth_m is None else float(caught_depth_m)
        self.caught_lateral_m = float(caught_lateral_m)
        self.fallback_s = np.inf if fallback_s is None else float(fallback_s)
        self.search_gain = float(search_gain)
        self.flip_fraction = float(flip_fraction)
        self.flip_error_m = geometry.gap if flip_error_m is None else float(flip_error_m)
        self.max_offset_rad = np.radians(4.0)
        names = [HybridPhase.SEARCH.value, HybridPhase.INSERT.value]  # the force-controlled ones
        bad = [p for p in free_tilt_phases if p not in names]
        if bad:
            raise InvalidInput(
                f"free_tilt_phases: unknown phase {bad[0]!r}; valid choices: {names}"
            )
        self.free_tilt_phases = tuple(HybridPhase(p) for p in free_tilt_phases)
        self.tilt_damping = float(tilt_damping)
        self.landing_force_n = float(landing_force_n)
        self.landing_speed_m_s = float(landing_speed_m_s)
        self.landing_time_constant_s = landing_time_constant_s
        self.landing_plane_m = float(landing_plane_m)
        self.transfer_feedforward_s = float(transfer_feedforward_s)
        self.transfer_correction_speed_m_s = float(transfer_correction_speed_m_s)
        self._speed_now = self.correction_speed_m_s
        self.push_force_n = float(push_force_n)
        self.push_damping = float(push_damping)
        self.contact_force_n = float(contact_force_n)
        self.insert_force_n = float(insert_force_n)
        self.insert_damping = float(insert_damping)
        self.inside_stiffness = float(inside_stiffness)
        amplitude = max(geometry.gap, 3e-4) if search_amplitude_m is None else search_amplitude_m
        self.search_amplitude_m = float(amplitude)
        self.search_frequencies_hz = np.asarray(search_frequencies_hz, dtype=float)
        self.phase = HybridPhase.TRANSFER
        self.phase_start = 0.0
        self.history: list[HybridPhase] = []

    # ------------------------------------------------------------------ helpers
    def _set_phase(self, phase: HybridPhase, obs: Observation) -> None:
        self.phase = phase
        self.phase_start = obs.t
        self.history.append(phase)

    def _entered(self, obs: Observation) -> bool:
        """The tip is below the entrance and within the clearance of the axis."""
        g = self.geometry
        lateral = np.abs(obs.position[:2] - g.hole_position[:2])
        return bool(obs.position[2] < g.surface_z - 5e-4 and np.all(lateral <= g.gap + 3e-4))

    def _caught(self, obs: Observation) -> bool:
        """On the rim, the tip has dipped below the surface near the axis: an edge is in."""
        g = self.geometry
        lateral = np.abs(obs.position[:2] - g.hole_position[:2])
        dipped = obs.position[2] < g.surface_z - self.caught_depth_m
        return bool(dipped and np.all(lateral <= g.gap + self.caught_lateral_m))

    def reset(self, obs: Observation) -> None:
        g = self.geometry
        self.history = []
        self.target_position = obs.position.copy()
        self.path = obs.position.copy()  # RISE / TRANSFER: the planned tip path [m]
        self.target_rotation = obs.rotation.copy()
        self.offset_xy = np.zeros(2)  # lateral set-point correction [m]
        self.offset_rad = np.zeros(3)  # rotation set-point correction (world axis-angle)
        self.out_since = None  # INSERT: since when the tip is back above the surface [s]
        self.released = False  # DESCEND: aligned, going down through the entrance
        self.hold_start = None
        height = obs.position[2] - g.surface_z
        lateral = float(np.max(np.abs(obs.position[:2] - g.hole_position[:2])))
        self.transfer_z = max(obs.position[2], g.surface_z + self.clear_height_m)
        away = g.hole_position[:2] - obs.position[:2]
        self.travel_direction = away / max(float(np.linalg.norm(away)), 1e-9)
        if self._entered(obs):
            self._set_phase(HybridPhase.INSERT, obs)
        elif lateral < 0.006 and height > 0.0:
            self._set_phase(HybridPhase.DESCEND, obs)
        elif height < self.clear_height_m - 0.002:
            self._set_phase(HybridPhase.RISE, obs)
        else:
            self._set_phase(HybridPhase.TRANSFER, obs)
        # a start straight above the hole (no transfer lag): the stronger correction
        straight = self.phase is HybridPhase.DESCEND
        self._gain_now = self.straight_descend_gain if straight else self.descend_gain
        after_transfer = self.phase in (HybridPhase.RISE, HybridPhase.TRANSFER)
        self._speed_now = (
            self.transfer_correction_speed_m_s if after_transfer else self.correction_speed_m_s
        )

    def _correct(self, obs: Observation, gain: float | None = None) -> None:
        """Set-point correction toward the hole axis and the goal orientation."""
        g = self.geometry
        a = self.correction_gain if gain is None else gain
        if np.linalg.norm(obs.velocity[:2]) < self._speed_now:
            error = g.hole_position[:2] - obs.position[:2]
            # overshot on an axis (error against the offset): the joint friction now acts the
            # other way, so the offset that moved the peg here is needed with the other sign
            flip = (error * self.offset_xy < 0) & (np.abs(error) > self.flip_error_m)
            flip &= np.abs(self.offset_xy) > 2e-3
            self.offset_xy = np.where(flip, -self.flip_fraction * self.offset_xy, self.offset_xy)
            self.offset_xy = np.clip(
                self.offset_xy + a * error,
                -self.search_max_offset_m,
                self.search_max_offset_m,
            )
        if np.linalg.norm(obs.velocity[3:]) < 0.05:
            error = pin.log3(g.goal.rotation @ obs.rotation.T)
            self.offset_rad = _clip_norm(self.offset_rad + a * error, self.max_offset_rad)

    def _aligned_rotation(self) -> np.ndarray:
        return pin.exp3(self.offset_rad) @ self.geometry.goal.rotation

    # ------------------------------------------------------------------ policy
    def __call__(self, obs: Observation) -> Command:
        command = self._command(obs)
        command.friction_compensation = self.friction_compensation
        command.decoupled_axes = self._decoupled_axes
        return command

    def _command(self, obs: Observation) -> Command:
        g = self.geometry
        height = obs.position[2] - g.surface_z
        if self.phase is HybridPhase.RISE:
            top = np.r_[self.path[:2], self.transfer_z + self.z_friction_offset_m]
            self.path = _toward(self.path, top, self.transfer_step_m)
            self.target_position = self.path + np.r_[0.0, 0.0, self.rise_overshoot_m]
            self.target_rotation = g.goal.rotation.copy()
            # sideways once the tip is up 0.6 of the way, or above a quarter of it and
            # coming to the clearance height within one step (the rise's speed carries it on)
            coming = height + POLICY_PERIOD_S * max(float(obs.velocity[2]), 0.0)
            if height >= 0.6 * self.clear_height_m or (
                height > 0.25 * self.clear_height_m and coming >= self.clear_height_m
            ):
                self._set_phase(HybridPhase.TRANSFER, obs)
        if self.phase is HybridPhase.TRANSFER:
            # aim past the hole by the expected friction lag along the way of travel (the
            # peg stops short of a target it approaches), braking at ``transfer_decel_m_s2``
            lead = self.transfer_lead_m * self.travel_direction
            above = np.r_[g.hole_position[:2] + lead, self.transfer_z]
            remaining = float(np.linalg.norm(above - self.path))
            speed = min(
                self.transfer_speed_m_s,
                np.sqrt(2.0 * self.transfer_decel_m_s2 * remaining),
            )
            previous = self.path.copy()
            self.path = _toward(self.path, above, POLICY_PERIOD_S * speed + 1e-4)
            path_velocity = (self.path - previous) / POLICY_PERIOD_S
            self.target_position = self.path + self.transfer_feedforward_s * path_velocity
            self.target_rotation = g.goal.rotation.copy()
            if np.linalg.norm(self.path - above) < 1e-9:
                self.offset_xy = lead.copy()
                self._set_phase(HybridPhase.DESCEND, obs)
        if self.phase is HybridPhase.DESCEND:
            if self._entered(obs):
                self._set_phase(HybridPhase.INSERT, obs)
            elif -obs.force[2] > self.contact_force_n and height < 0.002:
                self._set_phase(HybridPhase.SEARCH, obs)
            else:
                return self._descend(obs, height)
        if self.phase is HybridPhase.SEARCH:
            if self._entered(obs) or self._caught(obs):
                self._set_phase(HybridPhase.INSERT, obs)
            else:
                return self._search(obs)
        if self.phase is HybridPhase.INSERT:
            # not really in (the tip is back on the surface for a while): search again
            out = obs.position[2] > g.surface_z - min(self.caught_depth_m, 5e-5)
            self.out_since = (self.out_since or obs.t) if out else None
            if self.out_since is not None and obs.t - self.out_since >= self.fallback_s:
                self.out_since = None
                self._set_phase(HybridPhase.SEARCH, obs)
                return self._search(obs)
            return self._insert(obs)
        return Command(pin.SE3(self.target_rotation, self.target_position.copy()), _stiffness(1e3))

    def _descend(self, obs: Observation, height: float) -> Command:
        g = self.geometry
        self._correct_moving(obs)
        # trapezoid: the target comes down at ``descend_speed_m_s`` and brakes at
        # ``descend_decel_m_s2`` to ``contact_speed_m_s`` at ``slow_height_m`` above the surface
        above_slow = self.target_position[2] - (g.surface_z + self.slow_height_m)
        speed = np.clip(
            np.sqrt(2.0 * self.descend_decel_m_s2 * max(above_slow, 0.0)),
            self.contact_speed_m_s,
            self.descend_speed_m_s,
        )
        z = self.target_position[2] - POLICY_PERIOD_S * float(speed)
        if height < self.slow_height_m:  # a landing on the rim pushes with at most K lead
            z = max(z, obs.position[2] - self.max_lead_m)
        # the gate looks one step ahead (at 40 mm/s the tip moves 4 mm per step)
        if (
            not self.released
            and height + POLICY_PERIOD_S * min(obs.velocity[2], 0.0) < self.hold_height_m
        ):
            predicted = obs.position[:2] + self.gate_predict_s * obs.velocity[:2]
            lateral = np.max(np.abs(predicted - g.hole_position[:2]))
            tilt = np.linalg.norm(pin.log3(g.goal.rotation @ obs.rotation.T))
            if self.hold_start is None:
                self.hold_start = obs.t
            aligned = lateral < self.align_tol_m and tilt < self.align_tol_rad
            if aligned or obs.t - self.hold_start > self.max_hold_s:
                self.released = True
            else:  # hover: the z target stops where it is (never far below the tip)
                z = max(self.target_position[2], obs.position[2] - self.hover_lead_m)
        self.target_position = np.r_[g.hole_position[:2] + self.offset_xy, z]
        self.target_rotation = self._aligned_rotation()
        if self.released:  # the landing: force controlled along the axis, at a set speed
            damping = 1.5 * self.landing_force_n / self.landing_speed_m_s
            command = self._force_command(
                _stiffness(STIFFNESS_MAX[0]), self.landing_force_n, damping
            )
            if self.landing_time_constant_s is not None:
                command.approach = Approach(
                    g.surface_z + self.landing_plane_m,
                    self.landing_time_constant_s,
                    self.contact_speed_m_s,
                )
            return command
        target = pin.SE3(self.target_rotation, self.target_position.copy())
        return Command(target, _stiffness(STIFFNESS_MAX[0]))

    def _correct_moving(self, obs: Observation) -> None:
        """Set-point correction on the way down, every step: toward the hole axis from the
        tip position predicted ``predict_s`` ahead (the joints of the descent keep moving, so
        the friction acts the same way and the correction is nearly linear)."""
        g = self.geometry
        if np.linalg.norm(obs.velocity[:2]) > self._speed_now:
            return  # still on its way (after a transfer): no wind-up on a transient
        predicted = obs.position[:2] + self.predict_s * obs.velocity[:2]
        self.offset_xy = np.clip(
            self.offset_xy + self._gain_now * (g.hole_position[:2] - predicted),
            -self.max_offset_m,
            self.max_offset_m,
        )
        if np.linalg.norm(obs.velocity[3:]) < 0.05:
            error = pin.log3(g.goal.rotation @ obs.rotation.T)
            self.offset_rad = _clip_norm(
                self.offset_rad + self.descend_rotation_gain * error, self.max_offset_rad
            )

    def _force_command(self, stiffness: np.ndarray, push: float, damping: float) -> Command:
        self.target_position[2] = self.geometry.goal.translation[2]
        target = pin.SE3(self.target_rotation, self.target_position.copy())
        axes = np.array([0, 0, 1, 0, 0, 0], dtype=bool)
        force = np.array([0.0, 0.0, -push, 0.0, 0.0, 0.0])
        damp = np.full(6, damping)
        if self.phase in self.free_tilt_phases:  # zero moment about x, y: the walls square it
            axes[3:5] = True
            damp[3:5] = self.tilt_damping
        return Command(target, stiffness, np.zeros(6), axes, force, damp)

    def _search(self, obs: Observation) -> Command:
        g = self.geometry
        self._correct(obs, self.search_gain)
        phase = 2.0 * np.pi * self.search_frequencies_hz * (obs.t - self.phase_start)
        wiggle = self.search_amplitude_m * np.sin(phase + np.array([0.0, 0.5 * np.pi]))
        self.target_position[:2] = g.hole_position[:2] + self.offset_xy + wiggle
        self.target_rotation = self._aligned_rotation()
        return self._force_command(
            _stiffness(STIFFNESS_MAX[0]), self.push_force_n, self.push_damping
        )

    def _insert(self, obs: Observation) -> Command:
        g = self.geometry
        if HybridPhase.SEARCH not in self.history:
            # straight from DESCEND: the offset learnt on the way down balances the friction
            # of the descent, which goes on in the hole (dropping it swings the peg into a
            # wall); stiff sideways
            self.target_position[:2] = g.hole_position[:2] + self.offset_xy
            stiffness = _stiffness(STIFFNESS_MAX[0], self.insert_rotation_stiffness)
        else:  # after a rim search the offset is the rim's: compliant, the walls guide
            self.target_position[:2] = g.hole_position[:2]
            self._correct(obs)
            stiffness = _stiffness(self.inside_stiffness)
        self.target_rotation = self._aligned_rotation()
        return self._force_command(stiffness, self.insert_force_n, self.insert_damping)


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
        self.step_m = float(speed_m_s) * POLICY_PERIOD_S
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
