"""QP back-ends: a persistent, warm-started proxsuite solver and the generic qpsolvers one.

Both solve

.. math:: \\min_x ½ xᵀ H x + gᵀ x \\quad s.t. \\quad E x = e, \\; l \\le C x \\le u

and return a :class:`QpSolution`. The solution's constraint violation is checked after every
solve, whatever the back-end says, so an infeasible problem is always reported as not found.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
import proxsuite

from .errors import InvalidInput, SolverNotFound

_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_MAX_ITER = proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
_STATUS_NAMES = {v: k for k, v in proxsuite.proxqp.QPSolverOutput.__members__.items()}

__all__ = [
    "QpSolution",
    "QpSolver",
    "ProxsuiteSolver",
    "QpsolversSolver",
    "make_solver",
    "SOLVER_NAMES",
]


@dataclass
class QpSolution:
    """Result of one QP solve.

    Attributes:
        found: a solution that satisfies the constraints within ``tolerance``.
        x: the solution (n,), or ``None`` when not found.
        status: the back-end's status word, or why the solution was rejected.
        solve_time: wall time of the solve call [s].
        iterations: back-end iterations (0 when unknown).
        violation: max constraint violation of x (``inf`` without x).
    """

    found: bool
    x: np.ndarray | None
    status: str
    solve_time: float
    iterations: int = 0
    violation: float = float("inf")


def constraint_violation(x, E, e, C, lower, upper) -> float:
    """Largest violation of ``E x = e`` and ``lower <= C x <= upper`` at x."""
    worst = 0.0
    if E.shape[0]:
        worst = float(np.max(np.abs(E @ x - e)))
    if C.shape[0]:
        Cx = C @ x
        worst = max(worst, float(np.max(lower - Cx)), float(np.max(Cx - upper)))
    return worst


class QpSolver(ABC):
    """Interface: ``solve(H, g, E, e, C, lower, upper) -> QpSolution``."""

    name = "base"

    def __init__(self, tolerance: float = 1e-6):
        self.tolerance = float(tolerance)

    @abstractmethod
    def solve(self, H, g, E, e, C, lower, upper) -> QpSolution:
        """Solve the QP; never raises on a hard or infeasible problem (``found`` says)."""

    def _check(self, x, E, e, C, lower, upper, status, solve_time, iterations) -> QpSolution:
        if x is None or not np.all(np.isfinite(x)):
            return QpSolution(False, None, f"{status} (no finite solution)", solve_time, iterations)
        viol = constraint_violation(x, E, e, C, lower, upper)
        if viol > self.tolerance:
            return QpSolution(
                False,
                None,
                f"{status} but constraints violated by {viol:.3g}",
                solve_time,
                iterations,
                viol,
            )
        return QpSolution(True, x, status, solve_time, iterations, viol)


class ProxsuiteSolver(QpSolver):
    """proxsuite's dense ProxQP, built once per problem size and warm-started.

    The solver object is rebuilt only when the numbers of variables or constraints change;
    otherwise each tick is ``update`` + ``solve`` starting from the previous solution.

    Args:
        eps_abs: absolute tolerance of proxsuite.
        eps_rel: relative tolerance of proxsuite.
        max_iter: limit of proxsuite's outer iterations.
        max_iter_in: limit of its inner iterations per outer one.
        tolerance: accepted constraint violation of the returned solution.
    """

    name = "proxsuite"

    def __init__(
        self,
        *,
        eps_abs: float = 1e-8,
        eps_rel: float = 1e-10,
        max_iter: int = 1000,
        max_iter_in: int = 100,
        tolerance: float = 1e-6,
    ):
        super().__init__(tolerance)
        self.max_iter_in = int(max_iter_in)
        self.eps_abs = float(eps_abs)
        self.eps_rel = float(eps_rel)
        self.max_iter = int(max_iter)
        self._qp: Any = None  # proxsuite.proxqp.dense.QP once built
        self._dims: tuple[int, int, int] | None = None
        self.n_builds = 0
        self.n_cold_retries = 0

    def _usable(self, info) -> bool:
        """Solved, or stopped by the iteration limit at a point that satisfies the constraints
        within ``tolerance`` and is (near) optimal: proxsuite's absolute tolerances are strict
        for problems with forces of hundreds of newtons, and such a point is a valid command."""
        if info.status == _SOLVED:
            return True
        return (
            info.status == _MAX_ITER
            and float(info.pri_res) <= self.tolerance
            and float(info.dua_res) <= 1e3 * self.eps_abs
        )

    def reset(self) -> None:
        """Forget the solver object (the next solve builds a new one)."""
        self._qp = None
        self._dims = None

    def solve(self, H, g, E, e, C, lower, upper) -> QpSolution:
        dims = (H.shape[0], E.shape[0], C.shape[0])
        if (lower > upper).any():
            i = int(np.argmax(lower - upper))
            return QpSolution(
                False,
                None,
                f"empty bounds: row {i} has lower {lower[i]:.6g} > upper {upper[i]:.6g}",
                0.0,
            )
        t0 = time.perf_counter()
        args = (
            H,
            g,
            E if dims[1] else None,
            e if dims[1] else None,
            C if dims[2] else None,
            lower if dims[2] else None,
            upper if dims[2] else None,
        )
        warm = self._qp is not None and dims == self._dims
        if warm:
            self._qp.update(*args)
            self._qp.solve()
            if not self._usable(self._qp.results.info):
                # a warm start (stale preconditioner and proximal parameters from a different
                # problem) can end in a false infeasibility: retry once from scratch
                self.n_cold_retries += 1
                warm = False
        if not warm:
            qp = proxsuite.proxqp.dense.QP(*dims)
            qp.settings.eps_abs = self.eps_abs
            # relative tolerance on top of the absolute one: with weights spanning 1e-6..1e6 the
            # absolute dual residual alone can stall above eps_abs
            qp.settings.eps_rel = self.eps_rel
            # proxsuite's default primal-infeasibility threshold (1e-4) declares feasible
            # cascade levels (bands of width 2e-6) infeasible: be strict
            qp.settings.eps_primal_inf = 1e-12
            qp.settings.max_iter = self.max_iter
            # max_iter bounds the outer iterations only; bound the inner ones too, so that a
            # hard tick costs milliseconds, not seconds (1000 x 1500 inner iterations seen)
            qp.settings.max_iter_in = self.max_iter_in
            qp.settings.verbose = False
            # H is positive definite by construction (regularised): the problem can't be
            # unbounded, so don't let a tiny eigenvalue pass for dual infeasibility
            qp.settings.eps_dual_inf = 1e-16
            qp.init(*args)
            qp.solve()
            # warm start only once a previous result exists (proxsuite 0.8 crashes otherwise)
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._qp, self._dims = qp, dims
            self.n_builds += 1
        elapsed = time.perf_counter() - t0
        info = self._qp.results.info
        status = _STATUS_NAMES.get(info.status) or str(info.status).split(".")[-1]
        if not self._usable(info):
            self.reset()  # do not warm start from a failed solve
            return QpSolution(False, None, status, elapsed, int(info.iter))
        x = self._qp.results.x.copy()
        # proxsuite's primal residual is measured on the unscaled problem (max violation of
        # E x = e and l <= C x <= u): no need to recompute it here
        violation = float(info.pri_res)
        if not (violation <= self.tolerance and np.isfinite(x.sum())):
            return QpSolution(
                False,
                None,
                f"{status} but constraints violated by {violation:.3g}",
                elapsed,
                int(info.iter),
                violation,
            )
        return QpSolution(True, x, status, elapsed, int(info.iter), violation)


class QpsolversSolver(QpSolver):
    """Any solver installed for ``qpsolvers``, chosen by name (daqp, quadprog, osqp, ...).

    Args:
        name: the qpsolvers back-end.
        tolerance: accepted constraint violation of the returned solution.
        jacobi_scaling: solve for ``y = x / d`` with ``d_i = 1 / sqrt(H_ii)`` (the Hessian's
            diagonal scaled to 1; the minimiser is the same). A QP whose variables differ in
            scale by many orders (contact forces weighed ~1e9, joint accelerations ~1e2) can
            have a condition number past 1e14, where active-set and proximal solvers fail;
            scaled, the same problem is well posed. The solution is checked on the original
            constraints.
        options: passed on to ``qpsolvers.solve_problem``.
    """

    def __init__(
        self, name: str, *, tolerance: float = 1e-6, jacobi_scaling: bool = False, **options
    ):
        import qpsolvers

        if name not in qpsolvers.available_solvers:
            raise SolverNotFound(
                f"qpsolvers solver {name!r} is not installed; installed: "
                f"{sorted(qpsolvers.available_solvers)}; install more with e.g. "
                f"pip install qpsolvers[{name}] (or the solver's own package)"
            )
        super().__init__(tolerance)
        self.name = name
        self.jacobi_scaling = bool(jacobi_scaling)
        self.options = options

    def solve(self, H, g, E, e, C, lower, upper) -> QpSolution:
        if np.any(lower > upper):
            i = int(np.argmax(lower - upper))
            return QpSolution(False, None, f"empty bounds: row {i}", 0.0)
        if not self.jacobi_scaling:
            x, status, elapsed = self._solve(H, g, E, e, C, lower, upper)
            return self._check(x, E, e, C, lower, upper, status, elapsed, 0)
        diag = np.diag(H)
        d = np.ones_like(diag)
        positive = diag > 0
        d[positive] = 1.0 / np.sqrt(diag[positive])
        y, status, elapsed = self._solve(
            d[:, None] * H * d[None, :], d * g, E * d[None, :], e, C * d[None, :], lower, upper
        )
        x = None if y is None else d * y
        return self._check(x, E, e, C, lower, upper, f"{status} (Jacobi-scaled)", elapsed, 0)

    def _solve(self, H, g, E, e, C, lower, upper) -> tuple[np.ndarray | None, str, float]:
        import qpsolvers

        up = np.isfinite(upper)
        lo = np.isfinite(lower)
        G = np.vstack((C[up], -C[lo])) if C.shape[0] else None
        h = np.concatenate((upper[up], -lower[lo])) if C.shape[0] else None
        if G is not None and G.shape[0] == 0:
            G, h = None, None
        problem = qpsolvers.Problem(
            H, g, G, h, E if E.shape[0] else None, e if E.shape[0] else None
        )
        t0 = time.perf_counter()
        sol = qpsolvers.solve_problem(problem, solver=self.name, **self.options)
        elapsed = time.perf_counter() - t0
        return (sol.x if sol.found else None), ("solved" if sol.found else "not solved"), elapsed


#: names accepted by :func:`make_solver` besides the qpsolvers back-ends
SOLVER_NAMES = ("proxsuite",)


def make_solver(name: str = "proxsuite", **options) -> QpSolver:
    """A solver by name: ``"proxsuite"`` (persistent dense ProxQP) or any qpsolvers back-end."""
    if not isinstance(name, str):
        raise InvalidInput(f"solver name must be a string, got {name!r}")
    if name == "proxsuite":
        return ProxsuiteSolver(**options)
    return QpsolversSolver(name, **options)
