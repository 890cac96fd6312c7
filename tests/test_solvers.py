"""QP back-ends agree, detect infeasibility, and fail with helpful messages."""

import numpy as np
import pytest
import qpsolvers
from core_models import panda, panda_q

from wbc import InvalidInput, SolverNotFound, WholeBodyController
from wbc.solvers import ProxsuiteSolver, QpSolution, QpsolversSolver, make_solver
from wbc.tasks import FrameTask, PostureTask

# exact active-set solvers (osqp is first-order, 1e-3 accurate by default)
OTHERS = [s for s in ("daqp", "quadprog") if s in qpsolvers.available_solvers]


def random_qp(rng, n=12, n_eq=3, n_in=10):
    """A well-posed QP whose feasible set contains x0."""
    L = rng.normal(size=(n, n))
    H = L @ L.T + n * np.eye(n)
    g = rng.normal(size=n)
    x0 = rng.normal(size=n)
    E = rng.normal(size=(n_eq, n))
    e = E @ x0
    C = rng.normal(size=(n_in, n))
    Cx = C @ x0
    lower = Cx - rng.uniform(0.0, 1.0, n_in)
    upper = Cx + rng.uniform(0.0, 1.0, n_in)
    lower[:2] = -np.inf  # one-sided rows
    return H, g, E, e, C, lower, upper


def test_at_least_one_other_backend_is_installed():
    assert OTHERS, f"no qpsolvers back-end besides proxsuite: {qpsolvers.available_solvers}"


@pytest.mark.parametrize("name", OTHERS)
def test_backends_agree_on_random_qps(name):
    rng = np.random.default_rng(3)
    prox = ProxsuiteSolver()
    other = QpsolversSolver(name)
    tol = 1e-6
    for _ in range(20):
        qp = random_qp(rng)
        a = prox.solve(*qp)
        b = other.solve(*qp)
        assert a.found and b.found, (a.status, b.status)
        np.testing.assert_allclose(a.x, b.x, atol=tol, rtol=tol)


def test_warm_started_proxsuite_matches_cold():
    rng = np.random.default_rng(4)
    warm = ProxsuiteSolver()
    for _ in range(10):
        qp = random_qp(rng)
        a = warm.solve(*qp)
        b = ProxsuiteSolver().solve(*qp)
        assert a.found and b.found
        np.testing.assert_allclose(a.x, b.x, atol=1e-7)
    assert warm.n_builds <= 1 + warm.n_cold_retries  # built once, then updated


def test_infeasible_problems_are_reported():
    n = 3
    H, g = np.eye(n), np.zeros(n)
    no_eq = (np.zeros((0, n)), np.zeros(0))
    C = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    lower = np.array([1.0, -np.inf])
    upper = np.array([np.inf, 0.0])  # x0 >= 1 and x0 <= 0
    for solver in [ProxsuiteSolver(), *[QpsolversSolver(s) for s in OTHERS]]:
        sol = solver.solve(H, g, *no_eq, C, lower, upper)
        assert not sol.found
        assert sol.x is None
    # empty bounds (lower > upper) are caught before the solver runs
    sol = ProxsuiteSolver().solve(H, g, *no_eq, C[:1], np.array([2.0]), np.array([1.0]))
    assert not sol.found and "lower 2 > upper 1" in sol.status


def test_unknown_solver_lists_installed_ones():
    with pytest.raises(SolverNotFound, match="installed:.*daqp"):
        make_solver("not_a_solver")
    with pytest.raises(SolverNotFound, match="not_a_solver"):
        WholeBodyController(panda(), solver="not_a_solver")


@pytest.mark.parametrize("name", OTHERS[:1])
def test_controller_backends_give_the_same_torque(name):
    robot = panda()
    results = []
    for solver in ("proxsuite", name):
        ctrl = WholeBodyController(robot, solver=solver)
        hand = FrameTask("hand", "panda_hand_tcp", kp=100.0)
        ctrl.add_task(hand)
        ctrl.add_task(PostureTask("posture", robot, kp=10.0, weight=1e-2))
        q = panda_q()
        ctrl.state.update(q, np.zeros(7))
        T = ctrl.state.placement("panda_hand_tcp").copy()
        T.translation += [0.05, -0.05, 0.02]
        hand.set_target(T)
        results.append(ctrl.solve(q, np.zeros(7)))
    assert all(r.found for r in results)
    np.testing.assert_allclose(results[0].tau, results[1].tau, atol=1e-5)


def _kkt_residual(x, H, g, C, lower, upper, active_tol=1e-7):
    """Optimality certificate of a QP with inequalities only: the stationarity residual
    ‖H x + g + Aᵀ μ‖ / ‖g‖ over multipliers μ >= 0 of the active rows (NNLS), A the active
    rows of C (upper bounds) and of -C (lower bounds)."""
    from scipy.optimize import nnls

    cx = C @ x
    tol = active_tol * (1.0 + np.abs(cx))
    at_upper = np.isfinite(upper) & (cx > upper - tol)
    at_lower = np.isfinite(lower) & (cx < lower + tol)
    A = np.vstack((C[at_upper], -C[at_lower]))
    grad = H @ x + g
    if A.shape[0] == 0:
        return float(np.linalg.norm(grad) / np.linalg.norm(g))
    _, res = nnls(A.T, -grad)
    return float(res / np.linalg.norm(g))


def test_jacobi_scaling_solves_the_ill_conditioned_cuboid_grasp_qp():
    """A Goal-state QP of the TriFinger cuboid (15 variables: 9 joint accelerations, two
    contact forces; friction pyramids, normal-force bounds, torque and joint limits), caught
    where the controller fell back to the safe torque. Feasible, but its Hessian's condition
    number is ~2e14: the contact forces are weighed ~1e9, the grasping fingers' accelerations
    only by the regulariser. Scaled to a unit Hessian diagonal, daqp solves it; the solution
    satisfies the constraints and the KKT conditions."""
    from pathlib import Path

    data = np.load(Path(__file__).parent / "data" / "cuboid_grasp_qp.npz")
    H, g, E, e, C, lower, upper = (data[k] for k in ("H", "g", "E", "e", "C", "lower", "upper"))
    assert np.linalg.cond(H) > 1e13
    d = 1.0 / np.sqrt(np.diag(H))
    assert np.linalg.cond(d[:, None] * H * d[None, :]) < 1e11
    sol = QpsolversSolver("daqp", jacobi_scaling=True).solve(H, g, E, e, C, lower, upper)
    assert sol.found, sol.status
    assert sol.violation < 1e-9
    assert "Jacobi-scaled" in sol.status
    assert _kkt_residual(sol.x, H, g, C, lower, upper) < 1e-6
    moved = sol.x.copy()
    moved[9] += 1e-3  # 1 mN off in one contact force: the certificate sees it
    assert _kkt_residual(moved, H, g, C, lower, upper) > 1e-4
    # on a well-posed problem the scaled solve gives the unscaled solution
    H2, g2, E2, e2, C2, lo2, up2 = random_qp(np.random.default_rng(4))
    plain = QpsolversSolver("daqp").solve(H2, g2, E2, e2, C2, lo2, up2)
    scaled = QpsolversSolver("daqp", jacobi_scaling=True).solve(H2, g2, E2, e2, C2, lo2, up2)
    np.testing.assert_allclose(scaled.x, plain.x, atol=1e-8)


def test_rescue_solver_must_be_a_qpsolvers_backend():
    with pytest.raises(InvalidInput, match="rescue_solver must be a qpsolvers back-end"):
        WholeBodyController(panda(), rescue_solver="proxsuite")
    with pytest.raises(SolverNotFound, match="not installed"):
        WholeBodyController(panda(), rescue_solver="no_such_solver")


def test_set_rescue_solver_switches_it_and_rejects_bad_names_unchanged():
    ctrl = WholeBodyController(panda(), rescue_solver=None)
    assert ctrl.rescue_solver is None
    ctrl.set_rescue_solver("daqp")
    assert ctrl.rescue_solver == "daqp"
    with pytest.raises(InvalidInput, match="rescue_solver must be a qpsolvers back-end"):
        ctrl.set_rescue_solver("proxsuite")
    with pytest.raises(SolverNotFound, match="not installed"):
        ctrl.set_rescue_solver("no_such_solver")
    assert ctrl.rescue_solver == "daqp"  # unchanged by the bad names
    ctrl.set_rescue_solver(None)
    assert ctrl.rescue_solver is None


def test_set_regularization_changes_the_next_hessian_and_rejects_bad_values_unchanged():
    robot = panda()
    ctrl = WholeBodyController(robot)
    ctrl.add_task(PostureTask("posture", robot, kp=10.0))
    q, v = panda_q(), np.zeros(robot.nv)
    H0 = ctrl.build(q, v).levels[0].H.copy()
    ctrl.set_regularization(1e-3)
    assert ctrl.regularization == 1e-3
    H1 = ctrl.build(q, v).levels[0].H
    np.testing.assert_allclose(H1 - H0, (1e-3 - 1e-6) * np.eye(H0.shape[0]), atol=1e-12)
    for bad in (0.0, -1e-4, float("nan"), float("inf"), "abc", None):
        with pytest.raises(InvalidInput, match="regularization must be a finite number > 0"):
            ctrl.set_regularization(bad)
        assert ctrl.regularization == 1e-3
    np.testing.assert_allclose(ctrl.build(q, v).levels[0].H, H1)  # unchanged
    with pytest.raises(InvalidInput, match="regularization must be a finite number > 0"):
        WholeBodyController(robot, regularization=float("inf"))


class _AlwaysFails:
    """A solver that fails every QP (as daqp does when it cycles to its iteration limit)."""

    name = "always_fails"

    def solve(self, H, g, E, e, C, lower, upper):
        return QpSolution(False, None, "not solved (test)", 0.0)


def test_retry_regularization_solves_a_failed_tick_with_the_larger_epsilon_only():
    robot = panda()
    ctrl = WholeBodyController(robot, backup_solver=None, rescue_solver=None)
    ctrl.add_task(PostureTask("posture", robot, kp=10.0))
    q, v = panda_q(), 0.1 * np.ones(robot.nv)
    assert ctrl.retry_regularization is None
    problem = ctrl.build(q, v)
    ctrl._solvers = [_AlwaysFails()]
    failed = ctrl.solve_problem(problem)
    assert failed.fallback and not failed.retried  # no retry: the safe torque

    ctrl.set_retry_regularization(1e-2)
    problem = ctrl.build(q, v)
    lv = problem.levels[0]
    H = lv.H.copy()
    result = ctrl.solve_problem(problem)
    assert result.found and not result.fallback
    assert result.retried and result.levels[0].retried
    assert "retry daqp with regularization 0.01: solved" in result.levels[0].status
    # the solution of the same QP with ε = 1e-2 in place of the tick's 1e-6
    expected = make_solver("daqp").solve(
        H + (1e-2 - 1e-6) * np.eye(H.shape[0]),
        lv.g,
        problem.E,
        problem.e,
        problem.C,
        problem.lower,
        problem.upper,
    )
    np.testing.assert_allclose(result.x, expected.x, atol=1e-9)
    unregularized = make_solver("daqp").solve(
        H, lv.g, problem.E, problem.e, problem.C, problem.lower, problem.upper
    )
    assert np.max(np.abs(unregularized.x - result.x)) > 1e-6  # the retry's ε did act
    np.testing.assert_array_equal(problem.levels[0].H, H)  # the tick's H is left as it was
    # a retry that fails too: the safe torque, the level marked as retried, the tick not
    retry = ctrl._retry
    ctrl._retry = _AlwaysFails()
    both_failed = ctrl.solve_problem(ctrl.build(q, v))
    assert both_failed.fallback and not both_failed.retried and both_failed.levels[0].retried
    ctrl._retry, ctrl._solvers = retry, [make_solver("daqp")]
    plain = ctrl.solve_problem(ctrl.build(q, v))  # solved at once: no retry
    assert plain.found and not plain.retried and not plain.levels[0].retried

    for bad in (0.0, -1e-4, float("nan"), float("inf"), "abc"):
        with pytest.raises(InvalidInput, match="regularization must be a finite number > 0"):
            ctrl.set_retry_regularization(bad)
        assert ctrl.retry_regularization == 1e-2  # unchanged
    ctrl.set_retry_regularization(None)
    assert ctrl.retry_regularization is None
    with pytest.raises(InvalidInput, match="regularization must be a finite number > 0"):
        WholeBodyController(robot, retry_regularization=-1.0)


def test_solver_options_reach_the_main_solver_and_bad_ones_are_named():
    robot = panda()
    ctrl = WholeBodyController(robot, solver="daqp", solver_options={"iter_limit": 200})
    ctrl.add_task(PostureTask("posture", robot, kp=10.0))
    assert ctrl.solve(panda_q(), np.zeros(robot.nv)).found
    assert ctrl.solver_options == {"iter_limit": 200}
    assert all(s.options == {"iter_limit": 200} for s in ctrl._solvers)
    ctrl.reset_solver()
    assert all(s.options == {"iter_limit": 200} for s in ctrl._solvers)
    # the regularised retry (daqp) takes the main daqp's options; behind proxsuite it has none
    ctrl.set_retry_regularization(1e-4)
    assert ctrl._retry is not None and ctrl._retry.options == {"iter_limit": 200}
    other = WholeBodyController(robot, retry_regularization=1e-4)
    assert other._retry is not None and other._retry.options == {}
    # the limit acts: one iteration is too few for a QP with constraints to activate
    rng = np.random.default_rng(3)
    H, g, E, e, C, lo, up = random_qp(rng)
    assert make_solver("daqp").solve(H, g, E, e, C, lo, up).found
    assert not make_solver("daqp", iter_limit=1).solve(H, g, E, e, C, lo, up).found
    for name, bad, match in (
        ("daqp", {"no_such_option": 1}, "are not options of 'daqp'"),
        ("proxsuite", {"no_such_option": 1}, "are not options of 'proxsuite'"),
        ("daqp", [("iter_limit", 200)], "solver_options must be a mapping"),
    ):
        with pytest.raises(InvalidInput, match=match):
            WholeBodyController(robot, solver=name, solver_options=bad)
