"""Joint-limit acceleration bounds: hard one-step bound, braking envelope, never empty."""

import numpy as np
import pytest
from core_models import panda, panda_q

from wbc import InvalidInput
from wbc.constraints import JointLimits


def test_bounds_never_empty_and_never_cross_in_one_step():
    robot = panda()
    jl = JointLimits(robot)
    rng = np.random.default_rng(0)
    dt = 1e-3
    for _ in range(200):
        q = robot.random_configuration(rng)
        q += rng.normal(scale=0.05, size=7)  # some states slightly past a limit
        v = rng.normal(scale=3.0, size=7)
        lower, upper = jl.bounds(q, v, dt)
        assert np.all(lower <= upper)
        # at the upper bound, the next position does not pass the limit (if it was inside)
        inside = q < robot.position_upper
        q_next = q + (v + upper * dt) * dt
        assert np.all(q_next[inside] <= robot.position_upper[inside] + 1e-12)


def test_fast_joint_far_from_its_limit_is_not_asked_for_an_impossible_stop():
    robot = panda()
    jl = JointLimits(robot, braking_acceleration=20.0, max_deceleration=200.0)
    q = panda_q()
    i = 0  # joint 1: limit at 2.8973 rad
    q[i] = 2.6  # 0.3 rad away
    v = np.zeros(7)
    v[i] = 2.0  # inside the envelope (sqrt(2 * 20 * 0.3) = 3.46 rad/s) and the 2.175 limit
    lower, upper = jl.bounds(q, v, 1e-3)
    assert upper[i] > 0  # inside the envelope: may still accelerate
    v[i] = 5.0  # over the velocity limit and the envelope, far from crossing in one step
    lower, upper = jl.bounds(q, v, 1e-3)
    assert upper[i] == pytest.approx(-200.0)  # brake hard, not -(5 - 2.175) / 1e-3 = -2825


def test_validation():
    with pytest.raises(InvalidInput, match="max_deceleration must be >= braking_acceleration"):
        JointLimits(panda(), braking_acceleration=50.0, max_deceleration=10.0)
    with pytest.raises(InvalidInput, match="braking_acceleration must be > 0"):
        JointLimits(panda(), braking_acceleration=0.0)
