r"""Cartesian impedance: the wrench of a spring-damper (plus clipped integral) on a task error.

.. math::

    F = K\,e_c + D\,\dot e + K_I\,e_I \quad [\mathrm{N}, \mathrm{N\,m}], \qquad
    K = \mathrm{diag}(k), \quad e_c = \mathrm{clip}(e, -e_{max}, e_{max})

with the damping, by default, from the *factorization design* on the task-space inertia
``Λ (k×k)``:

.. math::

    D = \Lambda^{1/2}\,\mathrm{diag}(\zeta)\,K^{1/2} + K^{1/2}\,\mathrm{diag}(\zeta)\,\Lambda^{1/2}

(:func:`critical_damping`; ``2 ζ sqrt(λ k)`` for one axis). With ``ζ = 1`` the closed loop
``Λ ẍ + D ẋ + K x = 0`` factors as ``(Λ½ s + K½)² x = 0``: every eigenvalue is real, negative
and double, i.e. critically damped even when ``Λ`` couples the axes.
"""

from __future__ import annotations

import numpy as np

from .control import as_gain
from .errors import InvalidInput, InvalidShape
from .pid import (
    PANDA_INSERTION_LIMITS,
    ClippedIntegral,
    _as_bound,
    _as_vector,
    as_limit,
    bounded_gain,
)

__all__ = ["CartesianImpedance", "critical_damping"]


def _inertia_sqrt(Lambda: np.ndarray, dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Validated symmetric ``Λ (dim×dim)`` and its symmetric square root ``Λ½`` (eigh)."""
    lam = np.asarray(Lambda, dtype=float)
    if lam.shape != (dim, dim):
        raise InvalidShape("Lambda", lam.shape, (dim, dim))
    if not np.all(np.isfinite(lam)):
        raise InvalidInput(f"Lambda has non-finite entries:\n{lam}")
    asym = np.max(np.abs(lam - lam.T))
    if asym > 1e-8 * max(1.0, np.max(np.abs(lam))):
        raise InvalidInput(f"Lambda must be symmetric, max |Λ − Λᵀ| = {asym:.3g}")
    lam = 0.5 * (lam + lam.T)
    eigval, eigvec = np.linalg.eigh(lam)
    if eigval[0] <= 0.0:
        raise InvalidInput(
            f"Lambda must be positive definite, smallest eigenvalue {eigval[0]:.3g} "
            "(a singular configuration?)"
        )
    return lam, (eigvec * np.sqrt(eigval)) @ eigvec.T


def _factorized_damping(lambda_sqrt: np.ndarray, stiffness: np.ndarray, zeta: np.ndarray):
    """``Λ½ diag(ζ √k) + diag(ζ √k) Λ½`` (k×k)."""
    w = zeta * np.sqrt(stiffness)
    return lambda_sqrt * w[None, :] + w[:, None] * lambda_sqrt


def critical_damping(
    Lambda: np.ndarray,
    stiffness: float | np.ndarray,
    damping_ratio: float | np.ndarray = 1.0,
) -> np.ndarray:
    r"""Damping matrix ``D = Λ½ diag(ζ) K½ + K½ diag(ζ) Λ½`` (k×k) of the factorization design.

    Args:
        Lambda: task-space inertia (k×k) [kg, kg·m²], symmetric positive definite.
        stiffness: per-axis stiffness (k,) or scalar [N/m, N·m/rad].
        damping_ratio: per-axis ζ (k,) or scalar [-]; 1 is critical damping.

    Returns:
        D (k×k) [N·s/m, N·m·s/rad], symmetric. For one axis, ``2 ζ sqrt(λ k)``.

    Raises:
        InvalidShape, InvalidInput: bad Λ (not square, not symmetric, not positive definite,
            non-finite) or a negative / non-finite stiffness or damping ratio.
    """
    lam = np.asarray(Lambda, dtype=float)
    if lam.ndim != 2 or lam.shape[0] != lam.shape[1]:
        raise InvalidShape("Lambda", lam.shape, "(k, k)")
    dim = lam.shape[0]
    _, lambda_sqrt = _inertia_sqrt(lam, dim)
    k = as_gain(stiffness, dim, "stiffness")
    zeta = as_gain(damping_ratio, dim, "damping_ratio")
    return _factorized_damping(lambda_sqrt, k, zeta)


class CartesianImpedance:
    r"""Cartesian impedance controller ``F = ff + K e_c + D ė + K_I e_I`` (see module docstring).

    Call :meth:`set_inertia` with the task-space inertia ``Λ`` each tick (needed for the
    default damping), :meth:`set_stiffness` whenever the stiffness changes (any tick), then
    call the controller like any task controller.

    Args:
        stiffness: per-axis stiffness k (k,) or scalar [N/m, N·m/rad].
        damping: per-axis damping (k,) or scalar [N·s/m, N·m·s/rad] (diagonal ``D``); None for
            the factorization design :func:`critical_damping` with ``damping_ratio``.
        dim: task dimension k (6 for a spatial wrench ``[f, τ]``).
        integral_gain: per-axis ``K_I`` [N/(m·s), N·m/(rad·s)].
        integral_limit: per-axis bound on ``e_I`` [m·s, rad·s]; None for no bound.
        error_limit: per-axis error clip [m, rad] before the stiffness and integral terms;
            None (or inf on an axis) for none. ``ė`` is not clipped.
        stiffness_max: upper bound on the stiffness, scalar or (k,) [N/m, N·m/rad].
        damping_ratio: per-axis ζ (k,) or scalar [-] of the default damping.
        integral_gain_max: upper bound on ``K_I``, scalar or (k,).

    Raises:
        InvalidInput: a gain is negative, non-finite or above its bound; a limit is <= 0.
        InvalidShape: a per-axis value has the wrong length.

    The wrench is continuous in the stiffness: ``K e`` is linear in k and ``D`` depends on
    ``sqrt(k)`` (finite slope for k > 0), and :meth:`set_stiffness` keeps the integral, so a
    small stiffness change gives a small wrench change (no torque jump).
    """

    def __init__(
        self,
        stiffness: float | np.ndarray,
        damping: float | np.ndarray | None = None,
        *,
        dim: int = 6,
        integral_gain: float | np.ndarray = 0.0,
        integral_limit: float | np.ndarray | None = None,
        error_limit: float | np.ndarray | None = None,
        stiffness_max: float | np.ndarray | None = None,
        damping_ratio: float | np.ndarray = 1.0,
        integral_gain_max: float | np.ndarray | None = None,
    ):
        if not isinstance(dim, int | np.integer) or dim < 1:
            raise InvalidInput(f"dim must be a positive integer, got {dim!r}")
        self.dim = int(dim)
        self.stiffness_max = _as_bound(stiffness_max, self.dim, "stiffness_max")
        self._stiffness = bounded_gain(stiffness, self.dim, "stiffness", self.stiffness_max)
        self._damping_diag = None if damping is None else as_gain(damping, self.dim, "damping")
        self.damping_ratio = as_gain(damping_ratio, self.dim, "damping_ratio")
        self.integral_gain_max = _as_bound(integral_gain_max, self.dim, "integral_gain_max")
        self.integral_gain = bounded_gain(
            integral_gain, self.dim, "integral_gain", self.integral_gain_max
        )
        self.error_limit = (
            None if error_limit is None else as_limit(error_limit, self.dim, "error_limit")
        )
        self._integral = ClippedIntegral(self.dim, integral_limit)
        self._inertia: np.ndarray | None = None
        self._inertia_sqrt: np.ndarray | None = None
        self._damping: np.ndarray | None = (
            None if self._damping_diag is None else np.diag(self._damping_diag)
        )

    @classmethod
    def panda_insertion(
        cls,
        stiffness: float | np.ndarray,
        *,
        integral_gain: float | np.ndarray = 0.0,
        integral_limit: float | np.ndarray | None = None,
        damping_ratio: float | np.ndarray = 1.0,
    ) -> CartesianImpedance:
        """6-D impedance with the Panda insertion limits (:data:`wbc.pid.PANDA_INSERTION_LIMITS`):
        stiffness ≤ 1000 N/m and 50 N·m/rad, ``K_I`` ≤ 10 N/(m·s) and 5 N·m/(rad·s), error
        clipped to 5 cm per translational axis."""
        lim = PANDA_INSERTION_LIMITS
        return cls(
            stiffness,
            dim=6,
            integral_gain=integral_gain,
            integral_limit=integral_limit,
            error_limit=lim.error_limit,
            stiffness_max=lim.kp_max,
            damping_ratio=damping_ratio,
            integral_gain_max=lim.ki_max,
        )

    # ------------------------------------------------------------------ state
    @property
    def stiffness(self) -> np.ndarray:
        """Per-axis stiffness (k,) [N/m, N·m/rad] (a copy)."""
        return self._stiffness.copy()

    @property
    def inertia(self) -> np.ndarray | None:
        """The last task-space inertia Λ (k×k) given to :meth:`set_inertia` (a copy), or None."""
        return None if self._inertia is None else self._inertia.copy()

    @property
    def damping(self) -> np.ndarray:
        """The current damping matrix D (k×k) [N·s/m, N·m·s/rad] (a copy)."""
        return self._current_damping().copy()

    @property
    def integral(self) -> np.ndarray:
        """The clipped error integral ``e_I`` (k,) [m·s, rad·s] (a copy)."""
        return self._integral.value

    def reset(self) -> None:
        """Zero the integral (called by tasks on a new target)."""
        self._integral.reset()

    def set_stiffness(self, stiffness: float | np.ndarray) -> None:
        """Change the stiffness (k,) or scalar [N/m, N·m/rad]; validated, ≤ ``stiffness_max``.

        The integral is kept and the default damping follows the new stiffness, so the
        wrench changes continuously. On an error nothing changes.
        """
        self._stiffness = bounded_gain(stiffness, self.dim, "stiffness", self.stiffness_max)
        if self._damping_diag is None:
            self._damping = None

    def set_integral_gain(self, integral_gain: float | np.ndarray) -> None:
        """Change ``K_I`` (k,) or scalar [N/(m·s), N·m/(rad·s)], validated against
        ``integral_gain_max``; the integral itself is kept. On an error nothing changes."""
        self.integral_gain = bounded_gain(
            integral_gain, self.dim, "integral_gain", self.integral_gain_max
        )

    def set_inertia(self, Lambda: np.ndarray) -> None:
        """Set the task-space inertia ``Λ (k×k)`` [kg, kg·m²] (symmetric positive definite).

        Raises:
            InvalidShape, InvalidInput: wrong shape, non-finite, not symmetric, or not
                positive definite (nothing changes).
        """
        self._inertia, self._inertia_sqrt = _inertia_sqrt(Lambda, self.dim)
        if self._damping_diag is None:
            self._damping = None

    def set_inertia_eig(self, eigenvalues: np.ndarray, eigenvectors: np.ndarray) -> None:
        """Set ``Λ = V diag(λ) Vᵀ`` from its eigendecomposition (the per-tick fast path).

        For a caller that has factored ``Λ`` (or ``Λ⁻¹``) already: ``Λ`` and ``Λ½`` follow
        without another factorization. ``V (k×k)`` must be orthonormal (as from
        ``numpy.linalg.eigh``); only ``λ`` is checked.

        Raises:
            InvalidShape: ``λ`` is not (k,) or ``V`` not (k, k).
            InvalidInput: an eigenvalue is not finite and > 0 (nothing changes).
        """
        lam = np.asarray(eigenvalues, dtype=float)
        vec = np.asarray(eigenvectors, dtype=float)
        if lam.shape != (self.dim,):
            raise InvalidShape("eigenvalues", lam.shape, (self.dim,))
        if vec.shape != (self.dim, self.dim):
            raise InvalidShape("eigenvectors", vec.shape, (self.dim, self.dim))
        if not (np.all(np.isfinite(lam)) and lam.min() > 0.0):
            raise InvalidInput(
                f"Lambda must be positive definite, eigenvalues {lam} (a singular configuration?)"
            )
        self._inertia = (vec * lam) @ vec.T
        self._inertia_sqrt = (vec * np.sqrt(lam)) @ vec.T
        if self._damping_diag is None:
            self._damping = None

    def _current_damping(self) -> np.ndarray:
        if self._damping is None:
            if self._inertia_sqrt is None:
                raise InvalidInput(
                    "CartesianImpedance with default (critical) damping needs the task-space "
                    f"inertia: call set_inertia(Lambda ({self.dim}×{self.dim})) first, or give "
                    "damping explicitly"
                )
            self._damping = _factorized_damping(
                self._inertia_sqrt, self._stiffness, self.damping_ratio
            )
        return self._damping

    # ------------------------------------------------------------------ law
    def __call__(
        self,
        t: float,
        error: np.ndarray,
        error_rate: np.ndarray,
        feedforward: np.ndarray | None = None,
    ) -> np.ndarray:
        """The wrench (k,) [N, N·m] for error (k,) [m, rad] and rate (k,) [m/s, rad/s] at t [s].

        Raises:
            InvalidShape: an input has the wrong length.
            InvalidInput: non-finite input, ``t`` went backwards, or no inertia was set for
                the default damping (nothing changes).
        """
        e = _as_vector(error, self.dim, "error")
        e_rate = _as_vector(error_rate, self.dim, "error_rate")
        ff = None if feedforward is None else _as_vector(feedforward, self.dim, "feedforward")
        damping = self._current_damping()
        if self.error_limit is not None:
            e = np.clip(e, -self.error_limit, self.error_limit)
        e_int = self._integral.update(t, e)
        out = self._stiffness * e + damping @ e_rate + self.integral_gain * e_int
        if ff is not None:
            out += ff
        return out

    def __repr__(self) -> str:
        return f"CartesianImpedance(stiffness={self._stiffness}, dim={self.dim})"
