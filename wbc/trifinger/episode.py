"""One benchmark episode: plant + camera + state machine + QP controller, recorded.

:func:`run_episode` resets the plant (fingers at home, the object at the task's start pose),
then runs the control loop at 1 kHz: camera observation, :class:`TriFingerSystem` tick, torques
to the plant. It records the true cost, FSM state, fingertip normal forces of the QP solution
against their friction limits, and tick times. By default the episode stops early once the
goal has been held (cost at or below ``hold_cost``) for ``hold_s``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from wbc.camera import TRIFINGER_CAMERA, ObjectPoseCamera
from wbc.errors import InvalidInput
from wbc.models.trifinger import HOME_CONFIGURATION, build_trifinger
from wbc.plant import MujocoPlant

from .benchmark import TARGET_COST, Pose, Task, cost, rotation_angle, success
from .controller import Gains, GraspMode
from .fsm import STATES, TriFingerSystem

__all__ = ["EpisodeConfig", "EpisodeResult", "run_episode", "run_episodes", "make_scene"]

_SCENES: dict[tuple, object] = {}


#: MuJoCo's no-slip solver iterations used in the episodes: soft friction contacts otherwise
#: creep under a steady tangential load (fingertips slide down the faces of a held object)
NOSLIP_ITERATIONS = 4


def make_scene(object_name: str = "cube", noslip_iterations: int = NOSLIP_ITERATIONS):
    """The TriFinger scene with ``object_name`` (built once per process and cached).

    ``noslip_iterations`` is set on the compiled MuJoCo model (``opt.noslip_iterations``).
    """
    key = (object_name, int(noslip_iterations))
    if key not in _SCENES:
        scene = build_trifinger(object_name)
        scene.mj_model.opt.noslip_iterations = int(noslip_iterations)
        _SCENES[key] = scene
    return _SCENES[key]


@dataclass
class EpisodeConfig:
    """Options of one episode.

    Attributes:
        object: ``"cube"`` or ``"cuboid"``.
        mode: :class:`GraspMode`.
        gains: controller gains (default :class:`Gains`).
        seconds: episode length [s] (15 s in the benchmark).
        camera: ``"ideal"`` (true pose every tick) or ``"noisy"`` (10 Hz, 90 ms, 2 mm, 2°).
        stop_when_held: stop once the goal is held for ``hold_s`` [s].
        hold_cost: cost threshold of "held" (default: the level's target cost).
        seed: seed of the camera noise.
        record: keep per-tick arrays (cost, states, forces).
        planned_seconds: the episode's length the controller is told [s] (the benchmark's
            15 s; None: not told). ``seconds`` may end the run earlier: its first part.
        rotation_strategy: level 4, ``"regrasp"``, ``"direct"`` or ``"decompose"`` (see
            :data:`~wbc.trifinger.fsm.ROTATION_STRATEGIES`); max_in_hand_rad: the largest
            turn of the direct strategy [rad].
    """

    object: str = "cube"
    mode: GraspMode = GraspMode.QP
    gains: Gains | None = None
    seconds: float = 15.0
    camera: str = "ideal"
    stop_when_held: bool = True
    hold_s: float = 0.5
    hold_cost: float | None = None
    seed: int = 0
    record: bool = True
    planned_seconds: float | None = 15.0
    rotation_strategy: str = "regrasp"
    max_in_hand_rad: float = 1.8


@dataclass
class EpisodeResult:
    """What an episode produced.

    Attributes:
        cost: last-step cost [-]; success: last step within the success tolerance.
        time_to_goal: first time [s] from which the episode stayed successful to its end
            (None if it did not end successful).
        duration: simulated time [s]; tick_median_us: median controller tick [µs].
        times, costs, states: per-tick records (states as indices into :data:`STATES`).
        normal_forces, friction_ratio: per tick (3,) QP normal force [N] and
            ``‖f_t‖ / (μ f_n)`` of each contact (nan when the finger is not in contact).
        history: FSM transitions; fallbacks: ticks on the fallback torque; events: notes.
        position_error_m, rotation_error_rad: the last step's errors to the goal pose.
    """

    level: int
    cost: float
    success: bool
    time_to_goal: float | None
    duration: float
    tick_median_us: float
    times: np.ndarray = field(repr=False)
    costs: np.ndarray = field(repr=False)
    states: np.ndarray = field(repr=False)
    normal_forces: np.ndarray = field(repr=False)
    friction_ratio: np.ndarray = field(repr=False)
    history: list = field(repr=False)
    fallbacks: int = 0
    events: list = field(default_factory=list)
    #: the last step's position error [m] and rotation error [rad] (to the goal)
    position_error_m: float = float("nan")
    rotation_error_rad: float = float("nan")

    def summary(self) -> dict:
        """JSON-ready per-episode numbers."""
        return {
            "level": self.level,
            "cost": self.cost,
            "success": self.success,
            "time_to_goal_s": self.time_to_goal,
            "duration_s": self.duration,
            "tick_median_us": self.tick_median_us,
            "position_error_mm": 1e3 * self.position_error_m,
            "rotation_error_deg": float(np.degrees(self.rotation_error_rad)),
            "fallbacks": self.fallbacks,
            "regrasps": sum(1 for h in self.history if h.dst == "reset") - 1,
            "events": list(self.events),
        }


def _friction_ratio(forces: np.ndarray, normal: np.ndarray, mu: float) -> tuple[float, float]:
    fn = float(forces @ normal)
    ft = float(np.linalg.norm(forces - fn * normal))
    return fn, ft / (mu * fn) if fn > 1e-9 else np.inf


def run_episode(
    task: Task,
    config: EpisodeConfig | None = None,
    *,
    on_tick: Callable[[float, MujocoPlant, TriFingerSystem], None] | None = None,
    video=None,
) -> EpisodeResult:
    """Run one episode of ``task``.

    Args:
        task: level, start and goal (:func:`~wbc.trifinger.benchmark.goal_set`).
        config: :class:`EpisodeConfig`.
        on_tick: called after each tick with ``(t, plant, system)`` (e.g. to knock the
            object out of the grasp).
        video: an object with ``capture()`` called every tick (a
            :class:`~wbc.render.VideoRecorder`), or None.
    """
    config = config if config is not None else EpisodeConfig()
    if config.camera not in ("ideal", "noisy"):
        raise InvalidInput(f"unknown camera {config.camera!r}; valid: ['ideal', 'noisy']")
    if not (np.isfinite(config.seconds) and config.seconds > 0):
        raise InvalidInput(f"seconds must be > 0, got {config.seconds!r}")
    planned = config.planned_seconds
    if planned is not None and not (np.isfinite(planned) and planned > 0):
        raise InvalidInput(f"planned_seconds must be > 0 or None, got {planned!r}")
    scene = make_scene(config.object)
    plant = MujocoPlant(scene)
    plant.reset(HOME_CONFIGURATION)
    plant.set_object_pose("object", task.start.position, task.start.quaternion)
    if config.camera == "ideal":
        camera = ObjectPoseCamera(plant, "object")
        filter_gain = 1.0
    else:
        camera = ObjectPoseCamera(plant, "object", seed=config.seed, **TRIFINGER_CAMERA)
        filter_gain = 0.15
    system = TriFingerSystem(
        scene,
        task.goal,
        task.level,
        config.mode,
        config.gains,
        filter_gain=filter_gain,
        rotation_strategy=config.rotation_strategy,
        max_in_hand_rad=config.max_in_hand_rad,
    )
    system.episode_end_s = config.planned_seconds
    hold_cost = TARGET_COST[task.level] if config.hold_cost is None else config.hold_cost
    n_ticks = int(round(config.seconds / plant.control_period))
    state_index = {s: k for k, s in enumerate(STATES)}
    rec = config.record
    times = np.empty(n_ticks)
    costs = np.empty(n_ticks)
    states = np.empty(n_ticks, dtype=np.int8)
    normal_forces = np.full((n_ticks, 3), np.nan) if rec else np.empty((0, 3))
    ratios = np.full((n_ticks, 3), np.nan) if rec else np.empty((0, 3))
    ok = np.zeros(n_ticks, dtype=bool)
    ticks = np.empty(n_ticks)
    fallbacks = 0
    held_since = None
    mu = system.gains.friction_mu
    meas = plant.read()
    k = 0
    for k in range(n_ticks):
        t = meas.t
        tau = system.step(t, meas.q, meas.v, meas.sensors, camera.observe(t))
        result = system.result
        fallbacks += int(result.fallback)
        ticks[k] = result.tick_time
        plant.apply(tau)
        meas = plant.step()
        if on_tick is not None:
            on_tick(plant.t, plant, system)
        if video is not None:
            video.capture()
        position, quat = plant.object_pose("object")
        pose = Pose(position, quat)
        c = cost(task.level, pose, task.goal)
        times[k], costs[k] = plant.t, c
        states[k] = state_index[system.state]
        ok[k] = success(task.level, pose, task.goal)
        if rec and result.forces:
            for i in system.ctrl.fingers:
                contact = system.ctrl.contacts[i]
                f = result.forces.get(contact.name)
                if f is not None:
                    normal_forces[k, i], ratios[k, i] = _friction_ratio(f, contact.normal, mu)
        if c <= hold_cost:
            held_since = plant.t if held_since is None else held_since
            if config.stop_when_held and plant.t - held_since >= config.hold_s:
                break
        else:
            held_since = None
    n = k + 1
    ok = ok[:n]
    time_to_goal = None
    if ok[-1]:
        bad = np.flatnonzero(~ok)
        time_to_goal = float(times[bad[-1] + 1]) if bad.size else float(times[0])
    return EpisodeResult(
        task.level,
        float(costs[n - 1]),
        bool(ok[-1]),
        time_to_goal,
        float(times[n - 1]),
        float(np.median(ticks[:n]) * 1e6),
        times[:n],
        costs[:n],
        states[:n],
        normal_forces[:n],
        ratios[:n],
        system.fsm.history,
        fallbacks,
        system.events,
        float(np.linalg.norm(pose.position - task.goal.position)),
        rotation_angle(pose.quaternion, task.goal.quaternion),
    )


def _timed_episode(job: tuple[Task, EpisodeConfig]) -> tuple[EpisodeResult, float]:
    """One episode of ``run_episodes`` and its wall time [s] (top level: a pool pickles it)."""
    t0 = time.perf_counter()
    result = run_episode(*job)
    return result, time.perf_counter() - t0


def run_episodes(
    tasks: Iterable[Task], config: EpisodeConfig | None = None, workers: int = 1
) -> Iterator[tuple[EpisodeResult, float]]:
    """Run ``tasks`` with one ``config``; yields ``(result, wall time [s])`` in task order.

    With ``workers`` > 1 the episodes run in that many processes (``spawn``: each builds its
    own scene). An episode does not depend on the process it runs in, so the results are
    the same as with 1 (the cuboid's and the cube's episodes are bit-repeatable).

    Raises:
        InvalidInput: ``workers`` not an integer >= 1.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInput(f"workers must be an integer >= 1, got {workers!r}")
    config = config if config is not None else EpisodeConfig()
    jobs = [(task, config) for task in tasks]
    if workers == 1 or len(jobs) < 2:
        for job in jobs:
            yield _timed_episode(job)
        return
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
        yield from pool.imap(_timed_episode, jobs)
