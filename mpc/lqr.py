"""LQR task controller: optimal PD gains for each task axis, behind the controller protocol.

Each task axis is a double integrator in its error, ``ë = a_des − a`` driven by the task
acceleration. With the state ``z = [e; ė]`` and the cost ``∫ q_e e² + q_v ė² + r u²``, the
continuous-time LQR gain ``K = [k_p, k_d]`` gives the reference ``a* = ff + k_p e + k_d ė``:
a drop-in replacement of :class:`wbc.control.PD` whose gains come from weights, not poles.
For the double integrator the gains are known in closed form,
``k_p = sqrt(q_e / r)``, ``k_d = sqrt(q_v / r + 2 k_p)``; they are computed here with
python-control's ``lqr`` so that other axis models can reuse the same path.
"""

from __future__ import annotations

import numpy as np

from wbc.control import PD, as_gain
from wbc.errors import InvalidInput

__all__ = ["LqrController"]

_A = np.array([[0.0, 1.0], [0.0, 0.0]])
_B = np.array([[0.0], [1.0]])


class LqrController(PD):
    """``a* = ff + k_p e + k_d ė`` with ``(k_p, k_d)`` from an LQR per axis.

    Args:
        dim: task dimension k.
        error_weight: ``q_e`` per axis [1/m² or 1/rad² relative to r] (> 0).
        rate_weight: ``q_v`` per axis (>= 0).
        effort_weight: ``r`` per axis (> 0), the cost of commanded acceleration.
    """

    def __init__(self, dim: int, *, error_weight=100.0, rate_weight=1.0, effort_weight=1.0):
        import control  # python-control: a runtime dependency of wbc

        q_e = as_gain(error_weight, dim, "error_weight")
        q_v = as_gain(rate_weight, dim, "rate_weight")
        r = as_gain(effort_weight, dim, "effort_weight")
        if np.any(q_e <= 0) or np.any(r <= 0):
            raise InvalidInput(f"error_weight and effort_weight must be > 0, got {q_e} and {r}")
        kp, kd = np.empty(dim), np.empty(dim)
        for i in range(dim):  # once, at construction (not in the tick)
            K, _, _ = control.lqr(_A, _B, np.diag([q_e[i], q_v[i]]), np.array([[r[i]]]))
            kp[i], kd[i] = K[0, 0], K[0, 1]
        super().__init__(kp, kd, dim=dim)  # the law itself is the PD's

    def __repr__(self) -> str:
        return f"LqrController(kp={self.kp}, kd={self.kd})"
