"""The benchmark cases: each builds, runs closed-loop ticks with every level solved, and does
the physics it claims (tracking, contact forces that carry the load). No timing assertions."""

from __future__ import annotations

import numpy as np
import pytest

from wbc import bench
from wbc.errors import InvalidInput

TICKS = 60


def _run(case: bench.BenchCase, ticks: int = TICKS):
    loop = bench._ClosedLoop(case)
    results = []
    for _ in range(ticks):
        case.move_targets(loop.t)
        result = case.controller.solve(loop.q, loop.v, loop.t)
        loop.advance(result.qdd)
        results.append(result)
    return loop, results


@pytest.fixture(scope="module", params=bench.CASE_NAMES)
def ran(request):
    case = bench.make_case(request.param)
    loop, results = _run(case)
    return case, loop, results


def test_every_tick_found_on_every_level(ran):
    case, _, results = ran
    for k, r in enumerate(results):
        assert r.found and not r.fallback, f"{case.name} tick {k}: {r.status}"
        assert r.status == "solved", f"{case.name} tick {k}: {r.status}"
        assert all(level.found for level in r.levels), f"{case.name} tick {k}: {r.levels}"
        assert np.all(np.isfinite(r.tau))
    n_levels = {"panda_2levels": 2, "humanoid_3levels": 3}.get(case.name, 1)
    assert len(results[-1].levels) == n_levels


def test_closed_loop_moves_and_tracks(ran):
    case, loop, results = ran
    # the loop integrates: the state changed, so each tick solved a new QP
    assert np.linalg.norm(loop.q - case.q0) > 1e-6
    assert loop.t == pytest.approx(TICKS * bench.DT_S)
    ctrl = case.controller
    for task, _ in ctrl.tasks.values():
        if task.name == "posture" or getattr(task, "force_task", False):
            continue
        # hand / fingertip / CoM targets start at the current pose and move slowly
        assert np.linalg.norm(task.error) < 5e-3, f"{case.name}: {task.name} {task.error}"


def test_contact_forces_carry_the_load(ran):
    case, _, results = ran
    r = results[-1]
    ctrl = case.controller
    if case.name.startswith("panda"):
        assert r.forces == {}
        return
    total = sum(f.reshape(-1, 3).sum(axis=0) for f in r.forces.values())
    for c in ctrl.contacts.values():
        normal = c.normal_forces(r.forces[c.name], ctrl.state)
        assert np.all(normal >= c.min_normal_force - 1e-6), (c.name, normal)
    t = ctrl.state.t
    w = 2 * np.pi * 0.5
    if case.name == "trifinger":
        # the cube's weight plus its vertical acceleration push the fingers down
        acc_z = 0.01 * w**2 * np.cos(w * t)
        expected = -bench.CUBE_MASS_KG * (bench.GRAVITY_MPS2 + acc_z)
        np.testing.assert_allclose(total, [0.0, 0.0, expected], atol=1e-4)
    else:
        # the floor carries the robot: sum f = m (g + a_com), a_com small
        weight = ctrl.state.mass * bench.GRAVITY_MPS2
        assert total[2] == pytest.approx(weight, rel=0.02)
        assert abs(total[0]) < 0.02 * weight and abs(total[1]) < 0.05 * weight


def test_humanoid_feet_stay_put():
    case = bench.make_case("humanoid")
    ctrl = case.controller
    ctrl.state.update(case.q0, case.v0)
    soles = {n: ctrl.state.position(c.frame).copy() for n, c in ctrl.contacts.items()}
    np.testing.assert_allclose([p[2] for p in soles.values()], 0.0, atol=1e-9)
    loop, _ = _run(case, 40)
    ctrl.state.update(loop.q, loop.v)
    for n, c in ctrl.contacts.items():
        np.testing.assert_allclose(ctrl.state.position(c.frame), soles[n], atol=1e-6)


def test_run_case_report_fields():
    res = bench.run_case("panda", ticks=20, warmup=5)
    d = res.to_dict()
    assert d["ticks"] == 20 and d["warmup"] == 5 and d["found_rate"] == 1.0
    assert 0 < d["median_us"] <= d["p95_us"] <= d["p99_us"] <= d["max_us"]
    for key in ("update_us", "solve_us", "solver_us", "result_us"):
        assert d[key] > 0, key
    assert (d["nv"], d["nx"], d["levels"]) == (7, 7, 1)
    assert d["rebuilds"] == 0  # warm-started on every timed tick
    table = bench.format_table({"meta": {}, "cases": {"panda": d}})
    assert table.splitlines()[0].split()[:5] == ["case", "ticks", "median_us", "p95_us", "p99_us"]
    assert table.splitlines()[1].split()[0] == "panda"


def test_compare_ratios():
    keys = ("median_us", "p95_us", "p99_us", "update_us", "assemble_us", "solve_us", "result_us")
    a = {"cases": {"panda": dict.fromkeys(keys, 10.0), "trifinger": dict.fromkeys(keys, 1.0)}}
    b = {"cases": {"panda": dict.fromkeys(keys, 25.0)}}
    text = bench.compare(a, b)
    line = next(s for s in text.splitlines() if s.startswith("panda"))
    assert line.split()[1:] == ["10.0", "25.0"] + ["2.50"] * len(keys)
    assert "trifinger" in text.splitlines()[-1]  # in one file only


def test_bad_input_names_the_choices():
    with pytest.raises(InvalidInput, match="valid cases: \\['panda'"):
        bench.make_case("atlas")
    with pytest.raises(InvalidInput, match="'atlas'"):
        bench.run(["atlas"])
    with pytest.raises(InvalidInput, match="ticks must be an integer >= 1, got 0"):
        bench.run_case("panda", ticks=0)
    with pytest.raises(InvalidInput, match="warmup must be an integer >= 0, got -1"):
        bench.run_case("panda", ticks=5, warmup=-1)


def test_environment_records_the_versions_that_set_the_numbers():
    """The benchmark JSONs say what they ran on: the installed MuJoCo, Pinocchio, solvers."""
    import mujoco
    import pinocchio

    env = bench.environment()
    assert env["mujoco"] == mujoco.__version__
    assert env["pin"] == pinocchio.__version__
    for key in ("wbc", "commit", "python", "numpy", "proxsuite", "daqp", "qpsolvers", "date"):
        assert isinstance(env[key], str) and env[key], key
    assert env["daqp"] != "unknown"  # a dependency: always installed


def _cuboid_retry_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_cuboid_retry.py"
    spec = importlib.util.spec_from_file_location("bench_cuboid_retry", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cuboid_retry_benchmark_counts_every_tick_once_and_rejects_bad_input():
    script = _cuboid_retry_script()
    for kwargs, match in (
        ({"goal": 60, "seconds": 1.0}, "goal must be in"),
        ({"goal": -1, "seconds": 1.0}, "goal must be in"),
        ({"goal": 59, "seconds": 0.0}, "seconds must be"),
        ({"goal": 59, "seconds": float("nan")}, "seconds must be"),
        ({"goal": 59, "seconds": 1.0, "iter_limit": 0}, "iter_limit must be"),
        ({"goal": 59, "seconds": 1.0, "iter_limit": 2.5}, "iter_limit must be"),
    ):
        with pytest.raises(InvalidInput, match=match):
            script.run(**kwargs)
    out = script.run(59, 0.3)  # before any third finger joins: no retry, no failure
    assert out["solved"]["ticks"] == 300
    assert out["retried"]["ticks"] == 0 and out["failed"]["ticks"] == 0
    s = out["solved"]
    assert 0.0 < s["median_ms"] <= s["p99_ms"] <= s["max_ms"]
    assert out["daqp_iter_limit"] == 50
    from wbc.trifinger import controller

    assert script.run(59, 0.01, iter_limit=7)["daqp_iter_limit"] == 7
    assert controller.DAQP_ITER_LIMIT == 50  # put back after the run
