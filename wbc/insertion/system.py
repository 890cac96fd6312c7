"""The 1 kHz Panda peg-in-hole controller and its plant, driven by 10 Hz commands.

.. code-block:: text

    policy (10 Hz) ── Command(target pose, stiffness, integral gain, force axes) ──┐
    plant.read() → wrist force (+ noise) → peg-tip task (level 1) + posture (level 2)
    → WholeBodyController QP (torque + joint limits) → τ → plant.apply / step   (1 kHz)

The level-1 task is a :class:`~wbc.tasks.hybrid_force_position_task.HybridForcePositionTask`
on the ``peg_tip`` frame (a :class:`~wbc.tasks.cartesian_impedance_task.CartesianImpedanceTask`
when every axis is position controlled) with the Panda insertion impedance
(:meth:`wbc.impedance.CartesianImpedance.panda_insertion`: K_P ≤ 1000 N/m and 50 N·m/rad,
translation error clipped to 5 cm per axis, rotation error as axis-angle, critical damping
``2 sqrt(Λ K_P)``, K_I ≤ 10 N/(m·s) and 5 N·m/(rad·s), clipped integral reset at each new
command target). A :class:`~wbc.tasks.posture_task.PostureTask` sits on level 2 (strict
hierarchy: it acts in the null space of the peg-tip task).

Between two commands the system, per tick,

* moves the task target from the previous command target to the new one in a straight line
  (position) and along the geodesic (rotation) over ``interpolation_s`` (no target jump);
* moves the applied stiffness toward the commanded one by at most ``stiffness_rate`` per second
  (so a commanded stiffness step, even a drop to zero, never makes the torque jump).

Plant: MuJoCo with the joint friction and damping of ``build_panda(plant_friction=True)``
(unknown to the controller), and a wrist force reading with Gaussian noise
(``force_noise_std_n``, default 1 N: 95 % of the readings within ±2 N).

Joint-friction compensation (per command, ``Command.friction_compensation``; off by
default): a :class:`~wbc.observer.MomentumObserver` (bandwidth ``observer_gain``) is given the
applied torque plus ``J_tipᵀ w`` of the measured wrist wrench (the environment on the peg,
about the tip: minus the wrench of the convention below), so its estimate ``r`` is the joint
torque neither the model nor the sensor explains, i.e. the plant's joint friction, low-passed;
``−clip(r, ±friction_limit_nm)`` is added to the QP torque (then clipped to the effort
limits). It uses what a real Panda has: q, v, the commanded torque, the model, the wrist F/T.
With it off the torque is the QP's, bit for bit as before.

Force convention everywhere in this package: the force **the peg applies on the environment**,
world axes [N], obtained from the wrist sensor (the force the hand applies on the peg, hand
axes) as ``R_site f_sensor + m_peg g``; with the peg in free space it reads zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbc.controller import WholeBodyController
from wbc.errors import InvalidInput, InvalidShape
from wbc.impedance import CartesianImpedance
from wbc.models.panda import HAND_DOWN_ROTATION, build_panda, solve_peg_tip_ik
from wbc.models.scene import Scene
from wbc.observer import MomentumObserver
from wbc.pid import PANDA_INSERTION_LIMITS, bounded_gain
from wbc.plant import MujocoPlant
from wbc.tasks.hybrid_force_position_task import HybridForcePositionTask
from wbc.tasks.posture_task import PostureTask

__all__ = [
    "Approach",
    "Command",
    "Observation",
    "InsertionSystem",
    "interpolate_pose",
    "CLEARANCES_MM",
    "PEG_SIZE_FOR_CLEARANCE_MM",
    "STIFFNESS_MAX",
    "INTEGRAL_GAIN_MAX",
    "GRAVITY_M_S2",
    "NOMINAL_FRICTION_LIMIT_NM",
]

#: clearances [mm] of the experiments and the peg side [mm] for each in the 30 mm hole
CLEARANCES_MM = (5.0, 1.0, 0.5)
PEG_SIZE_FOR_CLEARANCE_MM = {5.0: 25.0, 1.0: 29.0, 0.5: 29.5}
#: per-axis bounds [N/m ×3, N·m/rad ×3] and [N/(m·s) ×3, N·m/(rad·s) ×3]
STIFFNESS_MAX = PANDA_INSERTION_LIMITS.kp_max.copy()
INTEGRAL_GAIN_MAX = PANDA_INSERTION_LIMITS.ki_max.copy()
GRAVITY_M_S2 = 9.81
#: default clip [N·m] of the friction feed-forward, joints 1-7: a fixed nominal bound of the
#: order of a Panda's identified joint friction (static friction ~0.3-1.3 N·m per joint,
#: Gaz et al., RA-L 2019), 2 N·m on the large joints 1-4 and 0.5 N·m on the wrist joints 5-7;
#: not read from the plant (1 mm above / below, seed 0, 10 episodes each: the same outcomes
#: as the plant's own dry friction + damping at 1 rad/s, median 1.46 / 1.70 s against
#: 1.44 / 1.66 s, F10 max 12 / 12 N against 12 / 27 N; 1.0 N·m on 5-7 gave F10 max 27 N above)
NOMINAL_FRICTION_LIMIT_NM = np.array([2.0, 2.0, 2.0, 2.0, 0.5, 0.5, 0.5])
_MOMENT_STREAM = 104729  # appended to the seed: the moment noise's own generator
#: default damping of the force-controlled axes [N·s/m]: ~10 mm/s free-space approach at 5 N
FORCE_DAMPING = 400.0
#: the policies aim this much deeper [m] than the success depth (30 -> 35 mm in a 40 mm hole)
GOAL_BELOW_SUCCESS_M = 0.005
_AXES = ("x", "y", "z", "rx", "ry", "rz")


def _vector6(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise InvalidShape(name, arr.shape, (6,))
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} must be finite, got {arr}")
    return arr


@dataclass(frozen=True)
class Approach:
    """The approach field of a force-controlled z axis (world): the damping acts on the
    velocity relative to ``v_ref = −min(h / τ, v_max)``, ``h`` the tip's height above the plane
    ``z = plane_z_m`` (zero below it).

    Attributes:
        plane_z_m: world height of the plane [m] (e.g. the base's surface).
        time_constant_s: τ [s], > 0.
        max_speed_m_s: v_max [m/s], ≥ 0.
    """

    plane_z_m: float
    time_constant_s: float = 0.1
    max_speed_m_s: float = 0.03


@dataclass
class Command:
    """What a 10 Hz policy sends to the 1 kHz controller.

    Attributes:
        target: target pose of the peg tip (world frame).
        stiffness: (6,) [N/m ×3, N·m/rad ×3], ≤ :data:`STIFFNESS_MAX`.
        integral_gain: (6,) K_I [N/(m·s) ×3, N·m/(rad·s) ×3], ≤ :data:`INTEGRAL_GAIN_MAX`
            (0 for PD).
        force_axes: (6,) bools, world axes [x, y, z, rx, ry, rz]: True = force controlled
            (hybrid selection), False = impedance.
        force_target: (6,) force / moment [N; N·m] the peg should apply on the environment on
            the force-controlled axes, world axes (e.g. ``(0, 0, -5, 0, 0, 0)`` pushes down).
        force_damping: (6,) damping [N·s/m; N·m·s/rad] of the force-controlled axes (sets
            the free-space speed ``≈ 1.5 |f*| / d`` before contact).
        friction_compensation: add the joint-friction feed-forward of the momentum observer
            (see :class:`InsertionSystem`). Off by default, so the PD / PID / variable-stiffness
            policies meet the friction the issue wants them to meet; the hybrid policy turns
            it on.
        approach: None, or the approach field of the force-controlled z axis toward a plane
            (:class:`Approach`; the peg tip's z damping acts on ``ż − v_ref(height)``, see
            :class:`~wbc.tasks.hybrid_force_position_task.HybridForcePositionTask`): the
            hybrid policy's landing brakes at 1 kHz as the tip nears the surface.
        decoupled_axes: (6,) bools, world axes: the peg-tip task's inertia shaping
            (:class:`~wbc.tasks.cartesian_impedance_task.CartesianImpedanceTask`): it commands
            ``J q̈ = Λ_d⁻¹ F``, ``Λ_d`` the task-space inertia with the cross terms of these
            axes zeroed, so a command on a decoupled axis (e.g. z) does not move the others
            through the arm's inertia coupling (at the hole ``Λ_xz`` ≈ -3.3 kg). None by
            default (``Λ⁻¹ F``, the torque law ``τ = Jᵀ F + h``); the hybrid policy decouples z.
    """

    target: pin.SE3
    stiffness: np.ndarray
    integral_gain: np.ndarray = field(default_factory=lambda: np.zeros(6))
    force_axes: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=bool))
    force_target: np.ndarray = field(default_factory=lambda: np.zeros(6))
    force_damping: np.ndarray = field(default_factory=lambda: np.full(6, FORCE_DAMPING))
    friction_compensation: bool = False
    decoupled_axes: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=bool))
    approach: Approach | None = None


@dataclass
class Observation:
    """What a policy sees at a 10 Hz step.

    Attributes:
        t: time since the episode start [s].
        position: peg-tip position (3,) [m], world.
        rotation: peg-tip orientation (3, 3), world from tip.
        velocity: peg-tip twist (6,) [m/s; rad/s], world-aligned.
        force: measured (noisy) force the peg applies on the environment (3,) [N], world.
        stiffness: stiffness applied now (6,) [N/m ×3, N·m/rad ×3].
        target: the task target now (world).
        goal: the insertion goal pose of the peg tip (world).
        moment: measured (noisy) moment the peg applies on the environment about the peg
            tip (3,) [N·m], world axes.
    """

    t: float
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    stiffness: np.ndarray
    target: pin.SE3
    goal: pin.SE3
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))


class InsertionSystem:
    """Panda + peg + hole, the 1 kHz QP controller, and the 10 Hz command interface.

    Args:
        clearance_mm: hole clearance, one of :data:`CLEARANCES_MM` (peg 25, 29 or 29.5 mm in
            the 30 mm hole), or ``scene`` instead.
        scene: a ready ``build_panda(...)`` scene (overrides ``clearance_mm``).
        plant_friction: joint friction and damping in the plant only (the realism of the
            issue: a PD at 200 N/m misses by centimetres).
        force_noise_std_n: standard deviation [N] of the wrist force reading, per axis.
        moment_noise_std_nm: standard deviation [N·m] of the wrist moment reading, per axis
            (its own generator: the force noise is the same with or without it).
        policy_period_s: command period [s] (10 Hz).
        control_period_s: controller period [s] (1 kHz).
        interpolation_s: time [s] over which a new command target is reached.
        stiffness_rate: max rate of the applied stiffness (6,) or scalar
            [N/(m·s) ×3, N·m/(rad·s) ×3] (default: 0 → max in 20 ms).
        integral_limit: bound of the impedance integral ``e_I`` (6,) [m·s ×3, rad·s ×3].
        posture_kp: posture task gain [1/s²] (level 2).
        observer_gain: bandwidth [1/s] of the friction observer (``Command.friction_compensation``;
            500: at 50 the ~20 ms lag at each friction reversal drifted the peg 0.5-1 mm
            sideways above the hole; 500 passes more of the 1 N force noise: pressing 10 N,
            within 1.8 N·m of the low-passed friction, 0.33 N·m at 50).
        friction_limit_nm: (7,) or scalar clip [N·m] of the friction feed-forward (default:
            :data:`NOMINAL_FRICTION_LIMIT_NM`, a fixed nominal bound; the controller does not
            read the plant's friction).
        seed: seed of the force noise.

    Raises:
        InvalidInput: unknown clearance, non-positive periods, or periods that are not whole
            multiples (the policy period must be a multiple of the control period).
    """

    def __init__(
        self,
        clearance_mm: float = 1.0,
        *,
        scene: Scene | None = None,
        plant_friction: bool = True,
        force_noise_std_n: float = 1.0,
        moment_noise_std_nm: float = 0.05,
        policy_period_s: float = 0.1,
        control_period_s: float = 0.001,
        interpolation_s: float = 0.1,
        stiffness_rate=(5e4, 5e4, 5e4, 2.5e3, 2.5e3, 2.5e3),
        integral_limit=(0.5, 0.5, 0.5, 0.2, 0.2, 0.2),
        posture_kp: float = 25.0,
        observer_gain: float = 500.0,
        friction_limit_nm=None,
        seed: int = 0,
    ):
        if scene is None:
            if float(clearance_mm) not in PEG_SIZE_FOR_CLEARANCE_MM:
                raise InvalidInput(
                    f"clearance_mm {clearance_mm!r} is not one of the scenes; valid choices: "
                    f"{sorted(PEG_SIZE_FOR_CLEARANCE_MM)} (or pass scene=build_panda(...))"
                )
            scene = build_panda(
                peg_size_mm=PEG_SIZE_FOR_CLEARANCE_MM[float(clearance_mm)],
                plant_friction=plant_friction,
            )
        if "peg_tip" not in scene.frames:
            raise InvalidInput("the scene has no peg: build it with build_panda(peg_size_mm=...)")
        if not (np.isfinite(force_noise_std_n) and force_noise_std_n >= 0):
            raise InvalidInput(f"force_noise_std_n must be >= 0 [N], got {force_noise_std_n!r}")
        if not (np.isfinite(moment_noise_std_nm) and moment_noise_std_nm >= 0):
            raise InvalidInput(
                f"moment_noise_std_nm must be >= 0 [N·m], got {moment_noise_std_nm!r}"
            )
        for name, value in (
            ("policy_period_s", policy_period_s),
            ("control_period_s", control_period_s),
            ("interpolation_s", interpolation_s),
        ):
            if not (np.isfinite(value) and value > 0):
                raise InvalidInput(f"{name} must be > 0 [s], got {value!r}")
        ratio = policy_period_s / control_period_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise InvalidInput(
                f"policy_period_s {policy_period_s} is not a whole multiple of control_period_s "
                f"{control_period_s}"
            )
        self.scene = scene
        self.params = scene.params
        self.clearance_mm = float(scene.params["clearance_mm"])
        self.policy_period_s = float(policy_period_s)
        self.control_period_s = float(control_period_s)
        self.ticks_per_step = int(round(ratio))
        self.interpolation_ticks = max(1, int(round(interpolation_s / control_period_s)))
        self.force_noise_std_n = float(force_noise_std_n)
        self.moment_noise_std_nm = float(moment_noise_std_nm)
        #: the filtered peak force averages the true force over this many ticks (10 ms)
        self.force_window_ticks = max(1, int(round(0.01 / control_period_s)))
        self.stiffness_rate = _vector6(stiffness_rate, "stiffness_rate")
        if np.any(self.stiffness_rate <= 0):
            raise InvalidInput(f"stiffness_rate must be > 0, got {self.stiffness_rate}")
        self.seed_noise(seed)
        nv = scene.robot.model.nv
        if friction_limit_nm is None:
            friction_limit_nm = NOMINAL_FRICTION_LIMIT_NM
        limit = np.broadcast_to(np.asarray(friction_limit_nm, dtype=float), (nv,)).copy()
        if not np.all(np.isfinite(limit) & (limit >= 0)):
            raise InvalidInput(f"friction_limit_nm must be finite and >= 0 [N·m], got {limit}")
        self.friction_limit_nm = limit
        self.observer = MomentumObserver(scene.robot.model, gain=observer_gain)

        self.hole_position = np.asarray(scene.params["hole_position_m"], dtype=float)
        self.surface_z = float(self.hole_position[2])
        self.insert_depth_m = scene.params["insert_depth_mm"] / 1000.0
        self.hole_half_m = scene.params["hole_size_mm"] / 2000.0
        self.base_half_m = self.hole_half_m + scene.params["hole_wall_mm"] / 1000.0
        self.peg_half_m = scene.params["peg_size_mm"] / 2000.0
        self.peg_mass_kg = float(scene.params["peg_mass_kg"])
        self._weight = np.array([0.0, 0.0, -self.peg_mass_kg * GRAVITY_M_S2])  # [N], world
        #: the policies' goal: aligned, ``GOAL_BELOW_SUCCESS_M`` deeper than the success depth
        #: (a spring stopped by friction a few mm short of its target must still count)
        hole_depth_m = scene.params["hole_depth_mm"] / 1000.0
        goal_depth_m = min(self.insert_depth_m + GOAL_BELOW_SUCCESS_M, hole_depth_m)
        self.goal = pin.SE3(
            HAND_DOWN_ROTATION, self.hole_position - np.array([0.0, 0.0, goal_depth_m])
        )
        self.q_home = np.asarray(scene.params["q_above_hole_rad"], dtype=float)

        self.plant = MujocoPlant(scene, control_period=control_period_s, seed=seed)
        self.controller = WholeBodyController(scene.robot, dt=control_period_s)
        impedance = CartesianImpedance.panda_insertion(
            STIFFNESS_MAX, integral_gain=0.0, integral_limit=integral_limit
        )
        self.task = HybridForcePositionTask(
            "peg_tip",
            "peg_tip",
            impedance=impedance,
            force_gain=0.5,
            force_integral_gain=5.0,
            force_damping=FORCE_DAMPING,
            force_integral_limit=0.4,
        )
        self.posture = PostureTask(
            "posture",
            scene.robot,
            kp=posture_kp,
            target=dict(zip(scene.robot.joint_names, self.q_home, strict=True)),
        )
        self.controller.add_task(self.task, level=1)
        self.controller.add_task(self.posture, level=2)
        self._site = self.plant.data.site(scene.sites["wrist_ft"])
        self._tip_site = self.plant.data.site(scene.sites["peg_tip"])  # true tip (outcome)
        self._peg_body = self.plant.data.body("peg")  # its centre of mass: the weight's lever
        self._tip_frame = scene.robot.frame_id("peg_tip")
        self._pdata = scene.robot.model.createData()
        self.reset()

    # ------------------------------------------------------------------ episode
    def seed_noise(self, seed: int | None) -> None:
        """Restart the force- and moment-noise generators (``None``: fresh entropy)."""
        self._rng = np.random.default_rng(seed)
        key = None if seed is None else [*np.atleast_1d(seed).tolist(), _MOMENT_STREAM]
        self._moment_rng = np.random.default_rng(key)

    def reset(self, q: np.ndarray | None = None) -> Observation:
        """Put the robot at rest at ``q`` [rad] (default: the home posture above the hole).

        The task target is the current tip pose, the stiffness the maximum, the integrals zero.
        """
        q = self.q_home if q is None else np.asarray(q, dtype=float)
        state = self.plant.reset(q)
        # no warm start carried over: an episode is reproducible bit for bit
        self.controller.reset_solver()
        self.t0 = state.t
        pose = self.tip_pose(state.q)
        self.stiffness = STIFFNESS_MAX.copy()
        self.task.set_stiffness(self.stiffness)
        self.task.impedance.set_integral_gain(0.0)
        self.task.set_position_axes(np.ones(6, dtype=bool))
        self.task.set_decoupled_axes(np.zeros(6, dtype=bool))
        self.task.set_target(pose)
        self.task.reset_force_integral()
        self.command = Command(pose, self.stiffness.copy())
        self._start_target = pose.copy()
        self._tick_in_command = self.interpolation_ticks
        self.peak_force_n = 0.0
        self.peak_force_filtered_n = 0.0
        self._force_window = np.zeros((self.force_window_ticks, 3))
        self._window_index = 0
        self.force_true = np.zeros(3)
        self.moment_true = np.zeros(3)
        self._measure_wrench(state.sensors)
        self.last_tau = np.zeros(self.scene.robot.na)
        self.friction_estimate = np.zeros(self.scene.robot.na)  # [N·m], 0 while off
        self._observing = False
        self.fallbacks = 0
        return self.observe()

    def reset_to_tip(self, position: np.ndarray, rotation: np.ndarray = HAND_DOWN_ROTATION):
        """Reset with the peg tip at ``position`` [m] and ``rotation`` (IK, seeded at home)."""
        q = solve_peg_tip_ik(
            self.scene, np.asarray(position, float), rotation=rotation, q_init=self.q_home
        )
        return self.reset(q)

    @property
    def time(self) -> float:
        """Time since the last reset [s]."""
        return self.plant.t - self.t0

    def tip_pose(self, q: np.ndarray | None = None) -> pin.SE3:
        """Peg-tip pose (world) at ``q`` (default: the measured configuration)."""
        q = self.plant.read().q if q is None else q
        model = self.scene.robot.model
        pin.framesForwardKinematics(model, self._pdata, q)
        return self._pdata.oMf[self._tip_frame].copy()

    def true_tip_pose(self) -> pin.SE3:
        """True peg-tip pose from the plant (world)."""
        site = self._tip_site
        return pin.SE3(site.xmat.reshape(3, 3).copy(), site.xpos.copy())

    def observe(self) -> Observation:
        """The observation a policy gets now."""
        state = self.plant.read()
        model = self.scene.robot.model
        pin.forwardKinematics(model, self._pdata, state.q, state.v)
        pin.updateFramePlacements(model, self._pdata)
        pose = self._pdata.oMf[self._tip_frame]
        twist = pin.getFrameVelocity(
            model, self._pdata, self._tip_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).vector
        return Observation(
            t=self.time,
            position=pose.translation.copy(),
            rotation=pose.rotation.copy(),
            velocity=twist.copy(),
            force=self.force_measured.copy(),
            moment=self.moment_measured.copy(),
            stiffness=self.stiffness.copy(),
            target=self.task.target.copy(),
            goal=self.goal.copy(),
        )

    # ------------------------------------------------------------------ commands
    def apply_command(self, command: Command) -> None:
        """Validate and take a new command; nothing changes on an error.

        Raises:
            InvalidInput, InvalidShape: a gain above its limit, negative, non-finite, or a
                target that is not a ``pin.SE3``.
        """
        if not isinstance(command.target, pin.SE3):
            raise InvalidInput(f"command target must be a pinocchio.SE3, got {command.target!r}")
        stiffness = bounded_gain(command.stiffness, 6, "stiffness", STIFFNESS_MAX)
        ki = bounded_gain(command.integral_gain, 6, "integral_gain", INTEGRAL_GAIN_MAX)
        axes = np.asarray(command.force_axes, dtype=bool)
        if axes.shape != (6,):
            raise InvalidShape("force_axes", axes.shape, (6,))
        force_target = _vector6(command.force_target, "force_target")
        force_damping = bounded_gain(command.force_damping, 6, "force_damping", None)
        decoupled = np.asarray(command.decoupled_axes, dtype=bool)
        if decoupled.shape != (6,):
            raise InvalidShape("decoupled_axes", decoupled.shape, (6,))
        if command.approach is not None and not isinstance(command.approach, Approach):
            raise InvalidInput(
                f"command approach must be an Approach or None, got {command.approach!r}"
            )
        if command.approach != self.command.approach:  # validates; the last check
            a = command.approach
            args = (None,) if a is None else (a.plane_z_m, a.time_constant_s, a.max_speed_m_s)
            self.task.set_approach(*args)
        new_target = not _same_pose(command.target, self.command.target)
        if new_target:
            self._start_target = self.task.target.copy()
            self._tick_in_command = 0
            self.task.impedance.reset()  # the integral restarts at each new target
        if not np.array_equal(ki, self.command.integral_gain):
            self.task.impedance.set_integral_gain(ki)
        if not np.array_equal(axes, self.command.force_axes):
            self.task.set_position_axes(~axes)
            self.task.reset_force_integral()
        self.task.set_force_target(force_target)
        self.task.force_damping = force_damping
        if not np.array_equal(decoupled, self.command.decoupled_axes):
            self.task.set_decoupled_axes(decoupled)
        self.command = Command(
            command.target.copy(),
            stiffness,
            ki,
            axes,
            force_target,
            force_damping,
            bool(command.friction_compensation),
            decoupled,
            command.approach,
        )

    def step(self, command: Command | None = None) -> Observation:
        """Apply ``command`` (if given), run one policy period of 1 kHz ticks, observe."""
        if command is not None:
            self.apply_command(command)
        for _ in range(self.ticks_per_step):
            self.tick()
        return self.observe()

    def tick(self) -> np.ndarray:
        """One 1 kHz control tick; returns the applied torque (7,) [N·m] (the QP torque plus the
        friction feed-forward when the command asks for it)."""
        state = self.plant.read()
        # target: straight line / geodesic from the previous target to the commanded one
        if self._tick_in_command < self.interpolation_ticks:
            self._tick_in_command += 1
            s = self._tick_in_command / self.interpolation_ticks
            self.task.set_target(
                interpolate_pose(self._start_target, self.command.target, s), new_target=False
            )
        # stiffness: rate-limited toward the command (no torque jump)
        step = self.stiffness_rate * self.control_period_s
        self.stiffness += np.clip(self.command.stiffness - self.stiffness, -step, step)
        self.task.set_stiffness(np.clip(self.stiffness, 0.0, STIFFNESS_MAX))
        self._measure_wrench(state.sensors)
        self.task.set_measured_wrench(np.r_[self.force_measured, self.moment_measured])
        result = self.controller.solve(state.q, state.v, state.t)
        self.fallbacks += int(result.fallback)
        tau = result.tau
        if self.command.friction_compensation:
            tau = self._compensate(state, tau)
        elif self._observing:
            self._observing = False
            self.friction_estimate = np.zeros_like(self.friction_estimate)
        self.plant.apply(tau)
        self.plant.step()
        self.last_tau = tau
        self.peak_force_n = max(self.peak_force_n, float(np.linalg.norm(self.force_true)))
        self._force_window[self._window_index] = self.force_true
        self._window_index = (self._window_index + 1) % self._force_window.shape[0]
        average = np.linalg.norm(self._force_window.mean(axis=0))
        self.peak_force_filtered_n = max(self.peak_force_filtered_n, float(average))
        return tau

    def _compensate(self, state, tau_qp: np.ndarray) -> np.ndarray:
        """The QP torque plus the friction feed-forward, within the effort limits."""
        if not self._observing:  # switched on now: the observer starts at rest, r = 0
            self.observer.reset(state.q, state.v)
            self._observing = True
        else:
            r = self.observer.update(
                state.q, state.v, self.last_tau + self._contact_torque, self.control_period_s
            )
            self.friction_estimate = np.clip(r, -self.friction_limit_nm, self.friction_limit_nm)
        # the wrench of the environment on the peg, about the tip (minus the measured one):
        # MuJoCo's sensor reads the contact of the state now, which acts over the next step
        jac = pin.computeFrameJacobian(
            self.scene.robot.model,
            self._pdata,
            state.q,
            self._tip_frame,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        self._contact_torque = -(jac.T @ np.r_[self.force_measured, self.moment_measured])
        limit = self.scene.robot.effort_limit
        return np.clip(tau_qp - self.friction_estimate, -limit, limit)

    def _measure_wrench(self, sensors: dict[str, np.ndarray]) -> None:
        """The wrench the peg applies on the environment (world axes), from the wrist sensor
        (the hand on the peg, site axes) and the peg's weight, quasi-static: the force and the
        moment about the peg tip, true (``force_true``, ``moment_true``) and noisy
        (``force_measured``, ``moment_measured``; each noise from its own generator)."""
        rotation = self._site.xmat.reshape(3, 3)
        tip = self._tip_site.xpos
        hand_force = rotation @ sensors["wrist_force"]
        self.force_true = hand_force + self._weight
        self.moment_true = (
            rotation @ sensors["wrist_torque"]
            + np.cross(self._site.xpos - tip, hand_force)
            + np.cross(self._peg_body.xipos - tip, self._weight)
        )
        self.force_measured = self.force_true.copy()
        if self.force_noise_std_n > 0.0:
            self.force_measured += self._rng.normal(0.0, self.force_noise_std_n, 3)
        self.moment_measured = self.moment_true.copy()
        if self.moment_noise_std_nm > 0.0:
            self.moment_measured += self._moment_rng.normal(0.0, self.moment_noise_std_nm, 3)

    # ------------------------------------------------------------------ outcome
    def insertion_depth(self) -> float:
        """Depth [m] of the true peg tip below the hole entrance (negative above it)."""
        return self.surface_z - float(self._tip_site.xpos[2])

    def lateral_error(self) -> float:
        """Horizontal distance [m] of the true peg tip from the hole axis."""
        tip = self._tip_site.xpos
        return float(np.hypot(tip[0] - self.hole_position[0], tip[1] - self.hole_position[1]))

    def is_inserted(self, goal_radius_m: float = 0.005) -> bool:
        """The true tip is at the insertion depth within ``goal_radius_m`` of the hole axis."""
        return bool(
            self.insertion_depth() >= self.insert_depth_m - 1e-4
            and self.lateral_error() <= goal_radius_m
        )


def interpolate_pose(start: pin.SE3, end: pin.SE3, s: float) -> pin.SE3:
    """Straight line in position, geodesic in rotation, ``s`` in [0, 1]."""
    position = (1.0 - s) * start.translation + s * end.translation
    rotation = start.rotation @ pin.exp3(s * pin.log3(start.rotation.T @ end.rotation))
    return pin.SE3(rotation, position)


def _same_pose(a: pin.SE3, b: pin.SE3, tol: float = 1e-9) -> bool:
    return bool(
        np.allclose(a.translation, b.translation, atol=tol, rtol=0)
        and np.allclose(a.rotation, b.rotation, atol=tol, rtol=0)
    )
