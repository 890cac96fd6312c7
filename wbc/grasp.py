"""Grasp matrix: from point forces on an object to the object wrench.

For point forces ``f_i`` applied on an object at points ``p_i`` (world frame), the wrench on
the object about its centre ``c`` is

.. math:: w = \\begin{bmatrix} f \\\\ τ \\end{bmatrix} = \\sum_i
   \\begin{bmatrix} I \\\\ [p_i − c]_× \\end{bmatrix} f_i = G f

In the QP, λ is the force of the object on the robot, so the forces on the object are ``−λ``
and the wrench is ``w = −G λ``.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidShape

__all__ = ["grasp_matrix", "internal_force_projector"]


def grasp_matrix(points: np.ndarray, center: np.ndarray) -> np.ndarray:
    """``G (6, 3n)`` for contact points ``(n, 3)`` [m] about ``center (3,)`` [m]."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InvalidShape("contact points", points.shape, "(n, 3)")
    n = points.shape[0]
    r = points - np.asarray(center, dtype=float)
    G = np.zeros((6, 3 * n))
    G[:3] = np.tile(np.eye(3), (1, n))
    skews = np.zeros((n, 3, 3))
    skews[:, 0, 1], skews[:, 0, 2] = -r[:, 2], r[:, 1]
    skews[:, 1, 0], skews[:, 1, 2] = r[:, 2], -r[:, 0]
    skews[:, 2, 0], skews[:, 2, 1] = -r[:, 1], r[:, 0]
    G[3:] = skews.transpose(1, 0, 2).reshape(3, 3 * n)
    return G


def internal_force_projector(G: np.ndarray, regularization: float = 1e-10) -> np.ndarray:
    """``P = I − G⁺ G (3n, 3n)``: projects contact forces onto the internal forces (null(G)),
    the ones that squeeze the object without changing its wrench.

    ``G⁺ G`` is computed as ``Gᵀ (G Gᵀ + ε I)⁻¹ G`` (one 6×6 solve instead of an SVD per
    tick); ε only matters for a rank-deficient G (two contacts), where it selects the
    minimum-norm solution like the pseudo-inverse does.
    """
    GGt = G @ G.T
    GGt.flat[:: GGt.shape[0] + 1] += regularization
    return np.eye(G.shape[1]) - G.T @ np.linalg.solve(GGt, G)
