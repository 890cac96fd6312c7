"""Gymnasium environment of the Panda peg-in-hole task, 10 Hz steps over the 1 kHz controller.

* Observation (21,) float32: peg-tip position [m] (3) and orientation as a world axis-angle
  vector [rad] (3), goal position (3) and axis-angle (3), measured force the peg applies on
  the environment [N] (3, noisy wrist sensor, world, clipped to ±500 N), applied stiffness (6) [N/m, N·m/rad].
* Action (9,) in [-1, 1]: target offset from the current tip position (× ``max_offset_m``,
  3), target rotation offset (× ``max_rotation_rad``, 3, axis-angle, world), translational
  stiffness (3, mapped to [0, 1000] N/m). Rotational stiffness stays 50 N·m/rad.
* Residual mode (``residual=True``): the action is added to a nominal policy's action (a
  :mod:`wbc.insertion.policies` policy by name): its target is shifted by the offsets and its
  translational stiffness by ``500 a`` N/m (clipped to [0, 1000]); its force-controlled axes
  are kept.
* Reward ``r = −‖e‖ / ‖e_0‖`` with ``e = [p* − p; log3(R* Rᵀ)]`` (m and rad) and ``e_0`` the
  error at the episode start.
* Ends (``terminated``) on success or when the 10 ms-averaged contact force exceeds
  ``force_limit_n``; ``truncated`` at ``time_limit_s``.
* Reset: the first reset (and every start below the base's surface) teleports the robot to a
  random start of ``scenario``; later resets drive the peg there with the safe
  :class:`~wbc.insertion.policies.ResetPolicy` (rise to a minimum height, then a straight line)
  when ``reset_mode="safe"`` (default), or teleport with ``reset_mode="teleport"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput
from wbc.insertion import (
    POLICIES,
    SCENARIOS,
    STIFFNESS_MAX,
    Command,
    HoleGeometry,
    InsertionSystem,
    make_policy,
    run_reset,
    sample_start,
)
from wbc.insertion.policies import require_finite

try:  # gymnasium is an optional extra (pip install wbc[rl])
    import gymnasium as gym
    from gymnasium import spaces
except ImportError as exc:  # pragma: no cover - exercised only without gymnasium
    raise ImportError(
        "wbc.envs needs gymnasium, an optional extra: pip install 'wbc[rl]' "
        "(or pip install gymnasium)"
    ) from exc

__all__ = ["PandaInsertionEnv", "OBSERVATION_SIZE", "ACTION_SIZE"]

OBSERVATION_SIZE = 21
ACTION_SIZE = 9
_RESET_MODES = ("safe", "teleport")
_ROTATION_STIFFNESS = 50.0
#: the force observation is clipped to ±this [N]
FORCE_OBSERVATION_MAX_N = 500.0


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    return pin.log3(rotation)


class PandaInsertionEnv(gym.Env):
    """Peg-in-hole with the Panda (see the module docstring).

    Args:
        clearance_mm: 5, 1 or 0.5.
        scenario: start scenario, one of :data:`wbc.insertion.SCENARIOS`.
        time_limit_s: episode length [s].
        force_limit_n: safety limit on the 10 ms-averaged contact force [N].
        residual: add the action to the ``nominal`` policy's action.
        nominal: nominal policy name (residual mode), one of :data:`wbc.insertion.POLICIES`.
        reset_mode: ``"safe"`` or ``"teleport"``.
        max_offset_m: target offset per unit action [m].
        max_rotation_rad: rotation offset per unit action [rad].
        force_noise_std_n: wrist force noise [N].
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        clearance_mm: float = 1.0,
        *,
        scenario: str = "straight",
        time_limit_s: float = 5.0,
        force_limit_n: float = 60.0,
        residual: bool = False,
        nominal: str = "hybrid",
        reset_mode: str = "safe",
        max_offset_m: float = 0.01,
        max_rotation_rad: float = 0.05,
        force_noise_std_n: float = 1.0,
    ):
        if scenario not in SCENARIOS:
            raise InvalidInput(f"unknown scenario {scenario!r}; valid choices: {list(SCENARIOS)}")
        if nominal not in POLICIES:
            raise InvalidInput(
                f"unknown nominal policy {nominal!r}; valid choices: {list(POLICIES)}"
            )
        if reset_mode not in _RESET_MODES:
            raise InvalidInput(
                f"unknown reset_mode {reset_mode!r}; valid choices: {list(_RESET_MODES)}"
            )
        require_finite(
            {
                "time_limit_s": time_limit_s,
                "force_limit_n": force_limit_n,
                "max_offset_m": max_offset_m,
                "max_rotation_rad": max_rotation_rad,
            }
        )
        self.system = InsertionSystem(clearance_mm, force_noise_std_n=force_noise_std_n)
        self.geometry = HoleGeometry.of(self.system)
        self.scenario = scenario
        self.time_limit_s = float(time_limit_s)
        self.force_limit_n = float(force_limit_n)
        self.residual = bool(residual)
        self.nominal_name = nominal
        self.reset_mode = reset_mode
        self.max_offset_m = float(max_offset_m)
        self.max_rotation_rad = float(max_rotation_rad)
        high = np.r_[
            np.full(3, 2.0),
            np.full(3, np.pi),
            np.full(3, 2.0),
            np.full(3, np.pi),
            np.full(3, FORCE_OBSERVATION_MAX_N),
            STIFFNESS_MAX,
        ].astype(np.float32)
        low = -high
        low[15:] = 0.0
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_SIZE,), dtype=np.float32)
        self._nominal = None
        self._obs = None
        self._started = False
        self._e0 = 1.0

    # ------------------------------------------------------------------ helpers
    def _error(self, obs) -> np.ndarray:
        goal = self.geometry.goal
        return np.r_[goal.translation - obs.position, pin.log3(goal.rotation @ obs.rotation.T)]

    def _observation(self, obs) -> np.ndarray:
        goal = self.geometry.goal
        vector = np.concatenate(
            [
                obs.position,
                _rotation_vector(obs.rotation),
                goal.translation,
                _rotation_vector(goal.rotation),
                np.clip(obs.force, -FORCE_OBSERVATION_MAX_N, FORCE_OBSERVATION_MAX_N),
                obs.stiffness,
            ]
        )
        return vector.astype(np.float32)

    def _command(self, action: np.ndarray) -> Command:
        a = np.clip(np.asarray(action, dtype=float).reshape(ACTION_SIZE), -1.0, 1.0)
        obs = self._obs
        offset = a[:3] * self.max_offset_m
        rotation_offset = pin.exp3(a[3:6] * self.max_rotation_rad)
        if self.residual:
            nominal = self._nominal(obs)
            target = pin.SE3(
                rotation_offset @ nominal.target.rotation, nominal.target.translation + offset
            )
            stiffness = nominal.stiffness.copy()
            stiffness[:3] = np.clip(stiffness[:3] + 0.5 * STIFFNESS_MAX[:3] * a[6:], 0.0, 1000.0)
            return Command(
                target,
                stiffness,
                nominal.integral_gain,
                nominal.force_axes,
                nominal.force_target,
                nominal.force_damping,
                nominal.friction_compensation,  # a zero residual is the nominal policy
            )
        target = pin.SE3(rotation_offset @ obs.rotation, obs.position + offset)
        stiffness = np.r_[0.5 * (a[6:] + 1.0) * STIFFNESS_MAX[:3], np.full(3, _ROTATION_STIFFNESS)]
        return Command(target, np.clip(stiffness, 0.0, STIFFNESS_MAX))

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.system.seed_noise(int(rng.integers(2**63)))
        start = sample_start(self.scenario, self.geometry, rng)
        system = self.system
        reset_time = 0.0
        safe = self.reset_mode == "safe" and self._started
        if safe and start[0][2] > self.geometry.surface_z + 0.005:
            home = pin.SE3(start[1], start[0])
            report = run_reset(system, home, min_height_m=max(0.02, start[0][2] - system.surface_z))
            reset_time = report["time_s"]
            obs = system.reset(system.plant.read().q)  # rest at the reached pose, clock at 0
        else:
            obs = system.reset_to_tip(*start)
        self._started = True
        self._obs = obs
        self._e0 = max(float(np.linalg.norm(self._error(obs))), 1e-6)
        if self.residual:
            self._nominal = make_policy(self.nominal_name, self.geometry)
            self._nominal.reset(obs)
        return self._observation(obs), {"reset_time_s": reset_time}

    def step(self, action):
        if self._obs is None:
            raise InvalidInput("call reset() before step()")
        system = self.system
        system.apply_command(self._command(action))
        system.peak_force_filtered_n = 0.0
        success = False
        for _ in range(system.ticks_per_step):
            system.tick()
            if system.is_inserted():
                success = True
                break
        obs = system.observe()
        self._obs = obs
        reward = -float(np.linalg.norm(self._error(obs))) / self._e0
        unsafe = system.peak_force_filtered_n > self.force_limit_n
        terminated = success or unsafe
        truncated = (not terminated) and obs.t >= self.time_limit_s - 1e-9
        info = {
            "is_success": success,
            "unsafe_force": unsafe,
            "peak_force_10ms_n": system.peak_force_filtered_n,
            "time_s": obs.t,
        }
        return self._observation(obs), reward, terminated, truncated, info
