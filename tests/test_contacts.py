"""Contacts: friction pyramid geometry, rows, and input validation."""

import numpy as np
import pytest
from core_models import humanoid_scene

from wbc import InvalidInput, InvalidShape, PointContact, RobotState, SurfaceContact, SurfaceModel
from wbc.contacts import friction_pyramid


@pytest.mark.parametrize("facets", [3, 4, 8, 16])
def test_pyramid_is_inscribed_in_the_cone(facets):
    mu = 0.6
    F = friction_pyramid(mu, facets)
    rng = np.random.default_rng(facets)
    for _ in range(500):
        f = rng.normal(size=3)
        f[2] = abs(f[2])
        if np.all(F @ f <= 0):  # inside the pyramid -> inside the cone
            assert np.hypot(f[0], f[1]) <= mu * f[2] + 1e-12
    # the facet midpoints touch the cone: a tangential force along facet i at the cone boundary
    # scaled by cos(pi / facets) is on the pyramid
    angle = 2 * np.pi / facets
    f = np.array([np.cos(angle), np.sin(angle), 1.0 / (mu * np.cos(np.pi / facets))])
    assert np.max(F @ f) == pytest.approx(0.0, abs=1e-12)


def test_point_contact_rows_follow_the_normal():
    scene = humanoid_scene()
    state = RobotState(scene.robot)
    c = PointContact(
        "c", scene.frames["left_hand"], normal=(1.0, 0.0, 0.0), mu=0.5, min_normal_force=2.0
    )
    C = np.zeros((c.n_inequalities, 3))
    lo, up = np.zeros(c.n_inequalities), np.zeros(c.n_inequalities)
    c.inequality_rows(state, C, lo, up)
    pushing = np.array([3.0, 1.0, 0.5])  # normal 3 N, tangential 1.1 N < 0.5 * 3 * cos(45°)
    assert np.all(C @ pushing <= up + 1e-12) and np.all(C @ pushing >= lo - 1e-12)
    pulling = np.array([-3.0, 0.0, 0.0])
    assert np.any((C @ pulling > up) | (C @ pulling < lo))
    sliding = np.array([3.0, 2.0, 0.0])  # tangential 2 N > mu * 3
    assert np.any(C @ sliding > up)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mu": 0.0}, "mu must be finite and > 0, got 0.0"),
        ({"mu": np.nan}, "mu must be finite and > 0"),
        ({"friction_facets": 2}, "friction_facets must be an integer >= 3, got 2"),
        (
            {"min_normal_force": 5.0, "max_normal_force": 1.0},
            "need 0 <= min_normal_force < max_normal_force",
        ),
        ({"min_normal_force": -1.0}, "need 0 <= min_normal_force"),
    ],
)
def test_bad_contact_parameters(kwargs, message):
    with pytest.raises(InvalidInput, match=message):
        PointContact("c", "frame", **kwargs)


def test_bad_normals_and_surfaces():
    with pytest.raises(InvalidShape, match=r"normal has shape \(2,\), expected \(3,\)"):
        PointContact("c", "f", normal=(0.0, 1.0))
    with pytest.raises(InvalidInput, match="normal must be a non-zero vector"):
        PointContact("c", "f", normal=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidInput, match="half_length and half_width must be > 0"):
        SurfaceContact("s", "f", half_length=0.0, half_width=0.05)
    with pytest.raises(
        InvalidInput, match="model must be a SurfaceModel, one of \\['CORNERS', 'WRENCH'\\]"
    ):
        SurfaceContact("s", "f", half_length=0.1, half_width=0.05, model="corners")


@pytest.mark.parametrize("model", list(SurfaceModel))
def test_surface_contact_forces_give_the_same_wrench_both_ways(model):
    """Φ_f, Φ_τ map λ to the total force and its moment, matching the explicit sums."""
    scene = humanoid_scene()
    state = RobotState(scene.robot)
    state.update(scene.params["q_stand"], np.zeros(scene.robot.nv))
    c = SurfaceContact("foot", "left_sole", half_length=0.1, half_width=0.05, model=model)
    rng = np.random.default_rng(0)
    lam = rng.normal(size=c.dim)
    Phi_f, Phi_t = c.world_force_map(state)
    R, p = state.rotation("left_sole"), state.position("left_sole")
    if model is SurfaceModel.CORNERS:
        pts = p + c.corners_local @ R.T
        f = lam.reshape(4, 3)
        force, moment = f.sum(0), np.cross(pts, f).sum(0)
    else:
        force = R @ lam[:3]
        moment = np.cross(p, force) + R @ lam[3:]
    np.testing.assert_allclose(Phi_f @ lam, force, atol=1e-12)
    np.testing.assert_allclose(Phi_t @ lam, moment, atol=1e-12)


def test_surface_offset_moves_the_contact_point_jacobian_and_drift():
    """The force acts at the material point of the fingertip at the contact: its Jacobian is
    the point's velocity map and its drift the classical acceleration of that material point
    (checked by finite differences of the point's velocity as it moves with the link)."""
    import pinocchio as pin
    from core_models import trifinger

    robot = trifinger()
    state = RobotState(robot)
    n = np.array([0.3, -0.2, 0.93])
    c = PointContact("tip", "finger_tip_link_0", normal=n, surface_offset=0.01)
    rng = np.random.default_rng(5)
    q = robot.random_configuration(rng)
    v = rng.normal(size=robot.nv)
    eps = 1e-6
    state.update(q, v)
    J, drift = c.jacobian(state).copy(), c.drift(state).copy()
    R0 = state.rotation("finger_tip_link_0").copy()
    r0 = -0.01 * c.normal
    np.testing.assert_allclose(c.position(state), state.position("finger_tip_link_0") + r0)

    def material_point_velocity(qq):
        state.update(qq, v)
        twist = state.velocity("finger_tip_link_0")
        r = state.rotation("finger_tip_link_0") @ R0.T @ r0  # the point moves with the link
        return twist[:3] + np.cross(twist[3:], r)

    np.testing.assert_allclose(J @ v, material_point_velocity(q), atol=1e-12)
    fd_a = (
        material_point_velocity(pin.integrate(robot.model, q, v * eps))
        - material_point_velocity(pin.integrate(robot.model, q, -v * eps))
    ) / (2 * eps)
    np.testing.assert_allclose(drift, fd_a, atol=1e-6)
    with pytest.raises(InvalidInput, match="surface_offset must be >= 0"):
        PointContact("tip", "f", surface_offset=-0.01)
