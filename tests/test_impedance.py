"""Cartesian impedance: critical damping, closed-loop eigenvalues, step response, continuity."""

import numpy as np
import pytest
from scipy.linalg import expm

from wbc.control import TaskController
from wbc.errors import InvalidInput, InvalidShape
from wbc.impedance import CartesianImpedance, critical_damping

STIFFNESS = np.array([800.0, 600.0, 1000.0, 40.0, 30.0, 50.0])  # [N/m]×3, [N·m/rad]×3


def _coupled_inertia(seed: int = 0, dim: int = 6) -> np.ndarray:
    """A symmetric positive definite Λ with strong off-diagonal coupling."""
    a = np.random.default_rng(seed).normal(size=(dim, dim))
    return a @ a.T / dim + 0.5 * np.eye(dim)


def _closed_loop(Lambda, stiffness, damping):
    """State matrix of Λ ẍ + D ẋ + K x = 0 (the error x = −e, regulated to 0)."""
    n = len(stiffness)
    return np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(Lambda, np.diag(stiffness)), -np.linalg.solve(Lambda, damping)],
        ]
    )


def _sqrtm(Lambda):
    w, u = np.linalg.eigh(Lambda)
    return (u * np.sqrt(w)) @ u.T


def test_is_a_task_controller():
    assert isinstance(CartesianImpedance(100.0, damping=1.0), TaskController)


@pytest.mark.parametrize(
    ("lam", "k", "zeta"), [(2.0, 500.0, 1.0), (0.3, 40.0, 0.7), (5.0, 0.0, 1.0)]
)
def test_scalar_critical_damping_is_2_zeta_sqrt_lambda_k(lam, k, zeta):
    d = critical_damping(np.array([[lam]]), k, zeta)
    np.testing.assert_allclose(d, [[2.0 * zeta * np.sqrt(lam * k)]], rtol=1e-12)


def test_diagonal_inertia_gives_per_axis_formula():
    lam = np.array([1.5, 2.0, 3.0])
    k = np.array([100.0, 400.0, 900.0])
    d = critical_damping(np.diag(lam), k)
    np.testing.assert_allclose(d, np.diag(2.0 * np.sqrt(lam * k)), rtol=1e-12)


def test_matrix_closed_loop_eigenvalues_are_real_negative_and_double():
    lam = _coupled_inertia()
    d = critical_damping(lam, STIFFNESS)
    np.testing.assert_allclose(d, d.T, atol=1e-12)
    eig = np.linalg.eigvals(_closed_loop(lam, STIFFNESS, d))
    # (Λ½ s + K½)² = Λ s² + D s + K: the roots are those of det(Λ½ s + K½), each twice
    expected = -np.linalg.eigvals(np.linalg.solve(_sqrtm(lam), np.diag(np.sqrt(STIFFNESS))))
    expected = np.sort(np.repeat(expected.real, 2))
    assert np.max(np.abs(eig.imag) / np.abs(eig.real)) < 1e-6
    assert np.all(eig.real < 0.0)
    np.testing.assert_allclose(np.sort(eig.real), expected, rtol=1e-6)
    # under-damping gives complex pairs
    eig_under = np.linalg.eigvals(_closed_loop(lam, STIFFNESS, 0.5 * d))
    assert np.max(np.abs(eig_under.imag) / np.abs(eig_under.real)) > 0.5


def _step_response(Lambda, stiffness, damping, axis, duration=3.0, dt=1e-3):
    """Displacement x(t) (n_steps, n) after an initial 1 cm offset on ``axis``, at rest."""
    n = len(stiffness)
    step = expm(_closed_loop(Lambda, stiffness, damping) * dt)
    s = np.zeros(2 * n)
    s[axis] = 0.01
    out = np.empty((int(round(duration / dt)) + 1, n))
    for i in range(out.shape[0]):
        out[i] = s[:n]
        s = step @ s
    return out


def _settling_time(x, tol, dt=1e-3):
    outside = np.nonzero(np.abs(x) > tol)[0]
    return (outside[-1] + 1) * dt


def test_scalar_step_response_is_fastest_without_overshoot():
    lam, k = np.array([[2.0]]), np.array([500.0])
    x = {z: _step_response(lam, k, critical_damping(lam, k, z), 0)[:, 0] for z in (0.8, 1.0, 1.3)}
    assert x[1.0].min() >= 0.0  # no overshoot
    assert x[0.8].min() < -1e-4  # 1.5 % overshoot
    # 1 % settling: critical beats over-damping (and the under-damped one rings)
    assert _settling_time(x[1.0], 1e-4) < _settling_time(x[1.3], 1e-4)
    # analytic critically damped response x0 (1 + ω t) e^{−ω t}, ω = sqrt(k/λ)
    w = np.sqrt(500.0 / 2.0)
    t = np.arange(len(x[1.0])) * 1e-3
    np.testing.assert_allclose(x[1.0], 0.01 * (1 + w * t) * np.exp(-w * t), atol=1e-12)


@pytest.mark.parametrize("axis", range(6))
def test_matrix_step_response_has_no_overshoot(axis):
    # measured for this coupled Λ (and 20 random seeds, worst overshoot 0), not a theorem:
    # the double real roots rule out ringing, per-axis overshoot is checked by simulation
    lam = _coupled_inertia()
    crit = _step_response(lam, STIFFNESS, critical_damping(lam, STIFFNESS), axis)
    under = _step_response(lam, STIFFNESS, critical_damping(lam, STIFFNESS, 0.7), axis)
    assert crit[:, axis].min() > -1e-9
    assert under[:, axis].min() < -1e-5
    assert np.max(np.abs(crit[-1])) < 1e-6  # settled after 3 s


def test_controller_wrench_matches_law():
    lam = _coupled_inertia(1)
    imp = CartesianImpedance(STIFFNESS, integral_gain=2.0, damping_ratio=0.9)
    imp.set_inertia(lam)
    e = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.02])
    e_rate = np.array([0.1, 0.0, -0.1, 0.2, 0.0, -0.3])
    ff = np.arange(6.0)
    imp(0.0, e, e_rate)
    wrench = imp(0.5, e, e_rate, ff)
    d = critical_damping(lam, STIFFNESS, 0.9)
    np.testing.assert_allclose(imp.damping, d)
    np.testing.assert_allclose(wrench, STIFFNESS * e + d @ e_rate + 2.0 * e * 0.5 + ff, rtol=1e-12)


def test_given_damping_is_diagonal_and_needs_no_inertia():
    imp = CartesianImpedance([100.0, 200.0], damping=[5.0, 7.0], dim=2)
    out = imp(0.0, np.array([0.1, 0.2]), np.array([1.0, -1.0]))
    np.testing.assert_allclose(out, [10.0 + 5.0, 40.0 - 7.0])


def test_error_and_integral_clipping():
    imp = CartesianImpedance.panda_insertion(
        [800.0] * 3 + [40.0] * 3, integral_gain=10.0 * np.r_[1, 1, 1, 0.5, 0.5, 0.5]
    )
    imp.set_inertia(np.eye(6))
    e = np.array([0.2, -0.01, 0.0, 0.3, 0.0, 0.0])
    imp(0.0, e, np.zeros(6))
    wrench = imp(1.0, e, np.zeros(6))
    # x clipped to 5 cm: 800·0.05 + 10·0.05·1 s; rotation not clipped: 40·0.3 + 5·0.3
    np.testing.assert_allclose(wrench, [40.5, -8.1, 0.0, 13.5, 0.0, 0.0])
    np.testing.assert_allclose(imp.integral, [0.05, -0.01, 0.0, 0.3, 0.0, 0.0])


def test_output_continuous_under_small_stiffness_change():
    lam = _coupled_inertia(2)
    imp = CartesianImpedance(STIFFNESS, integral_gain=1.0)
    imp.set_inertia(lam)
    e = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.02])
    e_rate = np.array([0.1, 0.05, -0.1, 0.2, 0.1, -0.3])
    for t in np.arange(0.0, 1.0 + 1e-9, 0.01):
        before = imp(t, e, e_rate)
    integral = imp.integral
    dk = 1e-3 * STIFFNESS
    imp.set_stiffness(STIFFNESS + dk)
    after = imp(1.0, e, e_rate)  # same t: no integration
    np.testing.assert_array_equal(imp.integral, integral)
    # first-order prediction: dF = dK e + dD ė, dD from a finite difference of the design
    h = 1e-6 * STIFFNESS
    d_dk = (critical_damping(lam, STIFFNESS + h) - critical_damping(lam, STIFFNESS - h)) / 2.0
    predicted = dk * e + (d_dk * (dk / h)[None, :]) @ e_rate
    change = after - before
    assert np.linalg.norm(change) < 0.02 * np.linalg.norm(before)
    np.testing.assert_allclose(change, predicted, rtol=2e-3, atol=1e-6)
    # halving the step halves the change (no jump term)
    imp.set_stiffness(STIFFNESS + dk / 2)
    np.testing.assert_allclose(imp(1.0, e, e_rate) - before, change / 2, rtol=2e-3, atol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "exc", "message"),
    [
        ({"stiffness": -1.0}, InvalidInput, r"stiffness must be finite and >= 0"),
        ({"stiffness": np.nan}, InvalidInput, r"stiffness must be finite and >= 0, got \[nan"),
        (
            {"stiffness": 2000.0, "stiffness_max": 1000.0},
            InvalidInput,
            r"stiffness must be <= 1000.0, got \[2000. 2000.",
        ),
        ({"stiffness": [1.0, 2.0]}, InvalidShape, r"stiffness has shape \(2,\), expected \(6,\)"),
        ({"stiffness": 1.0, "damping": -2.0}, InvalidInput, r"damping must be finite and >= 0"),
        ({"stiffness": 1.0, "damping_ratio": -1.0}, InvalidInput, r"damping_ratio must be"),
        ({"stiffness": 1.0, "integral_limit": 0.0}, InvalidInput, r"integral_limit must be > 0"),
    ],
)
def test_bad_construction_raises(kwargs, exc, message):
    with pytest.raises(exc, match=message):
        CartesianImpedance(**kwargs)


def test_panda_limits_raise():
    with pytest.raises(InvalidInput, match=r"stiffness must be <= \[1000. 1000. 1000.   50."):
        CartesianImpedance.panda_insertion([800.0] * 3 + [60.0] * 3)
    with pytest.raises(InvalidInput, match=r"integral_gain must be <= \[10. 10. 10.  5."):
        CartesianImpedance.panda_insertion(10.0, integral_gain=6.0)


def test_set_stiffness_validates_and_changes_nothing_on_error():
    imp = CartesianImpedance(100.0, dim=2, stiffness_max=500.0)
    with pytest.raises(InvalidInput, match=r"stiffness must be <= 500.0, got \[600. 100.\]"):
        imp.set_stiffness([600.0, 100.0])
    np.testing.assert_array_equal(imp.stiffness, [100.0, 100.0])


@pytest.mark.parametrize(
    ("Lambda", "exc", "message"),
    [
        (np.eye(3), InvalidShape, r"Lambda has shape \(3, 3\), expected \(2, 2\)"),
        (np.array([[1.0, 0.5], [0.0, 1.0]]), InvalidInput, r"Lambda must be symmetric"),
        (np.array([[1.0, 2.0], [2.0, 1.0]]), InvalidInput, r"positive definite, smallest eigen"),
        (np.array([[np.nan, 0.0], [0.0, 1.0]]), InvalidInput, r"Lambda has non-finite entries"),
    ],
)
def test_bad_inertia_raises(Lambda, exc, message):
    imp = CartesianImpedance(100.0, dim=2)
    imp.set_inertia(np.eye(2))
    with pytest.raises(exc, match=message):
        imp.set_inertia(Lambda)
    np.testing.assert_array_equal(imp.inertia, np.eye(2))


def test_default_damping_without_inertia_raises():
    imp = CartesianImpedance(100.0, dim=2)
    with pytest.raises(InvalidInput, match=r"call set_inertia\(Lambda \(2×2\)\) first"):
        imp(0.0, np.zeros(2), np.zeros(2))


def test_reset_zeroes_integral():
    imp = CartesianImpedance(0.0, damping=0.0, dim=1, integral_gain=1.0)
    imp(0.0, np.ones(1), np.zeros(1))
    imp(2.0, np.ones(1), np.zeros(1))
    np.testing.assert_allclose(imp.integral, [2.0])
    imp.reset()
    np.testing.assert_array_equal(imp.integral, [0.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_set_inertia_eig_equals_set_inertia(seed):
    """The factored fast path gives the same Λ, damping and wrench as set_inertia(Λ)."""
    Lambda = _coupled_inertia(seed)
    eigval, eigvec = np.linalg.eigh(Lambda)
    a = CartesianImpedance(STIFFNESS)
    b = CartesianImpedance(STIFFNESS)
    a.set_inertia(Lambda)
    b.set_inertia_eig(eigval, eigvec)
    np.testing.assert_allclose(b.inertia, Lambda, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.damping, a.damping, rtol=1e-10, atol=1e-10)
    e, ed = np.linspace(-0.01, 0.01, 6), np.linspace(0.1, -0.1, 6)
    np.testing.assert_allclose(b(0.0, e, ed), a(0.0, e, ed), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(
    "eigval, eigvec, exc, message",
    [
        (np.r_[1.0, 1.0, 1.0, 1.0, 1.0, 0.0], np.eye(6), InvalidInput, "positive definite"),
        (np.r_[1.0, 1.0, 1.0, 1.0, 1.0, np.nan], np.eye(6), InvalidInput, "positive definite"),
        (np.ones(5), np.eye(6), InvalidShape, "eigenvalues"),
        (np.ones(6), np.eye(5), InvalidShape, "eigenvectors"),
    ],
)
def test_bad_inertia_eig_raises_and_changes_nothing(eigval, eigvec, exc, message):
    law = CartesianImpedance(STIFFNESS)
    law.set_inertia(_coupled_inertia(0))
    before = law.damping.copy()
    with pytest.raises(exc, match=message):
        law.set_inertia_eig(eigval, eigvec)
    np.testing.assert_array_equal(law.damping, before)
