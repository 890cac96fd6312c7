"""Episodes: start scenarios, one insertion run, the safe reset run, accuracy runs.

Start scenarios (peg tip relative to the hole entrance centre, hand pointing down, a random
yaw of up to ±2°):

* ``straight``: above the hole, lateral offset up to ±5 mm per axis, 40-60 mm above the
  entrance: the straight line to the goal is free.
* ``above_not_straight``: above the base's surface (10-25 mm) but 70-90 mm away sideways
  (random direction, larger of |dx|, |dy|): the straight line to the goal runs into the rim.
* ``below``: below the base's surface (tip 5-25 mm below it, i.e. 15-35 mm above the table),
  beside the base (larger of |dx|, |dy| from 76-91 mm for the 25 mm peg to 81-96 mm for
  29.5 mm: the base's half side + the peg's half diagonal + 6 mm, up to 15 mm more): the peg
  must first move up and around.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput
from wbc.models.panda import HAND_DOWN_ROTATION

from .policies import HoleGeometry, Policy, ResetPolicy
from .system import Command, InsertionSystem

__all__ = [
    "SCENARIOS",
    "EpisodeResult",
    "sample_start",
    "run_episode",
    "run_reset",
    "run_to_target",
    "home_pose",
]

SCENARIOS = ("straight", "above_not_straight", "below")


def _yaw(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ HAND_DOWN_ROTATION


def _around(rng: np.random.Generator, near: float, far: float) -> np.ndarray:
    """A random horizontal offset (2,) [m] whose larger component is in [near, far]."""
    direction = rng.uniform(-np.pi, np.pi)
    unit = np.array([np.cos(direction), np.sin(direction)])
    return unit / np.max(np.abs(unit)) * rng.uniform(near, far)


def sample_start(
    scenario: str, geometry: HoleGeometry, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """A random start (tip position (3,) [m], rotation (3, 3)) of a scenario.

    Raises:
        InvalidInput: unknown scenario (the message lists :data:`SCENARIOS`).
    """
    hole = geometry.hole_position
    if scenario == "straight":
        offset = np.r_[rng.uniform(-0.005, 0.005, 2), rng.uniform(0.04, 0.06)]
    elif scenario == "above_not_straight":
        lateral = _around(rng, 0.07, 0.09)
        offset = np.r_[lateral, rng.uniform(0.01, 0.025)]
    elif scenario == "below":
        # clear of the base: its half side + the peg's half diagonal + 6 mm, per axis
        near = geometry.base_half + np.sqrt(2.0) * geometry.peg_half + 0.006
        offset = np.r_[_around(rng, near, near + 0.015), -rng.uniform(0.005, 0.025)]
    else:
        raise InvalidInput(f"unknown scenario {scenario!r}; valid choices: {list(SCENARIOS)}")
    return hole + offset, _yaw(np.radians(rng.uniform(-2.0, 2.0)))


@dataclass
class EpisodeResult:
    """One episode: outcome, completion time, forces; per-step traces for plots.

    Attributes:
        success: the peg reached the insertion depth within the goal radius in time.
        time_s: completion time [s] (the time limit when it failed).
        peak_force_n: largest true contact force norm on the peg [N], 1 kHz samples (impacts
            on the near-rigid contact show as one-tick spikes).
        peak_force_10ms_n: the same, of the force averaged over 10 ms (a 100 Hz F/T sensor).
        final_depth_mm: tip depth below the entrance at the end [mm].
        final_lateral_mm: tip distance from the hole axis at the end [mm].
        trace: per 10 Hz step ``t``, ``force_z`` (measured, world, [N]), ``stiffness_z``
            [N/m], ``depth_mm``, ``phase`` (hybrid policy).
    """

    success: bool
    time_s: float
    peak_force_n: float
    peak_force_10ms_n: float
    final_depth_mm: float
    final_lateral_mm: float
    fallbacks: int = 0
    trace: dict[str, list] = field(default_factory=dict)


def _check_period(system: InsertionSystem, policy: Policy) -> None:
    """Refuse a system whose command period is not the one the policy is written for."""
    if abs(system.policy_period_s - policy.period_s) > 1e-12:
        raise InvalidInput(
            f"policy {policy.name!r} is written for a {policy.period_s} s command period, the "
            f"system steps every {system.policy_period_s} s: build the InsertionSystem with "
            f"policy_period_s={policy.period_s}"
        )


def run_episode(
    system: InsertionSystem,
    policy: Policy,
    start: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    time_limit_s: float = 6.0,
    goal_radius_m: float = 0.005,
    trace: bool = False,
    trace_ticks: bool = False,
    on_tick: Callable[[], object] | None = None,
) -> EpisodeResult:
    """Run ``policy`` from ``start`` (teleported there at rest) until success or time limit.

    Success is checked every tick on the true plant state (:meth:`InsertionSystem.is_inserted`).
    With ``trace_ticks`` the trace holds 1 kHz samples (``tick_t``, ``tick_force_z``,
    ``tick_stiffness_z``) too. ``on_tick()`` is called after every tick (e.g. a video
    recorder's ``capture``).
    """
    _check_period(system, policy)
    obs = system.reset_to_tip(*start) if start is not None else system.reset()
    policy.reset(obs)
    log: dict[str, list] = {"t": [], "force_z": [], "stiffness_z": [], "depth_mm": [], "phase": []}
    if trace_ticks:
        log |= {"tick_t": [], "tick_force_z": [], "tick_stiffness_z": []}
    n_steps = int(np.ceil(time_limit_s / system.policy_period_s))
    success = False
    for _ in range(n_steps):
        system.apply_command(policy(obs))
        if trace:
            log["t"].append(obs.t)
            log["force_z"].append(float(obs.force[2]))
            log["stiffness_z"].append(float(system.command.stiffness[2]))
            log["depth_mm"].append(1000.0 * system.insertion_depth())
            log["phase"].append(getattr(getattr(policy, "phase", None), "value", ""))
        for _ in range(system.ticks_per_step):
            system.tick()
            if on_tick is not None:
                on_tick()
            if trace_ticks:
                log["tick_t"].append(system.time)
                log["tick_force_z"].append(float(system.force_measured[2]))
                log["tick_stiffness_z"].append(float(system.stiffness[2]))
            if system.is_inserted(goal_radius_m):
                success = True
                break
        if success:
            break
        obs = system.observe()
    return EpisodeResult(
        success,
        system.time if success else float(time_limit_s),
        system.peak_force_n,
        system.peak_force_filtered_n,
        1000.0 * system.insertion_depth(),
        1000.0 * system.lateral_error(),
        system.fallbacks,
        log if (trace or trace_ticks) else {},
    )


def home_pose(system: InsertionSystem) -> pin.SE3:
    """The home pose of the peg tip: aligned, 50 mm above the hole entrance."""
    return system.tip_pose(system.q_home)


def run_reset(
    system: InsertionSystem,
    home: pin.SE3 | None = None,
    *,
    time_limit_s: float = 5.0,
    min_height_m: float = 0.02,
    record: bool = False,
) -> dict:
    """Drive the peg from wherever it is to ``home`` with the :class:`ResetPolicy`.

    Does not reset the plant. Returns ``{"done", "time_s", "min_clearance_z_m" (lowest tip
    height above the surface after leaving it), "final_error_m", "heights"}``.
    """
    geometry = HoleGeometry.of(system)
    home = home_pose(system) if home is None else home
    policy = ResetPolicy(geometry, home, min_height_m=min_height_m)
    _check_period(system, policy)
    t0 = system.time
    obs = system.observe()
    policy.reset(obs)
    heights, laterals = [], []
    n_steps = int(np.ceil(time_limit_s / system.policy_period_s))
    for _ in range(n_steps):
        command = policy(obs)
        if policy.done:
            break
        obs = system.step(command)
        heights.append(float(obs.position[2] - geometry.surface_z))
        laterals.append(float(np.linalg.norm(obs.position[:2] - geometry.hole_position[:2])))
    error = float(np.linalg.norm(system.true_tip_pose().translation - home.translation))
    return {
        "done": policy.done,
        "time_s": system.time - t0,
        "final_error_m": error,
        "heights_m": heights if record else [],
        "laterals_m": laterals if record else [],
    }


def run_to_target(
    system: InsertionSystem, command: Command, duration_s: float
) -> tuple[pin.SE3, pin.SE3]:
    """Hold one command for ``duration_s``; return (true tip pose, commanded target)."""
    system.apply_command(command)
    for _ in range(int(round(duration_s / system.policy_period_s))):
        system.step()
    return system.true_tip_pose(), command.target
