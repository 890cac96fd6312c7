"""Force tasks: ObjectWrenchTask, SqueezeForceTask, ContactForceTask (TriFinger Pro with three
non-rigid fingertip contacts around a virtual cube), ZmpTask (G1 on two feet), TorqueTask.

Every check recomputes the physics independently of the task code: the object wrench from the
tip positions (``w = Σ f_i``, ``Σ (p_i − c) × f_i`` with ``f_i = −λ_i``), the friction cones,
the CoP from the contact forces, the torque from ``pin.rnea`` and the contact Jacobians.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import (
    FINGERTIPS,
    PANDA_READY,
    TRIFINGER_GRASP,
    fingertip_contacts,
    g1,
    panda,
    random_state,
    trifinger,
)

from wbc import (
    Formulation,
    InvalidInput,
    RobotState,
    StructureError,
    SurfaceContact,
    SurfaceModel,
    WholeBodyController,
)
from wbc.tasks import (
    ComTask,
    ContactForceTask,
    FrameTask,
    ObjectWrenchTask,
    PostureTask,
    SqueezeForceTask,
    TorqueTask,
    ZmpTask,
)

DT = 1e-3
CUBE_MASS = 0.094  # [kg]
#: wrench on the cube [N; N·m]: hold it against gravity, push it sideways, twist it
WRENCH = np.array([0.1, -0.2, CUBE_MASS * 9.81, 0.002, -0.001, 0.003])
WRENCH_WEIGHT = 1e3  # makes the regularisation bias (1e-6 / weight) negligible


# ---------------------------------------------------------------- TriFinger set-up
def _tips(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return np.array([data.oMf[robot.frame_id(f)].translation for f in FINGERTIPS])


def _object_wrench(lam: np.ndarray, tips: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Wrench on the object about ``center`` from the forces on the robot λ (3n,)."""
    f = -lam.reshape(-1, 3)
    return np.r_[f.sum(0), np.cross(tips - center, f).sum(0)]


def _grasp(tips, center):
    G = np.zeros((6, 3 * len(tips)))
    for i, p in enumerate(tips):
        G[:3, 3 * i : 3 * i + 3] = np.eye(3)
        r = p - center
        G[3:, 3 * i : 3 * i + 3] = [[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]
    return G


def _trifinger_controller(mu=0.8, facets=4, posture=True, solver="proxsuite"):
    robot = trifinger()
    ctrl = WholeBodyController(robot, dt=DT, solver=solver)
    contacts, center = fingertip_contacts(robot, TRIFINGER_GRASP, mu=mu, facets=facets)
    for c in contacts:
        ctrl.add_contact(c)
    if posture:
        hold = PostureTask("posture", robot)
        hold.set_target(TRIFINGER_GRASP)
        ctrl.add_task(hold)
    return robot, ctrl, contacts, center


def _lambda(res, contacts):
    return np.concatenate([res.forces[c.name] for c in contacts])


def _assert_in_friction_cones(res, contacts, state, tol=1e-7):
    """Every facet of every pyramid (the contact's own rows), and the true cone ‖f_t‖ ≤ μ f_n
    (the pyramid is inscribed, so the cone holds as well)."""
    for c in contacts:
        lam = res.forces[c.name]
        C = np.zeros((c.n_inequalities, c.dim))
        lo, up = np.zeros(c.n_inequalities), np.zeros(c.n_inequalities)
        c.inequality_rows(state, C, lo, up)
        assert np.all(C @ lam <= up + tol), (c.name, C @ lam - up)
        assert np.all(C @ lam >= lo - tol), c.name
        fn = lam @ c.normal
        ft = np.linalg.norm(lam - fn * c.normal)
        assert fn >= c.min_normal_force - tol
        assert ft <= c.mu * fn + tol, (c.name, ft, fn)


# ---------------------------------------------------------------- ObjectWrenchTask
def _solved_wrench(wrench, *, facets=4, solver="proxsuite", moment_axes=None, **task_options):
    """One tick of the TriFinger grasp QP with an :class:`ObjectWrenchTask` for ``wrench``:
    (controller, contacts, task, result, the wrench the solution's forces put on the cube)."""
    robot, ctrl, contacts, center = _trifinger_controller(facets=facets, solver=solver)
    task = ObjectWrenchTask("wrench", [c.name for c in contacts], **task_options)
    task.set_object_center(center)
    task.set_target(wrench)
    task.set_moment_axes(moment_axes)
    ctrl.add_task(task)
    res = ctrl.solve(TRIFINGER_GRASP, np.zeros(robot.nv))
    assert res.found, res.status
    w = _object_wrench(_lambda(res, contacts), _tips(robot, TRIFINGER_GRASP), center)
    return ctrl, contacts, task, res, w


@pytest.mark.parametrize(
    "wrench",
    [WRENCH, np.array([0.0, 0.0, 1.5, 0.0, 0.0, 0.0]), np.array([0.3, 0.3, 0.5, 0, 0.01, 0])],
    ids=["hold_push_twist", "heavy_lift", "diagonal"],
)
@pytest.mark.parametrize("facets", [4, 8])
def test_object_wrench_is_realised_inside_the_friction_pyramids(wrench, facets):
    ctrl, contacts, _, res, w = _solved_wrench(wrench, facets=facets, weight=WRENCH_WEIGHT)
    np.testing.assert_allclose(w, wrench, atol=1e-6)
    _assert_in_friction_cones(res, contacts, ctrl.state)


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
def test_object_wrench_mask_selects_rows(solver):
    _, _, task, _, w = _solved_wrench(WRENCH, solver=solver, mask=(1, 1, 1, 0, 0, 0), weight=1e3)
    np.testing.assert_allclose(w[:3], WRENCH[:3], atol=1e-6)
    assert task.dim == 3
    # the moment is not asked for: the min-norm forces leave it near zero, not at the target
    assert np.linalg.norm(w[3:] - WRENCH[3:]) > 1e-3


def test_object_wrench_in_body_moment_axes_is_realised_the_same():
    """The moment rows expressed in turned axes (the object's body axes) ask for the same
    world wrench: it is realised to 1e-6 as with world axes; rows and target turn together."""
    axes = pin.exp3(np.array([0.3, -0.5, 1.1]))
    ctrl, _, task, _, w = _solved_wrench(WRENCH, moment_axes=axes, weight=WRENCH_WEIGHT)
    np.testing.assert_allclose(w, WRENCH, atol=1e-6)
    ctx = SimpleNamespace(state=ctrl.state)  # what the rows read of a tick
    A, b = (x.copy() for x in task.compute_force_rows(ctx))
    np.testing.assert_allclose(b[3:], axes.T @ WRENCH[3:])
    task.set_moment_axes(None)
    A_world, b_world = task.compute_force_rows(ctx)
    np.testing.assert_allclose(A[3:], axes.T @ A_world[3:], atol=1e-15)
    np.testing.assert_allclose(b_world, WRENCH)


def test_object_wrench_moment_axes_reject_a_non_rotation():
    task = ObjectWrenchTask("w", ["a"])
    with pytest.raises(InvalidInput, match="rotation"):
        task.set_moment_axes(2.0 * np.eye(3))
    with pytest.raises(InvalidInput, match="finite"):
        task.set_moment_axes(np.full((3, 3), np.nan))
    assert task.moment_axes is None  # nothing half-applied


@pytest.mark.parametrize("same_level", [True, False])
def test_squeeze_changes_only_the_internal_forces(same_level):
    """The object wrench is the same with and without the squeeze (to 1e-6), the internal part
    of λ is the squeeze pattern, and every fingertip presses harder."""
    tips = _tips(trifinger(), TRIFINGER_GRASP)
    out = {}
    for squeeze in (False, True):
        robot, ctrl, contacts, center = _trifinger_controller()
        names = [c.name for c in contacts]
        task = ObjectWrenchTask("wrench", names, weight=WRENCH_WEIGHT)
        task.set_object_center(center)
        task.set_target(WRENCH)
        ctrl.add_task(task)
        if squeeze:
            sq = SqueezeForceTask("squeeze", names, normal_force=2.0, weight=10.0)
            sq.set_object_center(center)
            ctrl.add_task(sq, level=1 if same_level else 2)
        res = ctrl.solve(TRIFINGER_GRASP, np.zeros(robot.nv))
        assert res.found, res.status
        _assert_in_friction_cones(res, contacts, ctrl.state)
        out[squeeze] = (_lambda(res, contacts), contacts, center)
    lam0, contacts, center = out[False]
    lam1 = out[True][0]
    np.testing.assert_allclose(
        _object_wrench(lam1, tips, center), _object_wrench(lam0, tips, center), atol=1e-6
    )
    # internal part = projection of the pattern (2 N along each normal) onto null(G)
    G = _grasp(tips, center)
    _, s, Vt = np.linalg.svd(G)
    null = Vt[np.sum(s > 1e-9) :].T
    P = null @ null.T
    pattern = 2.0 * np.concatenate([c.normal for c in contacts])
    np.testing.assert_allclose(P @ lam1, P @ pattern, atol=1e-5)
    normals0 = [lam0[3 * i : 3 * i + 3] @ c.normal for i, c in enumerate(contacts)]
    normals1 = [lam1[3 * i : 3 * i + 3] @ c.normal for i, c in enumerate(contacts)]
    assert min(np.subtract(normals1, normals0)) > 1.0  # [N]


# ---------------------------------------------------------------- ContactForceTask
def test_contact_force_hits_its_target_when_unconstrained():
    robot, ctrl, contacts, _ = _trifinger_controller()
    c = contacts[0]
    t1 = np.cross(c.normal, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1)
    target = 1.5 * c.normal + 0.4 * t1 + 0.3 * np.cross(c.normal, t1)  # inside the cone
    task = ContactForceTask("f0", c.name, weight=1e3)
    task.set_target(target)
    ctrl.add_task(task)
    res = ctrl.solve(TRIFINGER_GRASP, np.zeros(robot.nv))
    np.testing.assert_allclose(res.forces[c.name], target, atol=1e-6)
    # the other contacts, with no task on them, carry (almost) nothing
    assert np.linalg.norm(res.forces[contacts[1].name]) < 1e-6


def test_contact_force_outside_the_cone_is_clipped_to_the_pyramid():
    robot, ctrl, contacts, _ = _trifinger_controller()
    c = contacts[1]
    t1 = np.cross(c.normal, [0.0, 0.0, 1.0])
    t1 /= np.linalg.norm(t1)
    task = ContactForceTask("f1", c.name, weight=1e3)
    task.set_target(0.5 * c.normal + 2.0 * t1)  # needs μ = 4
    ctrl.add_task(task)
    res = ctrl.solve(TRIFINGER_GRASP, np.zeros(robot.nv))
    assert res.found
    _assert_in_friction_cones(res, contacts, ctrl.state)
    assert res.residuals["f1"] > 0.5
    task.set_target(-1.0 * c.normal)  # pulling: the best unilateral force is zero
    res = ctrl.solve(TRIFINGER_GRASP, np.zeros(robot.nv))
    np.testing.assert_allclose(res.forces[c.name], 0.0, atol=1e-6)


# ---------------------------------------------------------------- TorqueTask
def test_torque_task_alone_gives_the_target_torque():
    """Fixed base, no contact: τ = τ*, and q̈ is the forward dynamics of τ* (pin.aba).

    The weight is 1e4: the regularisation 1e-6 ‖q̈‖² competes with ‖M q̈ − (τ* − h)‖², and the
    Panda's wrist inertias are ~1e-2 kg·m², so at weight 1 τ would miss τ* by ~1 %."""
    robot = panda()
    q, v = random_state(robot, 0, v_scale=0.3)
    tau_ref = np.array([5.0, -10.0, 3.0, 8.0, -1.0, 0.5, 0.2])
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(TorqueTask("tau", robot, target=tau_ref, weight=1e4))
    res = ctrl.solve(q, v)
    assert res.found, res.status
    np.testing.assert_allclose(res.tau, tau_ref, atol=1e-5)
    qdd = pin.aba(robot.model, robot.model.createData(), q, v, tau_ref)
    np.testing.assert_allclose(res.qdd, qdd, rtol=1e-4, atol=1e-4)


def test_heavy_torque_task_wins_over_a_posture_task():
    """The torque error falls with the torque weight (posture weight 1e-2, 1 rad away)."""
    robot = panda()
    tau_ref = np.array([2.0, -30.0, 1.0, 10.0, 0.5, 1.0, 0.1])
    errors = {}
    for weight in (1e1, 1e3, 1e5):
        ctrl = WholeBodyController(robot, dt=DT)
        posture = PostureTask("posture", robot, target={"panda_joint1": 1.0}, weight=1e-2)
        ctrl.add_task(posture)
        ctrl.add_task(TorqueTask("tau", robot, target=tau_ref, weight=weight))
        res = ctrl.solve(PANDA_READY, np.zeros(7))
        assert res.found, res.status
        errors[weight] = np.linalg.norm(res.tau - tau_ref)
    assert errors[1e5] < 5e-3  # [N·m]
    assert errors[1e1] > 20 * errors[1e3] > 400 * errors[1e5]


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
def test_torque_weight_1e6_against_a_posture_task_is_solved(solver):
    robot = panda()
    tau_ref = np.array([2.0, -30.0, 1.0, 10.0, 0.5, 1.0, 0.1])
    ctrl = WholeBodyController(robot, dt=DT, solver=solver)
    ctrl.add_task(PostureTask("posture", robot, target={"panda_joint1": 1.0}))
    ctrl.add_task(TorqueTask("tau", robot, target=tau_ref, weight=1e6))
    res = ctrl.solve(PANDA_READY, np.zeros(7))
    assert res.found, res.status
    assert np.linalg.norm(res.tau - tau_ref) < 0.05


@pytest.mark.parametrize(
    ("solver", "weight", "tol"),
    [
        ("proxsuite", 1e3, 5e-3),
        ("proxsuite", 1e6, 1e-5),
        ("daqp", 1e6, 1e-5),
    ],
)
def test_torque_task_with_contact_forces_uses_the_contact_jacobians(solver, weight, tol):
    """TriFinger: wrench on level 1, torques on level 2. τ = τ*, and independently
    τ = rnea(q, v, q̈) − Σ J_iᵀ λ_i (world-aligned tip Jacobians).

    The TriFinger's joint inertias are ~1e-3 kg·m², so the regularisation 1e-6 ‖q̈‖² is as large
    as a weight-1 torque cost: τ misses τ* by 0.27 N·m at weight 1, 2e-3 at 1e3, 2e-6 at 1e6."""
    robot, ctrl, contacts, center = _trifinger_controller(posture=False, solver=solver)
    wrench = ObjectWrenchTask("wrench", [c.name for c in contacts], weight=WRENCH_WEIGHT)
    wrench.set_object_center(center)
    wrench.set_target(WRENCH)
    ctrl.add_task(wrench, level=1)
    tau_ref = np.linspace(-0.2, 0.2, 9)
    ctrl.add_task(TorqueTask("tau", robot, target=tau_ref, weight=weight), level=2)
    q = TRIFINGER_GRASP
    v = np.random.default_rng(1).normal(scale=0.2, size=9)
    res = ctrl.solve(q, v)
    assert res.status == "solved", res.status
    np.testing.assert_allclose(res.tau, tau_ref, atol=tol)
    model, data = robot.model, robot.model.createData()
    tau = pin.rnea(model, data, q, v, res.qdd).copy()
    for c in contacts:
        J = pin.computeFrameJacobian(
            model, data, q, robot.frame_id(c.frame), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )[:3]
        tau -= J.T @ res.forces[c.name]
    np.testing.assert_allclose(res.tau, tau, atol=1e-9)
    lam = _lambda(res, contacts)
    np.testing.assert_allclose(_object_wrench(lam, _tips(robot, q), center), WRENCH, atol=1e-6)


# ---------------------------------------------------------------- ZmpTask (G1)
def _zmp(res, contacts, state, height=0.0):
    """ZMP of the contact forces on the plane z = height, from their world wrench."""
    F, N = np.zeros(3), np.zeros(3)
    for c in contacts:
        lam = res.forces[c.name]
        if c.model is SurfaceModel.WRENCH:
            w = state.placement(c.frame).act(pin.Force(lam[:3], lam[3:]))
            F += w.linear
            N += w.angular
        else:
            pts = state.position(c.frame) + c.corners_local @ state.rotation(c.frame).T
            f = lam.reshape(4, 3)
            F += f.sum(0)
            N += np.cross(pts, f).sum(0)
    return np.array([(height * F[0] - N[1]) / F[2], (N[0] + height * F[1]) / F[2]])


@pytest.mark.parametrize("model", [SurfaceModel.CORNERS, SurfaceModel.WRENCH])
@pytest.mark.parametrize("which", ["both", "left"])
def test_zmp_task_puts_the_cop_where_asked(model, which):
    scene = g1()
    robot, q0 = scene.robot, scene.params["q_stand"]
    ctrl = WholeBodyController(robot, dt=DT)
    contacts = []
    for side in ("left", "right"):
        c = SurfaceContact(
            f"{side}_foot",
            f"{side}_sole",
            half_length=scene.params["foot_half_length_m"],
            half_width=scene.params["foot_half_width_m"],
            mu=0.7,
            model=model,
        )
        ctrl.add_contact(c)
        contacts.append(c)
    state = RobotState(robot)
    state.update(q0, np.zeros(robot.nv))
    left = state.position("left_sole")[:2]
    mid = 0.5 * (left + state.position("right_sole")[:2])
    if which == "both":
        zmp = ZmpTask(weight=1e3)
        target = mid + np.array([0.03, 0.05])
        measured_on = contacts
    else:
        zmp = ZmpTask("zmp_left", contacts=["left_foot"], weight=1e3)
        target = left + np.array([0.04, -0.01])
        measured_on = contacts[:1]
    zmp.set_target(target)
    ctrl.add_task(zmp, level=1)
    com = ComTask()
    com.set_target(state.com)
    pelvis = FrameTask.orientation("pelvis", "pelvis")
    pelvis.set_target(state.placement("pelvis"))
    posture = PostureTask("posture", robot, weight=1e-2)
    posture.set_target(q0[robot.actuated_q])
    for t in (com, pelvis, posture):
        ctrl.add_task(t, level=2)
    res = ctrl.solve(q0, np.zeros(robot.nv))
    assert res.found, res.status
    np.testing.assert_allclose(_zmp(res, measured_on, ctrl.state), target, atol=1e-6)
    # and the solution is dynamically consistent: base rows M q̈ + h = J_cᵀ λ
    Jc = np.vstack([c.jacobian(ctrl.state) for c in contacts])
    lam = np.concatenate([res.forces[c.name] for c in contacts])
    base = (ctrl.state.M @ res.qdd + ctrl.state.h - Jc.T @ lam)[:6]
    np.testing.assert_allclose(base, 0.0, atol=1e-6)


# ---------------------------------------------------------------- input errors
def test_input_errors():
    robot, ctrl, contacts, center = _trifinger_controller()
    names = [c.name for c in contacts]
    with pytest.raises(InvalidInput, match="task 'w': mask must be 6 booleans"):
        ObjectWrenchTask("w", names, mask=(0,) * 6)
    with pytest.raises(InvalidInput, match="task 'w': needs at least one contact"):
        ObjectWrenchTask("w", [])
    w = ObjectWrenchTask("w", names)
    with pytest.raises(InvalidInput, match="object centre must be 3 finite numbers"):
        w.set_object_center([0.0, np.nan, 0.0])
    with pytest.raises(InvalidInput, match="wrench must be 6 finite numbers"):
        w.set_target(np.zeros(3))
    with pytest.raises(InvalidInput, match="a squeeze needs >= 2 contacts"):
        SqueezeForceTask("s", names[:1])
    with pytest.raises(InvalidInput, match=r"normal_force must be > 0 \[N\], got -1"):
        SqueezeForceTask("s", names, normal_force=-1.0)
    f = ContactForceTask("f", names[0])
    with pytest.raises(InvalidInput, match="force target must be 3 finite numbers"):
        f.set_target([1.0, 2.0])
    with pytest.raises(InvalidInput, match=r"ZMP target \[m\] must be 2 finite numbers"):
        ZmpTask().set_target([0.0, 0.0, 0.0])
    with pytest.raises(InvalidInput, match="torque target must be 9 finite numbers"):
        TorqueTask("tau", robot, target=np.zeros(7))
    # structure errors at add_task, nothing half-applied
    before = set(ctrl.tasks)
    with pytest.raises(
        StructureError, match=r"no active contact 'tip7'.*active contacts: \['tip0'"
    ):
        ctrl.add_task(ObjectWrenchTask("w2", ["tip0", "tip7"]))
    with pytest.raises(InvalidInput, match="contact 'tip0' has 3 force variables, the task 6"):
        ctrl.add_task(ContactForceTask("f6", "tip0", dim=6))
    assert set(ctrl.tasks) == before
    ik = WholeBodyController(robot, formulation=Formulation.VELOCITY_IK)
    with pytest.raises(StructureError, match="does not support the VELOCITY_IK formulation"):
        ik.add_task(TorqueTask("tau", robot))


def test_object_wrench_task_rejects_a_surface_contact():
    scene = g1()
    ctrl = WholeBodyController(scene.robot, dt=DT)
    ctrl.add_contact(SurfaceContact("foot", "left_sole", half_length=0.08, half_width=0.03))
    with pytest.raises(StructureError, match="contact 'foot' is not a PointContact"):
        ctrl.add_task(ObjectWrenchTask("w", ["foot"]))
    assert ctrl.tasks == {}
