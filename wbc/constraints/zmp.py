"""ZMP (centre of pressure of all contacts) inside the support polygon."""

from __future__ import annotations

import numpy as np

from ..contacts import SurfaceContact
from ..errors import InvalidInput
from ..formulation import Formulation, Layout
from .base import Constraint

__all__ = ["ZmpConstraint", "convex_hull_2d"]


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (h, 2) of points (n, 2) (Andrew's monotone chain)."""
    pts = np.unique(np.round(np.asarray(points, dtype=float), 12), axis=0)
    if len(pts) < 3:
        return pts

    def turn(o, a, b) -> float:  # z of (a − o) × (b − o)
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2 and turn(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


class ZmpConstraint(Constraint):
    """The ZMP of the contact forces lies in a convex polygon at ``ground_height``.

    With ``N`` the moment of the contact forces about ``(0, 0, h)`` and ``F`` their sum, the ZMP
    is ``z = (−N_y, N_x) / F_z``; each polygon edge ``aᵀ z <= b`` becomes the linear row
    ``(−a_x N_y + a_y N_x − b F_z)(λ) <= 0``.

    Args:
        polygon: CCW vertices (m, 2) [m], fixed; or None for the convex hull of the active
            surface contacts' corners, recomputed every tick.
        ground_height: height of the ground [m].
        margin: the polygon is shrunk by this distance [m].
    """

    name = "zmp"

    def __init__(self, polygon=None, *, ground_height: float = 0.0, margin: float = 0.0):
        self.polygon = None if polygon is None else np.asarray(polygon, dtype=float)
        if self.polygon is not None and (
            self.polygon.ndim != 2 or self.polygon.shape[1] != 2 or len(self.polygon) < 3
        ):
            raise InvalidInput(
                f"polygon must be (m >= 3, 2) vertices, got shape {self.polygon.shape}"
            )
        self.ground_height = float(ground_height)
        self.margin = float(margin)

    def n_in(self, layout: Layout) -> int:
        if layout.formulation is not Formulation.INVERSE_DYNAMICS:
            return 0
        if self.polygon is not None:
            return len(self.polygon)
        return 4 * sum(1 for c in layout.contacts if isinstance(c, SurfaceContact))

    def support_polygon(self, state, layout) -> np.ndarray:
        if self.polygon is not None:
            return self.polygon
        pts = []
        for c in layout.contacts:
            if isinstance(c, SurfaceContact):
                pts.append(state.position(c.frame) + c.corners_local @ state.rotation(c.frame).T)
        if not pts:
            return np.zeros((0, 2))
        return convex_hull_2d(np.vstack(pts)[:, :2])

    def fill(self, ctx, E, e, C, lower, upper):
        layout, state = ctx.layout, ctx.state
        poly = self.support_polygon(state, layout)
        C[:] = 0.0
        lower[:] = -np.inf
        upper[:] = 0.0
        m = len(poly)
        if m < 3:
            return
        o = np.array([0.0, 0.0, self.ground_height])
        Nx = np.zeros(layout.n_forces)
        Ny = np.zeros(layout.n_forces)
        Fz = np.zeros(layout.n_forces)
        for c in layout.contacts:
            Phi_f, Phi_t = c.world_force_map(state)
            Phi_t = (
                Phi_t
                - np.array([[0.0, -o[2], o[1]], [o[2], 0.0, -o[0]], [-o[1], o[0], 0.0]]) @ Phi_f
            )
            s = layout.force_slice_in_lambda(c.name)
            Nx[s], Ny[s], Fz[s] = Phi_t[0], Phi_t[1], Phi_f[2]
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack((edges[:, 1], -edges[:, 0]))  # outward for CCW
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        b = np.einsum("ij,ij->i", normals, poly) - self.margin
        nv = layout.nv
        C[:m, nv:] = -normals[:, :1] * Ny + normals[:, 1:] * Nx - b[:, None] * Fz
