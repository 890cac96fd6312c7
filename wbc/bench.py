"""Per-tick latency of the whole-body controller, measured through the public API.

Each case is a closed loop: every tick calls :meth:`WholeBodyController.solve` (state update,
QP assembly, solve, torque recovery), then integrates the QP's accelerations with
semi-implicit Euler (``v += q̈ dt``, ``q = q ⊕ v dt`` with ``pin.integrate``) while the task
targets move slowly, so the QP changes every tick and the warm start is measured honestly.

Two passes per case, each from the same initial state:

1. the *tick* pass: ``perf_counter`` around ``controller.solve`` (median, p95, p99), the bare
   solver time (``result.solve_time``, all levels) and the ``found`` rate (a tick counts as
   found when every priority level was solved);
2. the *phase* pass: per tick ``controller.state.update`` alone (the Pinocchio floor), then
   ``controller.build`` (update + assembly: assembly = build − update) and
   ``controller.solve_problem`` (solve = ``result.solve_time``, result = the rest: cascade
   bands, torque recovery, residuals).

Cases (:data:`CASE_NAMES`):

* ``panda``: Franka Panda (fingers locked), FrameTask on ``panda_hand_tcp`` + PostureTask
  (weight 1e-2) in one level, torque and joint limits;
* ``panda_2levels``: the same with the posture on level 2;
* ``trifinger``: TriFinger Pro, three fingertip point contacts (not rigid, normals out of a
  virtual 6.5 cm cube, μ = 0.8, f_n >= 0.1 N), ObjectWrenchTask + a position FrameTask per
  fingertip;
* ``humanoid``: Unitree G1 (floating base, wrists locked), two sole SurfaceContacts (4
  corners each), ComTask, PostureTask and two hand FrameTasks in one level;
* ``humanoid_3levels``: the same on 3 levels (CoM; hands; posture).

Run ``wbc bench --help`` or ``python benchmarks/bench_tick.py --help``.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .contacts import PointContact, SurfaceModel
from .controller import WholeBodyController
from .errors import InvalidInput
from .robot import RobotModel

__all__ = [
    "CASE_NAMES",
    "BenchCase",
    "CaseResult",
    "make_case",
    "run_case",
    "run",
    "format_table",
    "compare",
    "environment",
    "main",
]

#: the benchmark cases, in the order they run
CASE_NAMES = ("panda", "panda_2levels", "trifinger", "humanoid", "humanoid_3levels")

DEFAULT_TICKS = 2000
DEFAULT_WARMUP = 200
QUICK_TICKS = 300
QUICK_WARMUP = 50

#: control period of every case [s]
DT_S = 1e-3
#: Panda "ready" posture [rad] (hand pointing down)
PANDA_READY_RAD = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
PANDA_FINGERS_M = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
TRIFINGER_TIPS = ("finger_tip_link_0", "finger_tip_link_120", "finger_tip_link_240")
#: the virtual cube held by the TriFinger: half size [m], mass [kg]
CUBE_HALF_SIZE_M = 0.0325
CUBE_MASS_KG = 0.094
#: radius of the TriFinger's hemispherical fingertip [m]
FINGERTIP_RADIUS_M = 0.01
GRAVITY_MPS2 = 9.81


@dataclass
class BenchCase:
    """One closed-loop benchmark scenario.

    Attributes:
        name: case name.
        controller: the controller, with its tasks and contacts.
        q0: initial configuration (nq,).
        v0: initial velocity (nv,).
        move_targets: ``move_targets(t)`` sets the task targets for time t [s] (not timed).
        description: one line for the table's legend.
    """

    name: str
    controller: WholeBodyController
    q0: np.ndarray
    v0: np.ndarray
    move_targets: Callable[[float], None]
    description: str = ""


@dataclass
class CaseResult:
    """Statistics of one case [µs]; ``found_rate`` in [0, 1]."""

    case: str
    ticks: int
    warmup: int
    median_us: float
    p95_us: float
    p99_us: float
    mean_us: float
    max_us: float
    solver_us: float  #: median of result.solve_time (all levels) in the tick pass
    update_us: float  #: median of RobotState.update alone (the Pinocchio floor)
    assemble_us: float  #: median of controller.build minus update
    solve_us: float  #: median solver time in the phase pass
    result_us: float  #: median of solve_problem minus the solver time
    found_rate: float
    iterations_median: float  #: proxsuite iterations per tick, summed over levels
    rebuilds: int  #: solver objects built during the timed ticks (cold restarts, not warm)
    nv: int
    nx: int
    n_eq: int
    n_in: int
    levels: int
    description: str = ""
    status_counts: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------- cases
def _panda(two_levels: bool) -> BenchCase:
    from wbc.models.assets import example_robot_data_dir
    from wbc.tasks import FrameTask, PostureTask

    path = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    robot = RobotModel.from_urdf(path, locked_joints=PANDA_FINGERS_M)
    ctrl = WholeBodyController(robot, dt=DT_S)
    q0 = robot.neutral()
    q0[:] = PANDA_READY_RAD
    hand = FrameTask("hand", "panda_hand_tcp", kp=400.0)
    posture = PostureTask(
        "posture",
        robot,
        target=dict(zip(robot.joint_names, PANDA_READY_RAD, strict=True)),
        kp=25.0,
        weight=1.0 if two_levels else 1e-2,
    )
    ctrl.add_task(hand, level=1)
    ctrl.add_task(posture, level=2 if two_levels else 1)
    ctrl.state.update(q0, np.zeros(robot.nv))
    start = ctrl.state.placement("panda_hand_tcp").copy()
    target = start.copy()

    def move_targets(t: float) -> None:
        # a 5 cm circle in the horizontal plane at 0.5 Hz
        w = 2 * np.pi * 0.5
        r = 0.05
        target.translation = start.translation + r * np.array([np.sin(w * t), 1 - np.cos(w * t), 0])
        vel = r * w * np.array([np.cos(w * t), np.sin(w * t), 0.0, 0.0, 0.0, 0.0])
        acc = r * w**2 * np.array([-np.sin(w * t), np.cos(w * t), 0.0, 0.0, 0.0, 0.0])
        hand.set_target(target, vel, acc)

    name = "panda_2levels" if two_levels else "panda"
    what = "posture on level 2" if two_levels else "posture weight 1e-2, one level"
    return BenchCase(
        name,
        ctrl,
        q0,
        np.zeros(robot.nv),
        move_targets,
        f"Panda nv=7, hand FrameTask + {what}, torque + joint limits",
    )


def _position_ik(
    robot: RobotModel, q: np.ndarray, targets: dict[str, np.ndarray], iterations: int = 200
) -> np.ndarray:
    """Damped least-squares IK of frame positions [m] (set-up only, not timed)."""
    model, data = robot.model, robot.model.createData()
    ids = [robot.frame_id(f) for f in targets]
    goal = np.concatenate(list(targets.values()))
    q = q.copy()
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        p = np.concatenate([data.oMf[i].translation for i in ids])
        J = np.vstack(
            [pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)[:3] for i in ids]
        )
        err = goal - p
        if np.linalg.norm(err) < 1e-9:
            break
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(len(err)), err)
        q = pin.integrate(model, q, dq)
    return q


def _trifinger() -> BenchCase:
    from wbc.models.assets import fingers_dir
    from wbc.tasks import FrameTask, ObjectWrenchTask

    robot = RobotModel.from_urdf(fingers_dir() / "urdf/pro/trifingerpro.urdf")
    q_home = np.array([0.0, 0.6, -1.2] * 3)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q_home)
    center = np.array([0.0, 0.0, CUBE_HALF_SIZE_M])  # the cube on the table
    offsets = {}
    for tip in TRIFINGER_TIPS:  # each tip on the cube face in the direction of its finger
        xy = data.oMf[robot.frame_id(tip)].translation[:2]
        direction = np.r_[xy / np.linalg.norm(xy), 0.0]
        offsets[tip] = (CUBE_HALF_SIZE_M + FINGERTIP_RADIUS_M) * direction
    q0 = _position_ik(robot, q_home, {tip: center + o for tip, o in offsets.items()})
    ctrl = WholeBodyController(robot, dt=DT_S)
    contacts = []
    for i, tip in enumerate(TRIFINGER_TIPS):
        c = PointContact(
            f"tip{i}",
            tip,
            normal=offsets[tip],  # out of the cube: the cube pushes the tip outwards
            mu=0.8,
            min_normal_force=0.1,
            rigid=False,
        )
        ctrl.add_contact(c)
        contacts.append(c)
    wrench = ObjectWrenchTask("cube_wrench", [c.name for c in contacts], weight=1.0)
    ctrl.add_task(wrench, level=1)
    tip_tasks = [
        FrameTask.position(f"tip{i}_pos", tip, kp=400.0, weight=10.0)
        for i, tip in enumerate(TRIFINGER_TIPS)
    ]
    for task in tip_tasks:
        ctrl.add_task(task, level=1)

    def move_targets(t: float) -> None:
        # the virtual cube goes up and down by 1 cm at 0.5 Hz; the grasp follows it
        w = 2 * np.pi * 0.5
        amp = 0.01
        c = center + np.array([0.0, 0.0, amp * (1 - np.cos(w * t))])
        vel = np.array([0.0, 0.0, amp * w * np.sin(w * t)])
        acc = np.array([0.0, 0.0, amp * w**2 * np.cos(w * t)])
        for tip, task in zip(TRIFINGER_TIPS, tip_tasks, strict=True):
            task.set_position_target(c + offsets[tip], vel, acc)
        wrench.set_object_center(c)
        wrench.set_target(np.r_[CUBE_MASS_KG * (acc + [0.0, 0.0, GRAVITY_MPS2]), 0.0, 0.0, 0.0])

    return BenchCase(
        "trifinger",
        ctrl,
        q0,
        np.zeros(robot.nv),
        move_targets,
        "TriFinger nv=9, 3 point contacts, ObjectWrenchTask + 3 fingertip position tasks",
    )


def _humanoid(levels: int) -> BenchCase:
    from wbc.models.humanoid import build_humanoid, foot_contacts
    from wbc.tasks import ComTask, FrameTask, PostureTask

    scene = build_humanoid(table=False)
    robot = scene.robot
    q0 = np.asarray(scene.params["q_stand"], dtype=float).copy()
    ctrl = WholeBodyController(robot, dt=DT_S)
    for contact in foot_contacts(scene, model=SurfaceModel.CORNERS, mu=0.7):
        ctrl.add_contact(contact)
    actuated = robot.joint_names[1:] if robot.floating_base else robot.joint_names
    q_stand = {j: float(q0[robot.q_index(j)]) for j in actuated}
    com = ComTask("com", kp=100.0, weight=10.0)
    hands = [
        FrameTask.position(f"{side}_hand", scene.frames[f"{side}_hand"], kp=100.0)
        for side in ("left", "right")
    ]
    posture = PostureTask(
        "posture", robot, joints=list(q_stand), target=q_stand, kp=25.0, weight=1e-2
    )
    level_of = {1: (1, 1, 1), 3: (1, 2, 3)}[levels]
    ctrl.add_task(com, level=level_of[0])
    for task in hands:
        ctrl.add_task(task, level=level_of[1])
    ctrl.add_task(posture, level=level_of[2])
    ctrl.state.update(q0, np.zeros(robot.nv))
    com0 = ctrl.state.com.copy()
    hands0 = [ctrl.state.position(task.frame).copy() for task in hands]

    def move_targets(t: float) -> None:
        # CoM sways 2 cm sideways at 0.5 Hz; the hands move 3 cm forward and back at 0.5 Hz
        w = 2 * np.pi * 0.5
        s, c = np.sin(w * t), np.cos(w * t)
        com.set_target(
            com0 + [0.0, 0.02 * s, 0.0], [0.0, 0.02 * w * c, 0.0], [0.0, -0.02 * w**2 * s, 0.0]
        )
        for task, p0 in zip(hands, hands0, strict=True):
            task.set_position_target(
                p0 + [0.03 * s, 0.0, 0.0], [0.03 * w * c, 0.0, 0.0], [-0.03 * w**2 * s, 0.0, 0.0]
            )

    name = "humanoid" if levels == 1 else "humanoid_3levels"
    what = "one level" if levels == 1 else "levels: CoM / hands / posture"
    return BenchCase(
        name,
        ctrl,
        q0,
        np.zeros(robot.nv),
        move_targets,
        f"G1 nv={robot.nv}, 2 sole contacts (4 corners), CoM + 2 hands + posture, {what}",
    )


_BUILDERS: dict[str, Callable[[], BenchCase]] = {
    "panda": lambda: _panda(two_levels=False),
    "panda_2levels": lambda: _panda(two_levels=True),
    "trifinger": _trifinger,
    "humanoid": lambda: _humanoid(levels=1),
    "humanoid_3levels": lambda: _humanoid(levels=3),
}


def make_case(name: str) -> BenchCase:
    """Build the case ``name`` (one of :data:`CASE_NAMES`) at its initial state."""
    if name not in _BUILDERS:
        raise InvalidInput(f"unknown benchmark case {name!r}; valid cases: {list(CASE_NAMES)}")
    return _BUILDERS[name]()


# ---------------------------------------------------------------------- the loop
class _ClosedLoop:
    """Semi-implicit Euler on the QP's accelerations: ``v += q̈ dt``, ``q = q ⊕ v dt``."""

    def __init__(self, case: BenchCase):
        self.case = case
        self.model = case.controller.robot.model
        self.dt = case.controller.dt
        self.q = case.q0.copy()
        self.v = case.v0.copy()
        self.t = 0.0

    def advance(self, qdd: np.ndarray | None) -> None:
        if qdd is not None:  # a failed tick keeps the velocity (the fallback is not simulated)
            self.v = self.v + qdd * self.dt
        self.q = pin.integrate(self.model, self.q, self.v * self.dt)
        self.t += self.dt


def _all_found(result) -> bool:
    return bool(result.found and all(level.found for level in result.levels))


def _tick_pass(case: BenchCase, ticks: int, warmup: int) -> dict[str, np.ndarray]:
    ctrl, loop = case.controller, _ClosedLoop(case)
    tick_s = np.empty(ticks)
    solver_s = np.empty(ticks)
    iterations = np.empty(ticks)
    found = np.empty(ticks, dtype=bool)
    statuses: dict[str, int] = {}
    clock = time.perf_counter
    gc.collect()
    builds_before = 0
    for k in range(warmup + ticks):
        if k == warmup:
            builds_before = _solver_builds(ctrl)
        case.move_targets(loop.t)
        t0 = clock()
        result = ctrl.solve(loop.q, loop.v, loop.t)
        t1 = clock()
        loop.advance(result.qdd)
        if k >= warmup:
            i = k - warmup
            tick_s[i] = t1 - t0
            solver_s[i] = result.solve_time
            iterations[i] = sum(level.iterations for level in result.levels)
            found[i] = _all_found(result)
            statuses[result.status] = statuses.get(result.status, 0) + 1
    return {
        "tick": tick_s,
        "solver": solver_s,
        "iterations": iterations,
        "found": found,
        "statuses": statuses,  # type: ignore[dict-item]
        "rebuilds": _solver_builds(ctrl) - builds_before,  # type: ignore[dict-item]
    }


def _solver_builds(ctrl: WholeBodyController) -> int:
    """Solver objects built so far (proxsuite: first tick, after a failure, cold retries)."""
    return sum(int(getattr(s, "n_builds", 0)) for s in _solvers(ctrl))


def _solvers(ctrl: WholeBodyController) -> list:
    """The controller's per-level solver objects (a private detail: empty if it changes)."""
    return list(getattr(ctrl, "_solvers", []))


def _phase_pass(case: BenchCase, ticks: int, warmup: int) -> dict[str, np.ndarray]:
    ctrl, loop = case.controller, _ClosedLoop(case)
    for solver in _solvers(ctrl):  # start cold like the tick pass did (no previous solution)
        reset = getattr(solver, "reset", None)
        if reset is not None:
            reset()
    update_s = np.empty(ticks)
    build_s = np.empty(ticks)
    solve_problem_s = np.empty(ticks)
    solver_s = np.empty(ticks)
    clock = time.perf_counter
    gc.collect()
    for k in range(warmup + ticks):
        case.move_targets(loop.t)
        t0 = clock()
        ctrl.state.update(loop.q, loop.v, loop.t)
        t1 = clock()
        problem = ctrl.build(loop.q, loop.v, loop.t)
        t2 = clock()
        result = ctrl.solve_problem(problem)
        t3 = clock()
        loop.advance(result.qdd)
        if k >= warmup:
            i = k - warmup
            update_s[i] = t1 - t0
            build_s[i] = t2 - t1
            solve_problem_s[i] = t3 - t2
            solver_s[i] = result.solve_time
    return {
        "update": update_s,
        "build": build_s,
        "solve_problem": solve_problem_s,
        "solver": solver_s,
    }


def _us(seconds: np.ndarray, q: float = 50.0) -> float:
    return float(np.percentile(seconds, q) * 1e6)


def run_case(
    case: BenchCase | str, ticks: int = DEFAULT_TICKS, warmup: int = DEFAULT_WARMUP
) -> CaseResult:
    """Run one case: ``warmup`` untimed ticks, then ``ticks`` timed ticks, in both passes.

    Args:
        case: a :class:`BenchCase` or a case name (built fresh).
        ticks: timed ticks (>= 1).
        warmup: untimed ticks before them (>= 0).
    """
    if int(ticks) != ticks or ticks < 1:
        raise InvalidInput(f"ticks must be an integer >= 1, got {ticks!r}")
    if int(warmup) != warmup or warmup < 0:
        raise InvalidInput(f"warmup must be an integer >= 0, got {warmup!r}")
    ticks, warmup = int(ticks), int(warmup)
    if isinstance(case, str):
        case = make_case(case)
    tick = _tick_pass(case, ticks, warmup)
    phase = _phase_pass(case, ticks, warmup)
    problem = case.controller.build(case.q0, case.v0)
    update_us = _us(phase["update"])
    return CaseResult(
        case=case.name,
        ticks=ticks,
        warmup=warmup,
        median_us=_us(tick["tick"]),
        p95_us=_us(tick["tick"], 95),
        p99_us=_us(tick["tick"], 99),
        mean_us=float(tick["tick"].mean() * 1e6),
        max_us=float(tick["tick"].max() * 1e6),
        solver_us=_us(tick["solver"]),
        update_us=update_us,
        assemble_us=max(_us(phase["build"]) - update_us, 0.0),
        solve_us=_us(phase["solver"]),
        result_us=_us(phase["solve_problem"] - phase["solver"]),
        found_rate=float(tick["found"].mean()),
        iterations_median=float(np.median(tick["iterations"])),
        rebuilds=int(tick["rebuilds"]),  # type: ignore[call-overload]
        nv=case.controller.robot.nv,
        nx=problem.layout.nx,
        n_eq=int(problem.E.shape[0]),
        n_in=int(problem.C.shape[0]),
        levels=len(problem.levels),
        description=case.description,
        status_counts=dict(tick["statuses"]),  # type: ignore[arg-type]
    )


def run(
    cases: Sequence[str] = CASE_NAMES,
    ticks: int = DEFAULT_TICKS,
    warmup: int = DEFAULT_WARMUP,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run the named cases; returns the JSON-ready report ``{"meta": ..., "cases": {...}}``."""
    unknown = [c for c in cases if c not in CASE_NAMES]
    if unknown:
        raise InvalidInput(f"unknown benchmark case(s) {unknown}; valid cases: {list(CASE_NAMES)}")
    results = {}
    for name in cases:
        if progress is not None:
            progress(f"running {name} ({warmup} warm-up + {ticks} ticks, 2 passes) ...")
        results[name] = run_case(name, ticks, warmup).to_dict()
    return {"meta": _meta(ticks, warmup), "cases": results}


#: the installed distributions whose versions a benchmark's numbers depend on
_PACKAGES = ("numpy", "pin", "proxsuite", "daqp", "qpsolvers", "mujoco")


def environment() -> dict:
    """What a benchmark ran on: wbc's version and commit, Python, the versions of the
    packages that set the numbers (:data:`_PACKAGES`; "unknown" if not installed), the
    machine and the date. The level-4 cuboid's mean on 20 goals moved from 0.0585 to 0.0701
    with the same code between two sessions on fresh installs (MuJoCo 4.1 in the second; the
    first recorded no versions, so which package moved it is not known)."""
    from importlib import metadata

    from . import __version__

    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "unknown"
    return {
        "wbc": __version__,
        "commit": _git_commit(),
        "python": platform.python_version(),
        **versions,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }


def _meta(ticks: int, warmup: int) -> dict:
    return {**environment(), "ticks": ticks, "warmup": warmup, "dt_s": DT_S}


def _git_commit() -> str:
    """``<short hash>`` (``+dirty`` with local changes) of a source checkout, else ``unknown``."""
    root = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(
            ["git", "-C", str(root), "describe", "--always", "--dirty=+dirty"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() or "unknown"


# ---------------------------------------------------------------------- output
_COLUMNS = (  # title, result key, width, format
    ("case", "case", 17, "s"),
    ("ticks", "ticks", 6, "d"),
    ("median_us", "median_us", 9, ".1f"),
    ("p95_us", "p95_us", 8, ".1f"),
    ("p99_us", "p99_us", 8, ".1f"),
    ("update_us", "update_us", 9, ".1f"),
    ("assemble_us", "assemble_us", 11, ".1f"),
    ("solve_us", "solve_us", 8, ".1f"),
    ("result_us", "result_us", 9, ".1f"),
    ("solver_us", "solver_us", 9, ".1f"),
    ("found", "found_rate", 6, ".1%"),
)


def format_table(report: dict) -> str:
    """The results table of a :func:`run` report, with the problem sizes and a legend."""
    header = "  ".join(
        f"{title:<{w}}" if f == "s" else f"{title:>{w}}" for title, _, w, f in _COLUMNS
    )
    lines = [header]
    for row in report["cases"].values():
        lines.append(
            "  ".join(
                f"{row[key]:<{w}{f}}" if f == "s" else f"{row[key]:>{w}{f}}"
                for _, key, w, f in _COLUMNS
            )
        )
    lines.append("")
    lines.append(
        f"{'case':<17}  {'nv':>3}  {'nx':>3}  {'n_eq':>4}  {'n_in':>4}  lv  iters  cold  what"
    )
    for row in report["cases"].values():
        lines.append(
            f"{row['case']:<17}  {row['nv']:>3}  {row['nx']:>3}  {row['n_eq']:>4}  "
            f"{row['n_in']:>4}  {row['levels']:>2}  {row['iterations_median']:>5.0f}  "
            f"{row['rebuilds']:>4}  {row['description']}"
        )
        bad = {s: n for s, n in row["status_counts"].items() if s != "solved"}
        if bad:
            lines.append(f"{'':<17}  not solved: {bad}")
    lines.append("")
    lines.append(
        "median/p95/p99: controller.solve per tick. update: RobotState.update alone (Pinocchio "
        "floor); assemble: build - update;\nsolve: proxsuite (result.solve_time, all levels); "
        "result: solve_problem - solve (cascade bands, tau, residuals);\nsolver_us: solve time "
        "in the timed pass. found: every level solved. iters: median proxsuite iterations, all levels.\ncold: "
        "solver objects rebuilt during the timed ticks (cold starts after a failed warm start)."
    )
    return "\n".join(lines)


def compare(before: dict, after: dict) -> str:
    """A table of ``after / before`` ratios (median, p95, p99, phases) for the common cases."""
    keys = ("median_us", "p95_us", "p99_us", "update_us", "assemble_us", "solve_us", "result_us")
    common = [c for c in before["cases"] if c in after["cases"]]
    lines = [
        f"{'case':<17}  {'median a':>9}  {'median b':>9}  "
        + "  ".join(f"{'r.' + k.removesuffix('_us'):>10}" for k in keys)
    ]
    for name in common:
        a, b = before["cases"][name], after["cases"][name]
        ratios = [b[k] / a[k] if a[k] > 0 else float("nan") for k in keys]
        lines.append(
            f"{name:<17}  {a['median_us']:>9.1f}  {b['median_us']:>9.1f}  "
            + "  ".join(f"{r:>10.2f}" for r in ratios)
        )
    only = sorted(set(before["cases"]) ^ set(after["cases"]))
    lines.append("")
    lines.append("r.X = X of b / X of a (< 1: b is faster); medians in µs.")
    for tag, report in (("a", before), ("b", after)):
        meta = report.get("meta", {})
        lines.append(
            f"{tag}: {meta.get('date', '?')}, commit {meta.get('commit', '?')}, "
            f"{meta.get('ticks', '?')} ticks"
        )
    if only:
        lines.append(f"in one file only (not compared): {only}")
    return "\n".join(lines)


def _load_report(path: str) -> dict:
    p = Path(path)
    if not p.is_file():
        raise InvalidInput(f"benchmark file not found: {str(p)!r}")
    try:
        report = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInput(f"benchmark file {str(p)!r} is not JSON: {exc}") from exc
    if not isinstance(report, dict) or not isinstance(report.get("cases"), dict):
        raise InvalidInput(
            f"benchmark file {str(p)!r} has no 'cases' table (write one with --json FILE)"
        )
    return report


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmark's options (shared by ``wbc bench`` and ``benchmarks/bench_tick.py``)."""
    parser.add_argument(
        "--case",
        dest="cases",
        nargs="+",
        action="extend",
        choices=CASE_NAMES,
        metavar="NAME",
        help=f"cases to run (default: all): {', '.join(CASE_NAMES)}",
    )
    parser.add_argument(
        "--ticks", type=_positive_int, default=None, help=f"timed ticks (default {DEFAULT_TICKS})"
    )
    parser.add_argument(
        "--warmup",
        type=_non_negative_int,
        default=None,
        help=f"untimed warm-up ticks (default {DEFAULT_WARMUP})",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_TICKS} ticks after {QUICK_WARMUP} warm-up (tests, CI)",
    )
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON to FILE")
    parser.add_argument(
        "--compare",
        nargs=2,
        metavar=("A", "B"),
        help="print the ratios B / A of two JSON result files (runs nothing)",
    )


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return value


def run_from_args(args: argparse.Namespace) -> int:
    """Execute parsed benchmark options; returns the exit code."""
    if args.compare:
        try:
            before, after = (_load_report(p) for p in args.compare)
        except InvalidInput as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(compare(before, after))
        return 0
    ticks = args.ticks or (QUICK_TICKS if args.quick else DEFAULT_TICKS)
    warmup = (
        args.warmup if args.warmup is not None else (QUICK_WARMUP if args.quick else DEFAULT_WARMUP)
    )
    cases = list(dict.fromkeys(args.cases)) if args.cases else list(CASE_NAMES)
    report = run(cases, ticks, warmup, progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(format_table(report))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m wbc.bench`` / ``benchmarks/bench_tick.py``: see ``--help``."""
    parser = argparse.ArgumentParser(
        prog="bench_tick", description="Per-tick latency of the whole-body controller."
    )
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
