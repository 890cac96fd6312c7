"""The Gymnasium insertion environment: API checker, spaces, reward, residual mode."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from wbc.envs import PandaInsertionEnv  # noqa: E402
from wbc.errors import InvalidInput  # noqa: E402


@pytest.fixture(scope="module")
def env():
    return PandaInsertionEnv(1.0, reset_mode="teleport", time_limit_s=1.0)


def test_env_checker_passes(env):
    check_env(env, skip_render_check=True)


def test_spaces_reward_and_time_limit(env):
    obs, info = env.reset(seed=1)
    assert obs.shape == (21,) and obs.dtype == np.float32
    assert info["reset_time_s"] == 0.0
    np.testing.assert_allclose(obs[6:9], env.geometry.goal.translation, atol=1e-6)
    rewards, truncated, steps = [], False, 0
    while not truncated:
        # hold the current pose, stiff: the error stays what it was, reward ≈ -1
        obs, reward, terminated, truncated, info = env.step(np.r_[np.zeros(6), np.ones(3)])
        rewards.append(reward)
        steps += 1
        assert not terminated
    assert steps == 10  # 1 s at 10 Hz
    assert np.all(np.abs(np.array(rewards) + 1.0) < 0.2)
    np.testing.assert_allclose(obs[15:18], 1000.0, atol=1e-3)  # stiffness reached the command


def test_residual_zero_action_reproduces_the_nominal_policy():
    env = PandaInsertionEnv(
        1.0, residual=True, nominal="hybrid", reset_mode="teleport", time_limit_s=4.0
    )
    env.reset(seed=0)
    done, info, reward = False, {}, -1.0
    while not done:
        _, reward, terminated, truncated, info = env.step(np.zeros(9, dtype=np.float32))
        done = terminated or truncated
    assert info["is_success"]
    assert reward > -0.3  # the error at the end (mostly ~1° of tilt) is small vs the start


def test_safe_reset_drives_to_the_next_start():
    env = PandaInsertionEnv(5.0, reset_mode="safe", time_limit_s=1.0)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.r_[0.0, 0.0, -1.0, np.zeros(3), np.ones(3)])  # push down 1 cm per step
    _, info = env.reset()
    assert info["reset_time_s"] > 0.0


def test_bad_arguments_name_the_choices():
    with pytest.raises(InvalidInput, match=r"unknown scenario 'up'.*below"):
        PandaInsertionEnv(scenario="up")
    with pytest.raises(InvalidInput, match=r"unknown reset_mode 'x'.*safe"):
        PandaInsertionEnv(reset_mode="x")
