"""ZMP preview control (cart-table model) with a known external force.

Per horizontal axis the CoM ``c`` at constant height ``z_c`` obeys the cart-table model with
jerk input ``u``; sampled at ``dt``,

.. math::
    x_{k+1} = A x_k + B u_k,\\quad x = [c, ċ, c̈],\\qquad
    p_k = C x_k + d_k,\\quad C = [1, 0, −z_c / g]

where ``p`` is the ZMP and ``d_k = f_k h / (m g)`` the shift of the ZMP caused by a known
horizontal external force ``f`` [N] on the robot at height ``h`` [m] (a hand pushing a table:
the table's reaction moves the ZMP; the CoM must lean into it). The preview controller
(Katayama's optimal preview servo, as used by Kajita et al.) minimises
``Σ Q_e (p_ref − p)² + R u²`` with the ZMP error integrated, and uses the next ``N`` reference
samples:

.. math::
    u_k = −G_i Σ_{j≤k} (p_j − p^{ref}_j) − G_x x_k − Σ_{l=1}^{N} G_d(l)\\,(p^{ref}_{k+l} − d_{k+l})

The gains come from the discrete Riccati equation of the system augmented with the integrator
(python-control ``dare``).
"""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidInput, InvalidShape

__all__ = ["ZmpPreviewController"]

GRAVITY_MPS2 = 9.81


class ZmpPreviewController:
    """CoM trajectory from a ZMP reference, with preview (two independent axes x, y).

    Args:
        dt: sample time [s].
        com_height: CoM height z_c [m] (> 0).
        preview_steps: number N of future reference samples used.
        zmp_weight: Q_e (> 0).
        jerk_weight: R (> 0).
    """

    def __init__(
        self,
        dt: float,
        com_height: float,
        *,
        preview_steps: int = 200,
        zmp_weight: float = 1.0,
        jerk_weight: float = 1e-6,
    ):
        import control

        if not (dt > 0 and com_height > 0):
            raise InvalidInput(f"dt and com_height must be > 0, got {dt} and {com_height}")
        if int(preview_steps) != preview_steps or preview_steps < 1:
            raise InvalidInput(f"preview_steps must be an integer >= 1, got {preview_steps}")
        if not (zmp_weight > 0 and jerk_weight > 0):
            raise InvalidInput(f"weights must be > 0, got {zmp_weight} and {jerk_weight}")
        self.dt, self.com_height, self.N = float(dt), float(com_height), int(preview_steps)
        A = np.array([[1.0, dt, dt**2 / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        B = np.array([[dt**3 / 6], [dt**2 / 2], [dt]])
        C = np.array([[1.0, 0.0, -com_height / GRAVITY_MPS2]])
        self.A, self.B, self.C = A, B, C
        # augmented with the integrated ZMP error: X = [Σe; x]
        Aa = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
        Ba = np.vstack([C @ B, B])
        Qa = np.zeros((4, 4))
        Qa[0, 0] = zmp_weight
        R = np.array([[jerk_weight]])
        P, _, _ = control.dare(Aa, Ba, Qa, R)
        K = np.linalg.solve(R + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
        self.Gi = float(K[0, 0])
        self.Gx = K[0, 1:].copy()
        # preview gains: G_d(l) = −(R + BᵀPB)⁻¹ Bᵀ (Acᵀ)^(l−1) P I_e
        Ac = Aa - Ba @ K
        Ie = np.zeros((4, 1))
        Ie[0, 0] = 1.0
        X = -Ac.T @ P @ Ie
        gains = np.empty(self.N)
        scale = np.linalg.inv(R + Ba.T @ P @ Ba)
        gains[0] = -self.Gi
        for n in range(1, self.N):  # once, at construction
            gains[n] = float((scale @ Ba.T @ X)[0, 0])
            X = Ac.T @ X
        self.Gd = gains
        self.reset()

    def reset(self, com_xy=None) -> None:
        """State at rest over ``com_xy`` (2,) [m] (default the origin); integrals zero."""
        c = np.zeros(2) if com_xy is None else np.asarray(com_xy, dtype=float)
        if c.shape != (2,):
            raise InvalidShape("com_xy", c.shape, (2,))
        self.x = np.zeros((3, 2))  # columns: axes x, y; rows: c, ċ, c̈
        self.x[0] = c
        self.error_sum = np.zeros(2)

    def zmp(self, offset=None) -> np.ndarray:
        """Current ZMP (2,) [m] of the model, with the external-force shift ``offset`` (2,)."""
        p = (self.C @ self.x)[0]
        return p if offset is None else p + offset

    def step(self, zmp_reference: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
        """Advance one sample.

        Args:
            zmp_reference: (N, 2) [m] the reference ZMP now and over the preview window.
            offset: (N, 2) [m] known ZMP shift ``f h / (m g)`` of the external force over the
                same window (default none).

        Returns:
            the CoM state (3, 2): position, velocity, acceleration per axis after the step.
        """
        ref = np.asarray(zmp_reference, dtype=float)
        if ref.shape != (self.N, 2):
            raise InvalidShape("zmp_reference", ref.shape, (self.N, 2))
        d = np.zeros((self.N, 2)) if offset is None else np.asarray(offset, dtype=float)
        if d.shape != (self.N, 2):
            raise InvalidShape("offset", d.shape, (self.N, 2))
        target = ref - d  # the model's own ZMP must track p_ref − d
        self.error_sum += (self.C @ self.x)[0] - target[0]
        u = -self.Gi * self.error_sum - self.Gx @ self.x - self.Gd[:-1] @ target[1:]
        self.x = self.A @ self.x + self.B @ u[None, :]
        return self.x.copy()
