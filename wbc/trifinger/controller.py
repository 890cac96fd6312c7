"""The TriFinger grasp controller: one inverse-dynamics QP per tick.

Decision vector ``x = [q̈ (9); λ (3 per finger in contact)]``, λ the force of the object on
each fingertip (world frame). Always in the QP: the torque limits (±0.396 N·m), the joint
limits, and one position task per fingertip (``FrameTask.position``). In contact:

* **holistic grasp** (:attr:`GraspMode.QP`): each contact's force lies in its friction cone on
  the object face (inner pyramid, ``friction_mu``) with a normal force in
  ``[min_normal_force_N, max_normal_force_N]`` (force closure); an
  :class:`~wbc.tasks.ObjectWrenchTask` asks ``−G λ = w*`` with the object-level command

  .. math:: w^* = \\begin{bmatrix} m (a^* + g e_z) \\\\ I α^* \\end{bmatrix},\\quad
     a^* = a_{ref} + K_p e_p + K_d ė_p + K_i ∫ e_p,\\quad α^* = K_R e_R + K_ω ė_R + K_{Ri} ∫ e_R

  (``e_R`` the axis-angle orientation error), and a :class:`~wbc.tasks.SqueezeForceTask`
  sets the internal forces to ``squeeze_force_N`` per contact. The fingertip tasks keep the
  grasp shape: their references move with the object (``a_tip = a* + α* × r`` plus a PD on
  the tip's place on the object).
* **superposition baseline** (:attr:`GraspMode.SUPERPOSITION`): the original approach as fixed
  task references: each fingertip task tracks the tip's place on the object at the object's
  reference pose (PD ``sp_kp``, ``sp_kd``, plus the integral of the object position error,
  ``sp_ki``: a fingertip position PID) and a :class:`~wbc.tasks.ContactForceTask` fixes each
  contact force to a constant inward push ``sp_inward_force_N`` along the face normal. No
  object model, no gravity compensation of the object, no moments.

All tasks are on one priority level (weighted), so a tick is one QP.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from enum import Enum

import numpy as np
import pinocchio as pin

from wbc.contacts import PointContact
from wbc.control import PD
from wbc.controller import WholeBodyController
from wbc.errors import InvalidInput
from wbc.grasp import grasp_matrix
from wbc.pid import PID, ClippedIntegral, as_limit
from wbc.result import SolveResult
from wbc.tasks import (
    ContactForceTask,
    FrameTask,
    ObjectWrenchTask,
    SqueezeForceTask,
    TorqueTask,
)
from wbc.tasks.base import Task
from wbc.trifinger.grasp import is_elongated
from wbc.trifinger.hinge import swing_gains, swing_state

__all__ = [
    "GraspMode",
    "Gains",
    "TriFingerController",
    "GRAVITY_MPS2",
    "GraspCouplingTask",
    "cross",
]

GRAVITY_MPS2 = 9.81
#: lever arm [m] that scales the moment rows of the wrench task to force units
MOMENT_ARM_M = 0.03
#: daqp's iteration limit as the grasp QP's main solver (see :class:`TriFingerController`)
DAQP_ITER_LIMIT = 50


class GraspMode(Enum):
    """How the fingers hold and move the object."""

    QP = "qp"  #: holistic: contact forces in the QP, object wrench through the grasp matrix
    SUPERPOSITION = "superposition"  #: fingertip PID + constant inward force


@dataclass
class Gains:
    """Gains and thresholds of the controller and the primitives (all tunable).

    Units: stiffnesses of acceleration tasks [1/s²], dampings [1/s], integral gains [1/s³],
    forces [N].
    """

    tip_kp: float = 300.0  #: free fingertip motion [1/s²]
    tip_kd: float = 35.0  #: [1/s]
    hold_kp: float = 5.0  #: fingertip on its place on the object [1/s²]
    hold_kd: float = 10.0  #: [1/s]
    object_kp_xy: float = 80.0  #: object position [1/s²]
    object_kp_z: float = 100.0  #: [1/s²]
    object_kd_xy: float = 16.0  #: [1/s]
    object_kd_z: float = 18.0  #: [1/s]
    object_ki_xy: float = 60.0  #: [1/s³]
    object_ki_z: float = 80.0  #: [1/s³]
    object_integral_limit_ms: float = 0.01  #: bound of the error integral [m·s]
    rotation_kp: float = 500.0  #: object orientation [1/s²]
    rotation_kd: float = 40.0  #: [1/s]
    rotation_ki: float = 0.0  #: orientation error integral [1/s³] (level 4: see level4())
    rotation_integral_limit_rads: float = 0.05  #: bound of its integral [rad·s]
    #: the cuboid at level 4 once a third finger joins its two-finger grasp at the goal
    #: (:meth:`TriFingerController.add_finger`): the orientation integral, as the cube's at
    #: level 4 (L4 goal 9 held by three fingers stayed 13 deg off with the PD alone)
    joined_rotation_ki: float = 1000.0  #: [1/s³]
    joined_rotation_integral_limit_rads: float = 0.2  #: [rad·s]
    #: ... and the joined contact's minimum normal force [N]: its push turns the hung
    #: cuboid about the line through the other two, against gravity only (~1 mN·m: 0.04 N
    #: at L4 goal 9's push point); with the 0.3 N of min_normal_force_N the QP could not
    #: balance the moment and asked for ~100 rad/s² of every joint (goal 25: dropped)
    joined_min_normal_force_N: float = 0.02
    #: ... and, while three contacts hold, a tick the QP fails is solved again with this
    #: regularisation ε ‖x‖² (the core's ``retry_regularization``; the controller's own is
    #: 1e-6), or not (None). The three-contact grasp QP's Hessian reaches a condition number
    #: of ~2e14: the light cuboid's coupling rows weigh its contact forces at ~2e9 (1 mN of
    #: force is metres per second squared of fingertip acceleration), and daqp can cycle to
    #: its iteration limit on it (L4 goal 59 as its third finger joined: no solution, ten
    #: such ticks and a Reset); with 1e-4 it solves in 6 iterations. On the 60 L4 goals
    #: (evaluation / held-out / training), daqp's limit at 200, 0.0670 / 0.1870 / 0.1757 with
    #: 1e-4, 0.0778 / 0.2060 / 0.1791 without (goals 4 / 39 / 49 0.360 / 0.525 / 0.173 ->
    #: 0.124 / 0.166 / 0.012; 14 / 47 / 59 0.325 / 0.400 / 0.014 -> 0.347 / 0.445 / 0.062: on
    #: goal 59 every tick after the join fails and is solved again, and the grasp it keeps
    #: ends worse than the Reset did, which the FSM's ``joined_retry_limit_s`` now ends
    #: after 0.3 s); at DAQP_ITER_LIMIT 50 0.0670 / 0.1947 / 0.1764. The
    #: exact solution of the same QP (the Jacobi-scaled rescue,
    #: ``TriFingerController.rescue_joined``, the retry off) did worse: 0.0754 / 0.2349 on
    #: goals 0-39. As the regularisation of every tick while three hold, 1e-4 made the small
    #: orientation moments cost too much joint acceleration (1e-4 per (rad/s²)²): on goals
    #: 0-19 0.0727 (goal 0 held 28 deg off, 0.0000 -> 0.079; goal 4 0.043 -> 0.167)
    joined_retry_regularization: float | None = 1e-4
    min_normal_force_N: float = 0.3
    max_normal_force_N: float = 6.0
    squeeze_force_N: float = 1.5
    friction_mu: float = 0.75  #: friction coefficient of the cones in the QP (the plant has 0.8)
    touch_threshold_N: float = 0.1  #: fingertip sensor level that means contact
    wrench_weight: float = 1000.0
    squeeze_weight: float = 1.0
    tip_weight: float = 1.0
    coupling_weight: float = 1e4  #: grasp coupling rows [m/s²]
    hold_weight: float = 1e-3  #: fingertip tasks of the fingers in contact, once coupled
    sp_kp: float = 400.0  #: superposition: fingertip PID on the object error [1/s²]
    sp_ki: float = 600.0  #: [1/s³]
    sp_kd: float = 30.0  #: [1/s]
    sp_integral_limit_ms: float = 0.02  #: [m·s]
    sp_inward_force_N: float = 1.2
    object_speed_mps: float = 0.15  #: speed of the object reference trajectory
    tip_speed_mps: float = 0.4  #: speed of the free fingertip trajectories
    rotation_speed_radps: float = 1.5  #: speed of the orientation reference
    #: grasp QPs with :attr:`TriFingerController.torque_margin` on (off by default): a cost
    #: on each joint torque near its effort limit, weight torque_margin_weight · s² with s =
    #: (|τ|/τ_max − torque_margin_share) / (1 − torque_margin_share) from the last tick's
    #: torque, 0 below the share [1/(N·m)²; -]
    torque_margin_weight: float = 10.0
    torque_margin_share: float = 0.7

    @classmethod
    def level4(cls) -> Gains:
        """The defaults for level 4 (position and orientation goals).

        A held, turned cube sits still with a steady error of 1-2 cm and 15-20° under the
        level 1-3 gains: the plant needs ~0.2 N and ~0.01 N·m more than the QP's model of the
        grasp says (measured on L4 goal 0: the commanded wrench is realised by the QP's
        forces, the object does not move). So level 4 integrates the orientation error too
        and lets both integrals grow 10 times larger. Its turns are faster (2 rad/s, was
        1.5): two or three grasps must fit in the 15 s episode (three-grasp goals 6 and 13 ran
        out of time; 2.5 rad/s, or 2 rad/s with the object at 0.2 m/s, dropped the cube in
        single runs of goals 13 and 16).
        """
        return cls(
            rotation_ki=1000.0,
            rotation_integral_limit_rads=0.2,
            object_integral_limit_ms=0.1,
            rotation_speed_radps=2.0,
        )

    @classmethod
    def cuboid(cls, level: int = 1) -> Gains:
        """The defaults for the cuboid at levels 1-3 (16 g, a sixth of the cube's mass): the
        object error integral may grow 10 times larger (0.1 m·s). The position gains are
        accelerations, so the same error pushes the light cuboid with a sixth of the force:
        set down on the table at the goal it stayed 19 mm off (L1 goal 1), the integral
        capped at 0.01 N of push, less than the table's friction. The squeeze is 0.8 N (was
        1.5 N; its weight needs 0.1 N per finger at μ 0.75): held at a high goal near the
        arena edge (L3 goal 8, at y 0.126 m, z 0.097 m), the finger reaching out needs 0.89 of
        its first joint's torque limit to hold it statically with 1.5 N (its own weight takes
        0.24 of the 0.396 N·m; no two-finger placement at that yaw needed less than 0.83), the
        torques saturated on the way and the object dropped; 0.8 N: 0.727 -> 0.0058.

        At levels 1-3 the cuboid is carried at 0.10 m/s (the default is 0.15): carried 20 cm
        at 0.15 m/s (L1 goal 4), it swung 20-27 deg in the two-finger grasp as it came off the
        table and about the grasp line as it stopped, and the grasp failed as it was set down
        (0.118; 0.0008 at 0.10 m/s; at session 31's code that goal is held at 0.15 m/s too,
        0.00085, but the carry speed was not measured again). Level 4 keeps 0.15 m/s: its
        rolls and re-grasps need the time.

        At level 4 the free fingertip motions (Reset, Align, Lower, a nudge's approach) are
        0.6 m/s (the default is 0.4). Its episodes are short of time: the fresh goals
        300-339 in 30 s episodes end at 0.0615 (57.5 % success), in 15 s at 0.1229 (30 %),
        seven of them succeeding within 0.8 s after the 15 s. With 0.6 m/s, 300-339 /
        340-379 0.1229 / 0.0935 -> 0.0996 / 0.0972, and on the fresh goals 620-659 /
        660-699 (judged by a rule set before the run) 0.1326 / 0.1422 -> 0.1286 / 0.1308;
        0.8 m/s on 300-339: 0.1102; the turns at 2 rad/s (the cube's, was 1.5) on 300-339:
        0.1239.

        Raises:
            InvalidInput: a level not in 1-4.
        """
        if level not in (1, 2, 3, 4):
            raise InvalidInput(f"level must be 1, 2, 3 or 4, got {level!r}")
        level4 = level == 4
        return cls(
            object_integral_limit_ms=0.1,
            squeeze_force_N=0.8,
            object_speed_mps=cls.object_speed_mps if level4 else 0.10,
            tip_speed_mps=0.6 if level4 else cls.tip_speed_mps,
        )

    @classmethod
    def defaults(cls, level: int, elongated: bool = False) -> Gains:
        """The gains :class:`~wbc.trifinger.fsm.TriFingerSystem` uses when given none: the
        cuboid's (``elongated``, :meth:`cuboid`) at every level, else :meth:`level4` at level
        4 and the class defaults at levels 1-3.

        Raises:
            InvalidInput: a level not in 1-4.
        """
        if level not in (1, 2, 3, 4):
            raise InvalidInput(f"level must be 1, 2, 3 or 4, got {level!r}")
        if elongated:
            return cls.cuboid(level)
        return cls.level4() if level == 4 else cls()

    def replace(self, **changes: float) -> Gains:
        """A copy with some values changed (unknown names raise, listing the valid ones)."""
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise InvalidInput(f"unknown gains {bad}; valid names: {sorted(names)}")
        return Gains(**{**asdict(self), **changes})


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` of two (3,) vectors (np.cross is slow on single vectors)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _set_tip_target(task: FrameTask, position, velocity=None, acceleration=None) -> None:
    """Move a position task's target (3,) [m] with velocity [m/s] and acceleration [m/s²].

    Writes the task's public target attributes in place (the PD task controller has no state
    to reset): ``FrameTask.set_position_target`` costs ~30 µs a call.
    """
    task.target.translation = position
    task.target_velocity[:3] = 0.0 if velocity is None else velocity
    task.target_acceleration[:3] = 0.0 if acceleration is None else acceleration


class GraspCouplingTask(Task):
    """The fingertips ride on the free object: their contact points accelerate with it.

    With the object's inverse mass ``W⁻¹ = diag(I₃/m, I_w⁻¹)`` and the forces on it ``−G λ``,
    the object acceleration is ``[a; α] = −W⁻¹ G λ + [−g e_z; −I_w⁻¹ (ω × I_w ω)]`` and each
    contact point moves as ``a + α × r_i + ω × (ω × r_i)``, i.e. ``Gᵀ [a; α] + ω × (ω × r_i)``.
    Rows (3 per contact, m/s²), linear in ``x = [q̈; λ]``:

    .. math:: J_c q̈ + Gᵀ W⁻¹ G λ = −J̇_c v + Gᵀ [−g e_z; −I_w⁻¹(ω × I_w ω)] + ω × (ω × r)

    So the contact forces the QP chooses are the ones the plant will produce (rigid grasp, no
    slip, object off the table), and a wrench task on λ is realised as commanded.

    Args:
        contacts: the point contacts on the object (with ``surface_offset``).
        mass: object mass [kg]; inertia: (3, 3) body-frame inertia [kg m²].
    """

    unit = "m/s²"

    def __init__(self, name, contacts, mass: float, inertia: np.ndarray, *, weight=1.0):
        self.contacts = list(contacts)
        super().__init__(name, 3 * len(self.contacts), weight=weight)
        self.mass = float(mass)
        self.inertia = np.asarray(inertia, dtype=float)
        self.center = np.zeros(3)
        self.rotation = np.eye(3)
        self.omega = np.zeros(3)
        self._inertia_inv = np.linalg.inv(self.inertia)
        self._Winv = np.zeros((6, 6))
        self._Winv[:3, :3] = np.eye(3) / self.mass
        self._bias = np.zeros(6)
        self._bias[2] = -GRAVITY_MPS2

    def set_object_state(self, center, rotation, angular_velocity) -> None:
        """Object centre (3,) [m], rotation (3, 3) and angular velocity (3,) [rad/s] (world)."""
        self.center, self.rotation, self.omega = center, rotation, angular_velocity

    def check(self, layout) -> None:
        names = [c.name for c in layout.contacts]
        self._rows = np.concatenate(
            [np.arange(3 * names.index(c.name), 3 * names.index(c.name) + 3) for c in self.contacts]
        )
        self._cols = np.concatenate(
            [
                np.arange(layout.force_slice(c.name).start, layout.force_slice(c.name).stop)
                for c in self.contacts
            ]
        )

    def fill(self, ctx, A, b) -> None:
        state, nv = ctx.state, ctx.layout.nv
        points = np.array([c.position(state) for c in self.contacts])
        G = grasp_matrix(points, self.center)
        R, w = self.rotation, self.omega
        inv_w = R @ self._inertia_inv @ R.T
        Winv = self._Winv
        Winv[3:, 3:] = inv_w
        A[:, nv:] = 0.0
        A[:, :nv] = ctx.contact_jacobian[self._rows]
        A[:, self._cols] = G.T @ Winv @ G
        self._bias[3:] = -inv_w @ cross(w, R @ (self.inertia @ (R.T @ w)))
        r = points - self.center
        # ω × (ω × r) = ω (ω·r) − r |ω|²
        centripetal = np.outer(r @ w, w) - r * (w @ w)
        b[:] = G.T @ self._bias + centripetal.reshape(-1) - ctx.contact_drift[self._rows]


class TriFingerController:
    """Fingertip tasks, fingertip contacts and the object wrench of the TriFinger, in one QP.

    Args:
        scene: the TriFinger scene (``build_trifinger``).
        mode: :class:`GraspMode`.
        gains: :class:`Gains`.
        dt: control period [s].
        solver: the QP solver (:class:`~wbc.controller.WholeBodyController` names); default
            ``"proxsuite"`` for a cube and ``"daqp"`` for an elongated object (a cuboid): the
            two-finger grasp QP stops proxsuite at its iteration limit on every tick of Goal
            (warm, then again cold) before the daqp backup solves it, 9-17 ms per tick
            instead of ~0.3 ms. Why (cuboid L1 goal 0, QPs caught with proxsuite forced):
            in Goal only the 1e-4 regulariser fixes the two grasping fingers' joint
            accelerations while the object-wrench task weighs the forces at ~2.5e8, so the
            Hessian's condition number is ~1e13 (the cube's: ~2e9). proxsuite's dual
            residual then stalls at ~5e-3 (1e-10 of |g|, above the 1e-5 it must reach),
            with daqp's objective to 3e-11; looser ``eps_rel`` is either as slow (1e-8: 313
            iterations) or 0.1 N off (1e-7). The active-set daqp solves the small dense QP
            exactly. With daqp as the main solver there is no backup: a tick daqp fails gets
            the safe torque, and _FALLBACK_TICKS of them in a row a Reset. The proxqp backup
            it had before made the cuboid's episodes unrepeatable: on the same ill-conditioned
            QP (~1e14) proxsuite's last bits depend on the memory alignment of its arrays
            (Eigen's SIMD sums in another order), so the same goal gave different torques
            from one process to the next (level 4 goal 2: 0.035 to 0.060). Without the backup
            goal 2 gives one torque hash under any PYTHONHASHSEED, at cost 0.017; with
            quadprog as the backup (repeatable, exact) it is 0.449, a drop, as with the rescue.
        rescue: the core's Jacobi-scaled rescue solve when both solvers fail (default off).
            Near 1e14 (a grasp going bad: a finger sliding off a face) daqp and proxqp both
            fail; the QP is still feasible, and the rescue solves it exactly. But on the
            cuboid the safe fallback torque, and the Reset that _FALLBACK_TICKS of it in a
            row trigger, did better than carrying on with the exact solution: level 4 on 20
            goals, the same code otherwise, mean 0.099 without the rescue, 0.144 with it (of
            the 7 goals with such ticks, two better, 0.10 -> 0.08 and 0.27 -> 0.11, five
            worse, two of them 0.06 -> 0.45 and 0.07 -> 0.64 after drops); level 3 goal 9
            0.001 without, 0.127 with it.

    Use: each tick set the references with :meth:`set_free_targets` (no contact) or
    :meth:`set_grasp_references` (after :meth:`grasp`), then :meth:`solve`.
    """

    def __init__(
        self,
        scene,
        mode: GraspMode = GraspMode.QP,
        gains: Gains | None = None,
        *,
        dt: float = 0.001,
        solver: str | None = None,
        rescue: bool = False,
    ):
        if not isinstance(mode, GraspMode):
            raise InvalidInput(
                f"mode must be a GraspMode, one of {[m.value for m in GraspMode]}, got {mode!r}"
            )
        self.scene = scene
        self.robot = scene.robot
        self.mode = mode
        self.gains = gains if gains is not None else Gains()
        self.dt = float(dt)
        obj = scene.objects.get("object")
        if obj is None:
            raise InvalidInput("the scene has no object (build_trifinger(object='none'))")
        self.object_mass = float(scene.params[f"{obj}_mass_kg"])
        self.object_inertia = np.diag(scene.params[f"{obj}_inertia_kgm2"])
        self.object_half_sizes = 0.5 * np.array(scene.params[f"{obj}_size_m"])
        self.tip_radius = float(scene.params["tip_radius_m"])
        self.frames = [scene.frames[f"fingertip{i}"] for i in range(3)]
        half = self.object_half_sizes
        if solver is None:
            solver = "daqp" if is_elongated(half) else "proxsuite"
        # the backup solver behind the main one; daqp (the cuboid) has none (see ``solver``)
        backup = {"daqp": None, "proxsuite": "daqp"}.get(solver, "proxqp")
        # daqp solved the grasp QPs in at most 10 iterations (L4 cuboid goals 45 / 49 / 50 /
        # 59, ~44,000 solves); on a QP it cannot solve it cycles to its default limit of 10000,
        # ~30-50 ms a tick. DAQP_ITER_LIMIT (50) fails those ticks in ~0.3 ms, and bounds the
        # regularised retry that follows them while three fingers hold (the core gives the
        # retry the main daqp's options). On goal 59, whose every tick after the join is
        # retried, those ticks' solves take 0.48 ms median and 0.76 ms p99 at 50, 1.05 /
        # 1.77 ms at 200 (benchmarks/bench_cuboid_retry.py); with the retry at 10000 one
        # goal-49 retry cycled for 46 ms. The limit is not quite neutral: 50 against 200 (the retry at
        # 10000) changed two of the 60 L4 goals, held-out 39 0.166 -> 0.319 (a failure 42 ms
        # earlier after its join) and training 47 0.445 -> 0.459
        options = {"iter_limit": DAQP_ITER_LIMIT} if solver == "daqp" else None
        # torque limits: model effort limits. The safe fallback torque keeps the core's joint
        # damping (1.0 N·m·s/rad), which is unstable on the fingers: applied from the last
        # velocity over a 1 ms tick it reverses a joint, growing, when b·dt/I > 2, and the
        # fingers' smallest joint-space inertia is ~3.8e-4 kg·m² (b·dt/I = 2.6): on a run of
        # failed ticks the torques flip between the limits each tick (L4 cuboid goal 14),
        # which holds the fingers where they are. A stable 0.05 let them go instead: with it
        # (the three-finger hold on, and back to two fingers on a run of failed ticks while
        # three held) the 40 L4 cuboid goals 0-39 gave 0.0708 / 0.1989
        # against 0.0611 / 0.1803 (goals 1 / 4 / 25 / 26 0.016 / 0.043 / 0.052 / 0.260 ->
        # 0.173 / 0.139 / 0.162 / 0.493). A fallback that holds the grasp is not built yet
        self.wbc = WholeBodyController(
            self.robot,
            dt=dt,
            solver=solver,
            solver_options=options,
            backup_solver=backup,
            rescue_solver="daqp" if rescue else None,
        )
        self.solver = solver
        self._rescue = "daqp" if rescue else None  # the rescue of every new grasp
        #: a finger joined by :meth:`add_finger` turns the Jacobi-scaled daqp rescue on until
        #: the next :meth:`release` (default off). The three-contact cuboid grasp QP reaches a
        #: condition number of ~4e16 (L4 goal 4 as the third contact joined), which daqp
        #: fails and the rescue solves; but as with the rescue on everywhere (see
        #: ``rescue``), carrying on with those solutions did worse than the safe torque and
        #: the Reset: on L4 cuboid goals 0-39 0.0915 / 0.2042 with it, 0.0611 / 0.1803
        #: without (goals 4 / 25 / 30 0.043 / 0.052 / 0.067 -> 0.637 / 0.363 / 0.185).
        #: Measured again once the join's tasks started from the tick's references (the
        #: join tick's QP had been ~3e18 before): 0.0754 / 0.2349 with it and the retry off,
        #: 0.0778 / 0.2060 with neither, 0.0670 / 0.1870 with the regularised retry
        #: (``Gains.joined_retry_regularization``, the default)
        self.rescue_joined = False
        #: the wrench task's moment rows about the object's body axes, weighted by m / I_i
        #: (angular against linear acceleration); False: world axes at MOMENT_ARM_M. Off:
        #: the cuboid's QP realised a moment about its long axis of the wrong sign as L1 goal
        #: 198 tipped over its bottom edge at the lift (+0.17 mN·m for -0.03 asked; 14x
        #: that weight about that axis: 0.059 -> 0.0018), but on the fresh goals 200-239 L1-3
        #: went 0.0027 / 0.0006 / 0.0059 -> 0.0079 / 0.0016 / 0.0121 and L4 on 180-219
        #: 0.1966 -> 0.2419
        self.inertia_moment_weights = False
        g = self.gains
        self.tip_tasks = [
            FrameTask.position(f"tip{i}", frame, kp=g.tip_kp, kd=g.tip_kd, weight=g.tip_weight)
            for i, frame in enumerate(self.frames)
        ]
        for task in self.tip_tasks:
            self.wbc.add_task(task, level=1)
        self.contacts = [
            PointContact(
                f"contact{i}",
                frame,
                mu=g.friction_mu,
                min_normal_force=g.min_normal_force_N,
                max_normal_force=g.max_normal_force_N,
                friction_facets=8,
                surface_offset=self.tip_radius,
                rigid=False,
            )
            for i, frame in enumerate(self.frames)
        ]
        self.fingers: tuple[int, ...] = ()
        self._force_tasks: list = []
        self.wrench_task: ObjectWrenchTask | None = None
        self.squeeze_task: SqueezeForceTask | None = None
        self.coupling_task: GraspCouplingTask | None = None
        self.object_pid = PID(
            np.array([g.object_kp_xy, g.object_kp_xy, g.object_kp_z]),
            np.array([g.object_ki_xy, g.object_ki_xy, g.object_ki_z]),
            np.array([g.object_kd_xy, g.object_kd_xy, g.object_kd_z]),
            dim=3,
            integral_limit=g.object_integral_limit_ms,
        )
        self.sp_integral = ClippedIntegral(3, g.sp_integral_limit_ms)
        self.rotation_integral = ClippedIntegral(3, g.rotation_integral_limit_rads)
        #: the orientation integral gain now [1/s³]: ``gains.rotation_ki``, or the joined
        #: value once :meth:`add_finger` added a finger (until the next :meth:`grasp`)
        self.rotation_ki = g.rotation_ki
        #: two fingers: drop the orientation command about the line through the contacts,
        #: which two point contacts cannot realise (the FSM sets it for the cuboid; default off)
        self.hinge_free = False
        #: with hinge_free and two fingers: damp the object's swing about the line through
        #: them with the force across the line (:func:`~wbc.trifinger.hinge.swing_gains`;
        #: needs an estimate whose angular velocity has the swing's rate; default off)
        self.swing_damping = False
        #: ... and while it damps, the wrench task does not ask for a moment about the
        #: hinge line (:meth:`_free_swing_moment`). Off by default. With it the QP realises
        #: the damping force: fresh L4 goal 509, hung at the goal from a 31 mm swing length,
        #: 23 deg peak to peak over 0.5-1.5 s without it, 0.9 deg with it (the QP's force
        #: across the line +30 mN for +16 asked, with it +22 for +18). But on the fresh L4
        #: goals 300-339 / 340-379 (session 31) 0.1229 / 0.0935 without it, 0.1353 / 0.1082
        #: with it (goals 314 / 352 / 359 0.144 / 0.001 / 0.082 -> 0.63 / 0.33 / 0.34, drops
        #: after QP failures); only while no nudge is on 0.1198 / 0.0964, the row at a tenth
        #: of its weight 0.1291 / 0.1193; levels 1-3 not measured with it
        self.swing_free_moment = False
        #: the last swing state (:func:`~wbc.trifinger.hinge.swing_state`) and gains, or None
        self.swing: tuple | None = None
        #: the swing angle the damping regulates to: θ low-passed with this time constant [s]
        #: (the contacts' patches hold the hung cuboid at rest up to ~15 deg off straight
        #: down, L4 goal 0; regulated to straight down, it was pushed there all the time);
        #: None: straight down
        self.swing_rest_filter_s: float | None = 1.0
        self._swing_rest: tuple[float, float] | None = None  # (θ [rad], t [s])
        #: the last commanded object wrench [N; N·m] (world, about the object centre)
        self.wrench_command = np.zeros(6)
        #: QP grasps: a torque cost that grows as a joint nears its effort limit
        #: (``gains.torque_margin_weight`` / ``torque_margin_share``; default off). For the
        #: cuboid, whose fingers hold it far from their bases: at a torque limit the QP cannot
        #: realise the object wrench (at level 4, 6 of the 20 goals of 60-99 above 0.1 spent
        #: over 5 % of their hold with a joint at its limit). Measured at level 4 on goals
        #: 60-99 (threshold a gain of 0.03): weight 10 from 0.7 of the limit 0.1685 -> 0.1630
        #: (paired -0.006 +- 0.015; 60-79 -0.029, 80-99 +0.018), weight 100 from 0.6
        #: 0.2044 (+0.036 +- 0.019). The episodes are chaotic here: goal 62 ended at 0.076
        #: or 0.439 with the same cost and initial weights of 1e-12 or 0
        self.torque_margin = False
        self.torque_task: TorqueTask | None = None
        self._last_tau: np.ndarray | None = None
        self._set_tip_gains(g.tip_kp, g.tip_kd)

    # ------------------------------------------------------------------ structure
    def _set_tip_gains(self, kp: float, kd: float) -> None:
        for task in self.tip_tasks:
            task.controller = PD(kp, kd, dim=3)

    def release(self) -> None:
        """Remove every contact and force task (free fingertip motion); the rescue solver as
        built (``rescue``), no regularised retry."""
        self.wbc.set_rescue_solver(self._rescue)
        self.wbc.set_retry_regularization(None)
        for task in self._force_tasks:
            self.wbc.remove_task(task.name)
        self._force_tasks = []
        self.wrench_task = self.squeeze_task = self.coupling_task = None
        self.torque_task = None
        for task in self.tip_tasks:
            task.set_weight(self.gains.tip_weight)
        for i in self.fingers:
            self.wbc.remove_contact(self.contacts[i].name)
        self.fingers = ()
        self._set_tip_gains(self.gains.tip_kp, self.gains.tip_kd)

    def grasp(
        self, fingers: tuple[int, ...], normals_world: np.ndarray, *, keep_integrals: bool = False
    ) -> None:
        """Activate the contacts of ``fingers`` with outward face normals (n, 3) (world).
        The error integrals of the object command start from zero unless ``keep_integrals``.

        Raises:
            InvalidInput: ``gains.torque_margin_share`` not in [0, 1) (nothing changed).
        """
        g = self.gains
        if not 0.0 <= g.torque_margin_share < 1.0:
            raise InvalidInput(
                "gains.torque_margin_share must be in [0, 1) (a share of the effort limits), "
                f"got {g.torque_margin_share!r}"
            )
        self.release()
        for i, n in zip(fingers, normals_world, strict=True):
            self.contacts[i].set_normal(n)
            self.contacts[i].min_normal_force = g.min_normal_force_N
            self.wbc.add_contact(self.contacts[i])
        self.fingers = tuple(fingers)
        names = [self.contacts[i].name for i in fingers]
        if self.mode is GraspMode.QP:
            if self.inertia_moment_weights:
                # moments about the body axes, each weighed as its angular acceleration is
                # against the linear one: m / I_i (the cube's m / I is 1424 m⁻², near
                # MOMENT_ARM_M⁻² = 1111; the cuboid's about its long axis 14950)
                moment = self.object_mass / np.diag(self.object_inertia)
            else:  # moments weighted as forces at a lever arm of MOMENT_ARM_M
                moment = np.full(3, MOMENT_ARM_M**-2)
            weight = g.wrench_weight * np.r_[np.ones(3), moment]
            self.wrench_task = ObjectWrenchTask("object_wrench", names, weight=weight)
            self._wrench_weight = weight
            self.squeeze_task = SqueezeForceTask(
                "squeeze", names, normal_force=g.squeeze_force_N, weight=g.squeeze_weight
            )
            self._force_tasks = [self.wrench_task, self.squeeze_task]
            if self.torque_margin and g.torque_margin_weight > 0.0:
                # weights from the last tick's torques, set in solve()
                self.torque_task = TorqueTask(
                    "torque_margin", self.robot, weight=np.zeros(self.robot.na)
                )
                self._force_tasks.append(self.torque_task)
        else:
            self._force_tasks = [
                ContactForceTask(f"push{i}", n) for i, n in zip(fingers, names, strict=True)
            ]
        for task in self._force_tasks:
            self.wbc.add_task(task, level=1)
        if not keep_integrals:
            self.object_pid.reset()
            self.sp_integral.reset()
            self.rotation_integral = ClippedIntegral(3, g.rotation_integral_limit_rads)
            self.rotation_ki = g.rotation_ki
        if self.mode is GraspMode.QP:
            self._set_tip_gains(g.hold_kp, g.hold_kd)
        else:
            self._set_tip_gains(g.sp_kp, g.sp_kd)

    def add_finger(self, finger: int, normal_world: np.ndarray) -> None:
        """Add ``finger``'s contact (outward face normal (3,), world) to the grasp now on,
        keeping the others' normals, the error integrals and the coupling; the orientation
        integral takes ``gains.joined_rotation_ki`` and its bound, the new contact's minimum
        normal force is ``gains.joined_min_normal_force_N`` and a failed QP is solved again
        with ``gains.joined_retry_regularization`` (until the next grasp or release).

        Raises:
            InvalidInput: no grasp is on, or ``finger`` is not 0, 1 or 2, or already in it.
        """
        if not self.fingers:
            raise InvalidInput("add_finger needs a grasp to add to (call grasp() first)")
        if finger not in (0, 1, 2) or finger in self.fingers:
            raise InvalidInput(
                f"finger must be one of 0, 1, 2 not in the grasp {self.fingers}, got {finger!r}"
            )
        normals = [self.contacts[i].normal for i in self.fingers] + [normal_world]
        old_wrench, old_squeeze, old_coupling = (
            self.wrench_task,
            self.squeeze_task,
            self.coupling_task,
        )
        self.grasp(self.fingers + (finger,), np.array(normals), keep_integrals=True)
        if old_coupling is not None:
            self.couple()
        # the new tasks start from this tick's references (the object centre, its state and
        # the wrench command): the finger joins after set_grasp_references, and built fresh
        # they sat at the world origin with a zero wrench for the tick it joined (L4 cuboid
        # goal 59: levers of ~0.15 m, a Hessian of condition ~3e18, daqp failed that tick)
        if old_wrench is not None and self.wrench_task is not None:
            self.wrench_task.set_object_center(old_wrench.center)
            self.wrench_task.set_target(old_wrench.target)
            self.wrench_task.set_moment_axes(old_wrench.moment_axes)
        if old_squeeze is not None and self.squeeze_task is not None:
            self.squeeze_task.set_object_center(old_squeeze.center)
        if old_coupling is not None and self.coupling_task is not None:
            self.coupling_task.set_object_state(
                old_coupling.center, old_coupling.rotation, old_coupling.omega
            )
        g = self.gains
        if self.rescue_joined:
            self.wbc.set_rescue_solver("daqp")
        self.contacts[finger].min_normal_force = g.joined_min_normal_force_N
        self.wbc.set_retry_regularization(g.joined_retry_regularization)
        self.rotation_ki = g.joined_rotation_ki
        self.rotation_integral.limit = as_limit(
            g.joined_rotation_integral_limit_rads, 3, "joined_rotation_integral_limit_rads"
        )

    def couple(self) -> None:
        """The object is held (QP mode): add the :class:`GraspCouplingTask`; the fingertip
        tasks of the fingers in contact drop to ``hold_weight`` (the coupling moves them)."""
        if self.mode is not GraspMode.QP or self.coupling_task is not None:
            return
        g = self.gains
        self.coupling_task = GraspCouplingTask(
            "coupling",
            [self.contacts[i] for i in self.fingers],
            self.object_mass,
            self.object_inertia,
            weight=g.coupling_weight,
        )
        self._force_tasks.append(self.coupling_task)
        self.wbc.add_task(self.coupling_task, level=1)
        for i in self.fingers:
            self.tip_tasks[i].set_weight(g.hold_weight)

    # ------------------------------------------------------------------ references
    def set_free_targets(self, positions, velocities=None, accelerations=None, fingers=None):
        """Fingertip position targets (3, 3) [m] (and velocities [m/s], accelerations [m/s²])."""
        fingers = range(3) if fingers is None else fingers
        for i in fingers:
            _set_tip_target(
                self.tip_tasks[i],
                positions[i],
                None if velocities is None else velocities[i],
                None if accelerations is None else accelerations[i],
            )

    def object_wrench(
        self,
        t: float,
        estimate,
        reference,
        free_axis: np.ndarray | None = None,
        swing: tuple | None = None,
    ) -> np.ndarray:
        """The holistic object command ``w*`` (6,) [N; N·m] and the object accelerations.

        Args:
            t: time [s].
            estimate: object estimate with ``position``, ``rotation``, ``velocity``,
                ``angular_velocity``.
            reference: object reference with ``position``, ``velocity``, ``acceleration``,
                ``rotation``, ``angular_velocity``.
            free_axis: (3,) unit world axis about which the orientation is not controlled
                (the line through two point contacts): its parts of the orientation error
                (before the integral), the angular velocity error and the moment are
                dropped. None: all three axes.
            swing: ``(u, θ, θ̇, K)``: the swing about the hinge line
                (:func:`~wbc.trifinger.hinge.swing_state`) and its gains
                (:func:`~wbc.trifinger.hinge.swing_gains`); the command across the line
                along u becomes ``−K [x, ẋ, θ, θ̇] / m`` plus the reference acceleration
                and the integral (K[0] = m kp: the PD's stiffness is kept). None: the PID.
        """
        g = self.gains
        e_p = reference.position - estimate.position
        e_v = reference.velocity - estimate.velocity
        acc = self.object_pid(t, e_p, e_v, reference.acceleration)
        if swing is not None:
            u, theta, theta_rate, K = swing
            rate_u = -float(e_v @ u)  # the centre's velocity across the line, relative
            m = self.object_mass
            extra = (K[1] - m * g.object_kd_xy) * rate_u + K[2] * theta + K[3] * theta_rate
            acc = acc - (extra / m) * u
        e_r = pin.log3(reference.rotation @ estimate.rotation.T)
        e_w = reference.angular_velocity - estimate.angular_velocity
        if free_axis is not None:
            e_r = e_r - (e_r @ free_axis) * free_axis
            e_w = e_w - (e_w @ free_axis) * free_axis
        alpha = g.rotation_kp * e_r + g.rotation_kd * e_w
        if self.rotation_ki > 0.0:
            alpha += self.rotation_ki * self.rotation_integral.update(t, e_r)
        wrench = np.empty(6)
        wrench[:3] = self.object_mass * acc
        wrench[2] += self.object_mass * GRAVITY_MPS2
        wrench[3:] = self.object_inertia_world(estimate.rotation) @ alpha
        if free_axis is not None:
            alpha = alpha - (alpha @ free_axis) * free_axis
            # dropped about the axis through the centre. Two point forces realise a moment
            # about the centre along the line of ((p − c) × F)·d (p on the line), so when the
            # line is off the centre this command is not quite realisable and the QP's
            # compromise bends the moment across the line too (cuboid level 4 goal 4 at the
            # hold: [0, 0.41, 0.40] mN·m asked, [-0.02, -0.09, -0.19] realised). Dropping it
            # about the line itself instead was measured on the 20 level-4 goals: mean 0.0698
            # (0.0700 with it only at the final hold) against 0.0680; not used
            wrench[3:] -= (wrench[3:] @ free_axis) * free_axis
        return wrench, acc, alpha

    def _swing_feedback(self, t: float, estimate, line: np.ndarray) -> tuple | None:
        """``swing`` of :meth:`object_wrench` for the object hung from the line through
        ``line`` (2, 3) [m] (None where :func:`~wbc.trifinger.hinge.swing_state` is): θ from
        its rest angle (:attr:`swing_rest_filter_s`). Sets :attr:`swing`."""
        state = swing_state(estimate.position, line, estimate.angular_velocity, GRAVITY_MPS2)
        if state is None:
            return None
        u, theta, theta_rate, length, d, g_across = state
        rest = 0.0  # straight down
        if self.swing_rest_filter_s is not None:
            rest, t_rest = (theta, t) if self._swing_rest is None else self._swing_rest
            rest += min(1.0, (t - t_rest) / self.swing_rest_filter_s) * (theta - rest)
            self._swing_rest = (rest, t)
        inertia = float(d @ self.object_inertia_world(estimate.rotation) @ d)
        g = self.gains
        K = swing_gains(self.object_mass, inertia, length, g_across, g.object_kp_xy, g.object_kd_xy)
        self.swing = state + (K,)
        return u, theta - rest, theta_rate, K

    def _free_swing_moment(self, line: np.ndarray | None) -> None:
        """With the swing damped: the wrench task's moment rows in axes whose first is the
        hinge ``line`` (unit (3,), world), that row unweighted, so the force across the line
        that damps the swing is not traded against a moment about the line (with the tips
        on the line that moment is set by the total force; asked to be zero it pins the
        total force through the centre). None: world axes, every row weighted again."""
        task = self.wrench_task
        if task is None:
            return
        if line is None:
            if task.moment_axes is not None:
                task.set_moment_axes(None)
                task.set_weight(self._wrench_weight)
            return
        a = np.cross(line, np.eye(3)[int(np.argmin(np.abs(line)))])
        a /= np.linalg.norm(a)
        task.set_moment_axes(np.column_stack([line, a, np.cross(line, a)]))
        weight = self._wrench_weight.copy()
        weight[3] = 0.0
        task.set_weight(weight)

    def object_inertia_world(self, rotation: np.ndarray) -> np.ndarray:
        return rotation @ self.object_inertia @ rotation.T

    def set_grasp_references(
        self, t: float, estimate, reference, tips_world, normals_world, line_points=None
    ):
        """References of one tick in contact.

        Args:
            t: time [s].
            estimate: the object estimate (see :meth:`object_wrench`).
            reference: the object reference (see :meth:`object_wrench`).
            tips_world: (n, 3) where the fingers in contact belong on the object [m].
            normals_world: (n, 3) outward face normals at those places.
            line_points: (2, 3) where the two fingertips are [m], for the line the object
                swings about (:attr:`swing_damping`); default ``tips_world``.
        """
        self.set_normals(normals_world)
        r = tips_world - estimate.position
        if self.mode is GraspMode.QP:
            free = None
            if self.hinge_free and len(self.fingers) == 2:
                # two point contacts: no moment about the line through them (the object
                # hangs from it); that part of the orientation command is dropped
                d = tips_world[1] - tips_world[0]
                free = d / max(float(np.linalg.norm(d)), 1e-9)
            swing = None
            if free is not None and self.swing_damping:
                line = tips_world if line_points is None else np.asarray(line_points)
                swing = self._swing_feedback(t, estimate, line)
            if swing is None:
                self.swing = self._swing_rest = None
            wrench, acc, alpha = self.object_wrench(t, estimate, reference, free, swing)
            self.wrench_command = wrench
            self.wrench_task.set_object_center(estimate.position)
            self.wrench_task.set_target(wrench)
            if self.inertia_moment_weights:
                self.wrench_task.set_moment_axes(estimate.rotation)
            elif self.swing_free_moment:
                self._free_swing_moment(None if swing is None else free)
            self.squeeze_task.set_object_center(estimate.position)
            omega = estimate.angular_velocity
            if self.coupling_task is not None:
                self.coupling_task.set_object_state(estimate.position, estimate.rotation, omega)
            for k, i in enumerate(self.fingers):
                # the tips ride on the object: a_tip = a* + α* × r + ω × (ω × r)
                a_tip = acc + cross(alpha, r[k]) + cross(omega, cross(omega, r[k]))
                v_tip = estimate.velocity + cross(omega, r[k])
                _set_tip_target(self.tip_tasks[i], tips_world[k], v_tip, a_tip)
        else:
            g = self.gains
            e_p = reference.position - estimate.position
            integral = self.sp_integral.update(t, e_p)
            # each tip tracks its place on the object at the object's reference pose (PD of
            # the tip task, gains sp_kp / sp_kd) with the integral of the object error as a
            # feed-forward acceleration: the fingertip position PID of the original approach
            r_ref = tips_world - estimate.position
            a_ff = reference.acceleration + g.sp_ki * integral
            for k, i in enumerate(self.fingers):
                _set_tip_target(
                    self.tip_tasks[i], reference.position + r_ref[k], reference.velocity, a_ff
                )
            for task, n in zip(self._force_tasks, normals_world, strict=True):
                task.set_target(g.sp_inward_force_N * n)
            self.wrench_command = np.zeros(6)

    def set_normals(self, normals_world: np.ndarray) -> None:
        """Outward face normals (n, 3) of the contacts (updated when they turned > 0.5 mrad)."""
        for i, n in zip(self.fingers, normals_world, strict=True):
            contact = self.contacts[i]
            if float(n @ contact.normal) < 1.0 - 1.25e-7:
                contact.set_normal(n)

    def solve(self, q: np.ndarray, v: np.ndarray, t: float) -> SolveResult:
        """One QP: joint torques (9,) [N·m] in ``result.tau`` (always finite)."""
        if self.torque_task is not None:
            self.torque_task.set_weight(self.torque_margin_weights(self._last_tau))
        result = self.wbc.solve(q, v, t)
        self._last_tau = result.tau
        return result

    def torque_margin_weights(self, tau: np.ndarray | None) -> np.ndarray:
        """The per-joint weights (na,) [1/(N·m)²] of the torque-margin cost for torques
        ``tau`` (na,) [N·m] (zeros for None): ``torque_margin_weight`` · s², s = (|τ|/τ_max −
        share) / (1 − share) clipped to [0, 1]."""
        na = self.robot.na
        if tau is None:
            return np.zeros(na)
        g = self.gains
        share = g.torque_margin_share
        ratio = np.abs(tau) / self.robot.effort_limit
        s = np.clip((ratio - share) / (1.0 - share), 0.0, 1.0)
        return g.torque_margin_weight * s * s

    def realised_wrench(self, result: SolveResult, center: np.ndarray) -> np.ndarray:
        """``−G λ`` (6,) of a solution: the wrench its contact forces put on the object about
        ``center`` [N; N·m], with the forces applied at the surface points (as in the task)."""
        if not self.fingers:
            return np.zeros(6)
        active = [self.contacts[i] for i in self.fingers]
        points = np.array([c.position(self.wbc.state) for c in active])
        lam = np.concatenate([result.forces[c.name] for c in active])
        return -grasp_matrix(points, center) @ lam
