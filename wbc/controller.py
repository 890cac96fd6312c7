"""The whole-body controller: tasks + contacts + constraints -> one (cascaded) QP per tick.

.. code-block:: text

    state.update(q, v) -> contacts fill J_c, J̇_c v -> constraints fill their rows
    -> tasks fill their rows -> per level: H = Aᵀ W A, g = −Aᵀ W b -> solver (warm-started)
    -> x = [q̈; λ] -> τ = S (M q̈ + h − J_cᵀ λ)

Priority levels: level 0 is the constraints; tasks sit on levels 1, 2, ... Each level is a
weighted least-squares QP solved subject to the constraints and to keeping every higher
level's achieved task values ``A_j x*_j`` within ``±cascade_tolerance``. Each higher level's
solution satisfies these bands by construction, so no level can make the cascade infeasible.
With one level this is the plain weighted QP.

All arrays are preallocated when the structure (tasks, contacts, constraints) changes; a tick
only writes into them.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pinocchio as pin

from .constraints.base import Constraint
from .constraints.contact import ContactConstraints
from .constraints.dynamics import FloatingBaseDynamics
from .constraints.joint_limits import JointLimits
from .constraints.torque_limits import TorqueLimits
from .contacts import Contact
from .control import as_gain
from .errors import InvalidInput, StructureError
from .formulation import Formulation, Layout, TickContext
from .result import LevelReport, SolveResult
from .robot import RobotModel
from .solvers import QpSolver, make_solver
from .state import RobotState

if TYPE_CHECKING:
    from wbc.tasks.base import Task

__all__ = ["WholeBodyController", "QpProblem", "LevelRows"]


@dataclass
class LevelRows:
    """The cost rows of one priority level: ``min ‖W^{1/2}(A x − b)‖²``.

    ``A (m, nx)``, ``b (m,)``, ``sqrt_weight (m,)``; ``slices`` maps each task name to its rows.
    """

    level: int
    tasks: list
    A: np.ndarray
    b: np.ndarray
    sqrt_weight: np.ndarray
    slices: dict[str, slice]
    H: np.ndarray
    g: np.ndarray
    Aw: np.ndarray
    starts: np.ndarray  #: first row of each task, for per-task residual norms


@dataclass
class QpProblem:
    """The assembled problem of one tick (views into the controller's buffers: valid until the
    next tick). ``E x = e`` and ``lower <= C x <= upper`` are the level-0 constraints."""

    layout: Layout
    E: np.ndarray
    e: np.ndarray
    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    levels: list[LevelRows]
    regularization: float


def _check_regularization(value) -> float:
    """``value`` as a float ε > 0 (finite), else :class:`InvalidInput`."""
    try:
        eps = float(value)
    except (TypeError, ValueError):
        eps = float("nan")
    if not (np.isfinite(eps) and eps > 0):
        raise InvalidInput(f"regularization must be a finite number > 0, got {value!r}")
    return eps


def _checked_solver_options(solver: str, options: Mapping[str, Any] | None) -> dict:
    """``options`` of ``solver`` as a dict, tried on a one-variable QP; else
    :class:`InvalidInput` (an unknown solver name raises from :func:`make_solver`)."""
    if options is None:
        make_solver(solver)  # fail now on an unknown name
        return {}
    if not isinstance(options, Mapping):
        raise InvalidInput(f"solver_options must be a mapping of names to values, got {options!r}")
    opts = dict(options)
    one, none = np.ones((1, 1)), np.zeros((0, 1))
    try:
        make_solver(solver, **opts).solve(
            one, -one[0], none, np.zeros(0), none, np.zeros(0), np.zeros(0)
        )
    except (TypeError, ValueError) as err:
        raise InvalidInput(f"solver_options {opts!r} are not options of {solver!r}: {err}") from err
    return opts


class WholeBodyController:
    """Tasks, contacts and constraints of one robot, solved as a QP each tick.

    Args:
        robot: the controller's model.
        formulation: :class:`Formulation` (inverse dynamics by default).
        dt: control period [s] (joint-limit bounds and velocity IK use it).
        solver: ``"proxsuite"`` (default, persistent and warm-started) or a qpsolvers name.
        solver_options: keyword options of the main solver (``make_solver``), e.g.
            ``{"iter_limit": 200}`` for daqp (its default, 10000, lets a cycling solve take
            ~50 ms before it fails). Checked on a small QP when built.
        backup_solver: a qpsolvers name tried on the same problem when the main solver fails
            (default ``"daqp"``, an active-set solver that is exact where the proximal one
            stalls); ``None`` for none. The result's level status says when it was used.
        rescue_solver: a qpsolvers name tried third, when the main and the backup solver both
            fail, on the problem with its variables scaled to a unit Hessian diagonal
            (``jacobi_scaling`` of :class:`~wbc.solvers.QpsolversSolver`): a feasible QP whose
            condition number is past what the others handle (the TriFinger cuboid grasp,
            ~1e14: contact forces weighed ~1e9 beside joint accelerations ~1e-4) is solved
            instead of falling back to the safe torque. ``None`` for none.
        torque_limits: add :class:`TorqueLimits` from the model's effort limits (inverse
            dynamics). Pass False to leave them out, or add your own.
        joint_limits: add :class:`JointLimits` from the model's position / velocity limits.
        regularization: ``ε ‖x‖²`` added to every level's cost (keeps H positive definite).
        retry_regularization: a larger ε tried last, when every solver failed a level: the
            same QP with ``ε_retry ‖x‖²`` instead, solved by daqp. On a positive definite
            Hessian of condition ~1e14 the active-set solver can cycle to its iteration limit
            (the TriFinger cuboid held by three fingers); ε 1e-4 solves it in a few
            iterations. Only failed ticks see it; ``None`` (default) for no retry. With daqp
            as the main solver the retry takes its ``solver_options`` too.
        cascade_tolerance: how far a lower level may move a higher level's task values.
        fallback_damping: joint damping of the safe fallback command [N·m·s/rad].
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        formulation: Formulation = Formulation.INVERSE_DYNAMICS,
        dt: float = 1e-3,
        solver: str = "proxsuite",
        solver_options: Mapping[str, Any] | None = None,
        backup_solver: str | None = "daqp",
        rescue_solver: str | None = "daqp",
        torque_limits: bool = True,
        joint_limits: bool = True,
        regularization: float = 1e-6,
        retry_regularization: float | None = None,
        cascade_tolerance: float = 1e-7,
        fallback_damping: float = 1.0,
    ):
        if not isinstance(formulation, Formulation):
            raise InvalidInput(
                f"formulation must be a Formulation, one of {[f.name for f in Formulation]}, "
                f"got {formulation!r}"
            )
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidInput(f"dt must be > 0 [s], got {dt}")
        _check_regularization(regularization)
        if not cascade_tolerance > 0:
            raise InvalidInput(f"cascade_tolerance must be > 0, got {cascade_tolerance}")
        self.robot = robot
        self.formulation = formulation
        self.dt = float(dt)
        self.solver_name = solver
        self.solver_options = _checked_solver_options(solver, solver_options)
        self._backup = None if backup_solver is None else make_solver(backup_solver)
        self._rescue: QpSolver | None = None
        self.set_rescue_solver(rescue_solver)
        self.regularization = float(regularization)
        self._retry: QpSolver | None = None
        self.retry_regularization: float | None = None
        self.set_retry_regularization(retry_regularization)
        self.cascade_tolerance = float(cascade_tolerance)
        self.fallback_damping = as_gain(fallback_damping, robot.na, "fallback_damping")
        self.state = RobotState(robot)
        self._tasks: dict[str, tuple[Task, int]] = {}
        self._contacts: dict[str, Contact] = {}
        self._constraints: list[Constraint] = []
        if robot.floating_base:
            self._constraints.append(FloatingBaseDynamics())
        self._constraints.append(ContactConstraints())
        if torque_limits and formulation is Formulation.INVERSE_DYNAMICS:
            self._constraints.append(TorqueLimits(robot))
        if joint_limits:
            self._constraints.append(JointLimits(robot))
        self._structure_version = 0
        self._built_version = -1
        self._solvers: list[QpSolver] = []
        self.last_result: SolveResult | None = None
        self._rebuild()

    # ------------------------------------------------------------------ structure
    @property
    def tasks(self) -> dict[str, tuple[Task, int]]:
        """Task name -> (task, level)."""
        return dict(self._tasks)

    @property
    def contacts(self) -> dict[str, Contact]:
        """Active contacts by name, in force-variable order."""
        return dict(self._contacts)

    @property
    def constraints(self) -> list[Constraint]:
        return list(self._constraints)

    @property
    def layout(self) -> Layout:
        return self._layout

    def add_task(self, task, *, level: int = 1) -> None:
        """Add a task on priority ``level`` (1 = highest task level; level 0 is constraints)."""
        if int(level) != level or level < 1:
            raise InvalidInput(f"task level must be an integer >= 1, got {level!r}")
        if task.name in self._tasks:
            raise InvalidInput(
                f"a task named {task.name!r} exists already; task names: {list(self._tasks)}"
            )
        for frame in task.frames():
            self.robot.frame_id(frame)  # InvalidFrame lists the valid frames
        if not task.supports(self.formulation):
            raise StructureError(
                f"task {task.name!r} ({type(task).__name__}) does not support the "
                f"{self.formulation.name} formulation"
            )
        self._tasks[task.name] = (task, int(level))
        self._apply_change(lambda: self._tasks.pop(task.name))

    def remove_task(self, name: str) -> None:
        if name not in self._tasks:
            raise InvalidInput(f"no task named {name!r}; task names: {list(self._tasks)}")
        entry = self._tasks.pop(name)
        self._apply_change(lambda: self._tasks.__setitem__(name, entry))

    def add_contact(self, contact: Contact) -> None:
        """Activate a contact (its forces become variables from the next tick)."""
        if contact.name in self._contacts:
            raise InvalidInput(
                f"a contact named {contact.name!r} exists already; contacts: {list(self._contacts)}"
            )
        self.robot.frame_id(contact.frame)  # InvalidFrame lists the frames
        self._contacts[contact.name] = contact
        self._apply_change(lambda: self._contacts.pop(contact.name))

    def remove_contact(self, name: str) -> None:
        """Deactivate a contact (e.g. a foot lifting off)."""
        if name not in self._contacts:
            raise InvalidInput(f"no contact named {name!r}; contacts: {list(self._contacts)}")
        old = dict(self._contacts)
        del self._contacts[name]

        def undo():
            self._contacts.clear()
            self._contacts.update(old)

        self._apply_change(undo)

    def add_constraint(self, constraint: Constraint) -> None:
        self._constraints.append(constraint)
        self._apply_change(lambda: self._constraints.remove(constraint))

    def remove_constraint(self, name: str) -> None:
        names = [c.name for c in self._constraints]
        if name not in names:
            raise InvalidInput(f"no constraint named {name!r}; constraints: {names}")
        idx = names.index(name)
        c = self._constraints.pop(idx)
        self._apply_change(lambda: self._constraints.insert(idx, c))

    def _apply_change(self, undo) -> None:
        """Rebuild for the new structure; on error undo the change so nothing is half-applied."""
        try:
            self._rebuild()
        except Exception:
            undo()
            self._rebuild()
            raise

    def _rebuild(self) -> None:
        layout = Layout(self.robot.nv, list(self._contacts.values()), self.formulation)
        nx = layout.nx
        for task, _ in self._tasks.values():
            check = getattr(task, "check", None)
            if check is not None:
                check(layout)
        n_eq = [c.n_eq(layout) for c in self._constraints]
        n_in = [c.n_in(layout) for c in self._constraints]
        self._E = np.zeros((sum(n_eq), nx))
        self._e = np.zeros(sum(n_eq))
        self._C = np.zeros((sum(n_in), nx))
        self._lower = np.zeros(sum(n_in))
        self._upper = np.zeros(sum(n_in))
        self._blocks = []
        r_eq = r_in = 0
        for con, ke, ki in zip(self._constraints, n_eq, n_in, strict=True):
            block = (
                self._E[r_eq : r_eq + ke],
                self._e[r_eq : r_eq + ke],
                self._C[r_in : r_in + ki],
                self._lower[r_in : r_in + ki],
                self._upper[r_in : r_in + ki],
            )
            con.init(layout, *block)
            self._blocks.append((con, *block))
            r_eq += ke
            r_in += ki
        by_level: dict[int, list] = {}
        for task, level in self._tasks.values():
            by_level.setdefault(level, []).append(task)
        self._levels: list[LevelRows] = []
        self._task_blocks = []
        for level in sorted(by_level):
            tasks = by_level[level]
            m = sum(t.dim for t in tasks)
            A = np.zeros((m, nx))
            b = np.zeros(m)
            sw = np.zeros(m)
            slices = {}
            r = 0
            for t in tasks:
                slices[t.name] = slice(r, r + t.dim)
                self._task_blocks.append((t, A[r : r + t.dim], b[r : r + t.dim], sw[r : r + t.dim]))
                r += t.dim
            self._levels.append(
                LevelRows(
                    level,
                    tasks,
                    A,
                    b,
                    sw,
                    slices,
                    np.zeros((nx, nx)),
                    np.zeros(nx),
                    np.zeros((m, nx)),
                    np.array([slices[t.name].start for t in tasks], dtype=np.intp),
                )
            )
        # bands of higher levels, preallocated per level
        self._band_C = []
        for i in range(len(self._levels)):
            rows = sum(lv.A.shape[0] for lv in self._levels[:i])
            self._band_C.append(
                (
                    np.vstack([self._C, np.zeros((rows, nx))]),
                    np.concatenate([self._lower, np.zeros(rows)]),
                    np.concatenate([self._upper, np.zeros(rows)]),
                )
            )
        self._Jc = np.zeros(
            (
                layout.n_forces if self.formulation is Formulation.INVERSE_DYNAMICS else 0,
                self.robot.nv,
            )
        )
        self._dJc = np.zeros(self._Jc.shape[0])
        self._contact_rows: list[tuple[Contact, np.ndarray, np.ndarray]] = []
        r = 0
        if self.formulation is Formulation.INVERSE_DYNAMICS:
            for contact in layout.contacts:
                rows = slice(r, r + contact.dim)
                self._contact_rows.append((contact, self._Jc[rows], self._dJc[rows]))
                r += contact.dim
        self._layout = layout
        self._ctx = TickContext(self.state, layout, self.dt, self._Jc, self._dJc)
        self._solvers = [make_solver(self.solver_name, **self.solver_options) for _ in self._levels]
        self._reg = self.regularization * np.eye(nx)

    def set_rescue_solver(self, name: str | None) -> None:
        """The ``rescue_solver`` (see the class) from the next tick on; ``None`` for none.

        Raises:
            InvalidInput: ``"proxsuite"`` (the rescue solves the Jacobi-scaled problem through
                qpsolvers), or an unknown name (nothing is changed).
        """
        if name == "proxsuite":
            raise InvalidInput(
                "rescue_solver must be a qpsolvers back-end (it solves the Jacobi-scaled "
                "problem), e.g. 'daqp', or None; got 'proxsuite'"
            )
        self._rescue = None if name is None else make_solver(name, jacobi_scaling=True)

    @property
    def rescue_solver(self) -> str | None:
        """The rescue solver's name, or None."""
        return None if self._rescue is None else self._rescue.name

    def set_regularization(self, regularization: float) -> None:
        """The ``regularization`` ε of ``ε ‖x‖²`` (see the class) from the next tick on.

        Raises:
            InvalidInput: ε not a finite number > 0 (nothing is changed).
        """
        eps = _check_regularization(regularization)
        self.regularization = eps
        self._reg = eps * np.eye(self._layout.nx)

    def set_retry_regularization(self, regularization: float | None) -> None:
        """The ``retry_regularization`` (see the class) from the next tick on; ``None`` for
        no retry.

        Raises:
            InvalidInput: not ``None`` nor a finite number > 0 (nothing is changed).
        """
        if regularization is None:
            self.retry_regularization = None
            return
        eps = _check_regularization(regularization)
        if self._retry is None:
            # daqp as the main solver: its options (an iteration limit) hold for the retry too
            options = self.solver_options if self.solver_name == "daqp" else {}
            self._retry = make_solver("daqp", **options)
        self.retry_regularization = eps

    def reset_solver(self) -> None:
        """Forget the solvers' warm starts: the next tick solves from scratch (reproducible
        episodes start with it)."""
        self._solvers = [make_solver(self.solver_name, **self.solver_options) for _ in self._levels]

    # ------------------------------------------------------------------ the tick
    def build(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> QpProblem:
        """Update the state at (q, v, t) and assemble the QP (inspectable, not solved)."""
        self.state.update(q, v, t)
        return self._assemble()

    def _assemble(self) -> QpProblem:
        state = self.state
        for contact, Jrows, drows in self._contact_rows:
            Jrows[:] = contact.jacobian(state)
            if contact.uses_force_rows_for_motion:  # the drift is only needed by that constraint
                drows[:] = contact.drift(state)
        ctx = self._ctx
        for con, E, e, C, lo, up in self._blocks:
            con.fill(ctx, E, e, C, lo, up)
        for t, A, b, sw in self._task_blocks:
            t.fill(ctx, A, b)
            np.sqrt(t.weight, out=sw)
        for lv in self._levels:
            np.multiply(lv.A, lv.sqrt_weight[:, None], out=lv.Aw)
            np.matmul(lv.Aw.T, lv.Aw, out=lv.H)
            lv.H += self._reg
            np.matmul(lv.Aw.T, lv.b * lv.sqrt_weight, out=lv.g)
            np.negative(lv.g, out=lv.g)
        return QpProblem(
            self._layout,
            self._E,
            self._e,
            self._C,
            self._lower,
            self._upper,
            self._levels,
            self.regularization,
        )

    def solve(self, q: np.ndarray, v: np.ndarray, t: float = 0.0) -> SolveResult:
        """One tick: update, assemble, solve the cascade, recover τ. Never returns NaN τ."""
        t0 = time.perf_counter()
        problem = self.build(q, v, t)
        result = self.solve_problem(problem)
        result.tick_time = time.perf_counter() - t0
        self.last_result = result
        return result

    def solve_problem(self, problem: QpProblem) -> SolveResult:
        """Solve an assembled problem (the cascade) and turn x into torques."""
        reports: list[LevelReport] = []
        x = None
        x_levels: dict[int, np.ndarray] = {}
        total = 0.0
        if not problem.levels:
            return self._fallback("no task: nothing to solve", reports, 0.0)
        tol = self.cascade_tolerance
        status = "solved"
        for i, lv in enumerate(problem.levels):
            if i == 0:
                C, lo, up = problem.C, problem.lower, problem.upper
            else:
                C, lo, up = self._band_C[i]
                n0 = problem.C.shape[0]
                C[:n0] = problem.C
                lo[:n0] = problem.lower
                up[:n0] = problem.upper
                r = n0
                for prev in problem.levels[:i]:
                    m = prev.A.shape[0]
                    C[r : r + m] = prev.A
                    center = prev.A @ x_levels[prev.level]
                    lo[r : r + m] = center - tol
                    up[r : r + m] = center + tol
                    r += m
            sol = self._solvers[i].solve(lv.H, lv.g, problem.E, problem.e, C, lo, up)
            if not sol.found and self._backup is not None:
                first = sol
                sol = self._backup.solve(lv.H, lv.g, problem.E, problem.e, C, lo, up)
                sol.status = f"{first.status}; backup {self._backup.name}: {sol.status}"
                sol.solve_time += first.solve_time
            if not sol.found and self._rescue is not None:
                # ill-conditioned (not infeasible) problems: the same QP with its variables
                # scaled to a unit Hessian diagonal (tried after them: ticks the others solve are
                # unchanged)
                failed = sol
                sol = self._rescue.solve(lv.H, lv.g, problem.E, problem.e, C, lo, up)
                sol.status = f"{failed.status}; rescue {self._rescue.name}: {sol.status}"
                sol.solve_time += failed.solve_time
            retried = False
            if not sol.found and self.retry_regularization is not None and self._retry:
                retried = True
                failed = sol
                extra = self.retry_regularization - problem.regularization
                H = lv.H + extra * np.eye(lv.H.shape[0]) if extra > 0 else lv.H
                sol = self._retry.solve(H, lv.g, problem.E, problem.e, C, lo, up)
                sol.status = (
                    f"{failed.status}; retry {self._retry.name} with regularization "
                    f"{self.retry_regularization:g}: {sol.status}"
                )
                sol.solve_time += failed.solve_time
            total += sol.solve_time
            reports.append(
                LevelReport(
                    lv.level, sol.found, sol.status, sol.solve_time, sol.iterations, retried
                )
            )
            if not sol.found:
                if i == 0:
                    return self._fallback(
                        f"level {lv.level} QP failed: {sol.status}", reports, total
                    )
                status = (
                    f"level {lv.level} QP failed ({sol.status}); using the solution of level "
                    f"{problem.levels[i - 1].level}"
                )
                break
            x = cast(np.ndarray, sol.x)  # a found solution always carries x
            x_levels[lv.level] = x
        return self._result(x, status, reports, total)

    def _result(self, x, status, reports, solve_time) -> SolveResult:
        state, layout = self.state, self._layout
        residuals = {}
        for lv in self._levels:
            r = lv.A @ x
            r -= lv.b
            norms = np.sqrt(np.add.reduceat(r * r, lv.starts))
            for task, norm in zip(lv.tasks, norms.tolist(), strict=True):
                residuals[task.name] = norm
                if getattr(task, "force_task", False):
                    task.error = -r[lv.slices[task.name]]  # force error at the solution
        if self.formulation is Formulation.INVERSE_DYNAMICS:
            qdd = x[: layout.nv]
            lam = x[layout.nv :]
            gen = state.M @ qdd + state.h
            if layout.n_forces:
                gen = gen - self._Jc.T @ lam
            tau = gen[self.robot.v_joints]
            forces = {c.name: x[layout.force_slices[c.name]].copy() for c in layout.contacts}
            if not np.isfinite(tau.sum()):
                return self._fallback("non-finite torque from the QP solution", reports, solve_time)
            return SolveResult(
                True,
                status,
                tau,
                qdd=qdd.copy(),
                forces=forces,
                solve_time=solve_time,
                residuals=residuals,
                levels=reports,
                x=x,
            )
        tau = self._safe_torque()
        return SolveResult(
            True,
            status,
            tau,
            v=x.copy(),
            solve_time=solve_time,
            residuals=residuals,
            levels=reports,
            x=x,
        )

    def _safe_torque(self) -> np.ndarray:
        """Gravity compensation plus joint damping, within the effort limits."""
        a = self.robot.actuated_v
        tau = self.state.gravity[a] - self.fallback_damping * self.state.v[a]
        lim = self.robot.effort_limit
        has = lim > 0
        tau[has] = np.clip(tau[has], -lim[has], lim[has])
        return tau

    def _fallback(self, why: str, reports, solve_time) -> SolveResult:
        return SolveResult(
            False, why, self._safe_torque(), solve_time=solve_time, levels=reports, fallback=True
        )

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float | None = None) -> np.ndarray:
        """``q ⊕ v dt`` on the configuration manifold (for velocity IK)."""
        return pin.integrate(self.robot.model, q, v * (self.dt if dt is None else dt))

    # ------------------------------------------------------------------ status
    def status(self) -> str:
        """A table of every task: level, weight, error norm with units, residual; and contacts."""
        res = self.last_result.residuals if self.last_result else {}
        lines = [
            f"{'task':<24} {'level':>5} {'weight':>10} {'|error|':>12} {'unit':<7} {'residual':>10}"
        ]
        for name, (task, level) in sorted(self._tasks.items(), key=lambda kv: (kv[1][1], kv[0])):
            w = task.weight
            wtxt = f"{w[0]:.3g}" if np.all(w == w[0]) else "per-row"
            err = float(np.linalg.norm(task.error))
            lines.append(
                f"{name:<24} {level:>5} {wtxt:>10} {err:>12.4g} {task.unit:<7} "
                f"{res.get(name, float('nan')):>10.3g}"
            )
        for c in self._contacts.values():
            f = self.last_result.forces.get(c.name) if self.last_result else None
            ftxt = (
                "-"
                if f is None
                else np.array2string(np.asarray(c.normal_forces(f, self.state)), precision=2)
            )
            lines.append(f"contact {c.name:<16} normal force [N]: {ftxt}")
        if self.last_result is not None:
            lines.append(f"last tick: {self.last_result.status}")
        return "\n".join(lines)
