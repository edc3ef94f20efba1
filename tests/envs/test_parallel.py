"""The two-arm PettingZoo environment."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mldenv


def test_pettingzoo_api_test_passes() -> None:
    env = mldenv.parallel_env()
    try:
        parallel_api_test(env, num_cycles=60)
    finally:
        env.close()


def test_pettingzoo_seed_test_passes() -> None:
    parallel_seed_test(lambda: mldenv.parallel_env(human=True))


def test_both_arms_act_at_once_and_see_each_other() -> None:
    env = mldenv.parallel_env(human=False)
    try:
        obs, infos = env.reset(seed=0)
        assert env.agents == ["robot_1", "robot_2"]
        q0 = {a: env.world.cell.robots[a].joint_positions() for a in env.agents}
        push = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0], np.float32)
        obs, rewards, _, _, infos = env.step({a: push for a in env.agents})
        for a in ("robot_1", "robot_2"):
            assert env.world.cell.robots[a].joint_positions()[0] - q0[a][0] > 0.1
            # The mate's two long links are the only obstacles without the person.
            assert obs[a]["obstacle_mask"].sum() == 2
            assert np.isfinite(infos[a]["mate_distances"]).all()
            assert np.isinf(infos[a]["person_distances"]).all()
            assert isinstance(rewards[a], float)
    finally:
        env.close()


def test_truncation_ends_every_agent() -> None:
    env = mldenv.parallel_env(human=False, max_episode_steps=3)
    try:
        env.reset(seed=1)
        for _ in range(3):
            _, _, _, trunc, _ = env.step({a: np.zeros(6, np.float32) for a in env.agents})
        assert all(trunc.values()) and env.agents == []
        with pytest.raises(RuntimeError, match="reset"):
            env.step({})
    finally:
        env.close()


def test_missing_actions_are_refused() -> None:
    env = mldenv.parallel_env(human=False)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="missing"):
            env.step({"robot_1": np.zeros(6, np.float32)})
        with pytest.raises(ValueError, match="finite"):
            env.step({a: np.full(6, np.nan) for a in env.agents})
    finally:
        env.close()
