"""The batched vector env against Gymnasium's own SyncVectorEnv over one-arm envs (the
oracle: the same seeds and actions give the same episodes), its errors, ``make_vec`` and
the SB3 adapter."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.wrappers import TimeLimit

import mldenv  # noqa: F401 (registers the id)
from mldenv.envs.shared_workspace import SharedWorkspaceEnv
from mldenv.envs.vector import SharedWorkspaceVectorEnv
from mldenv.learning.vecenv import SB3VecEnv, copy_infos
from mldenv.world.controllers import scripted_action

N = 3
STEPS = 90


def _same_obs(a: Any, b: Any) -> None:
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-6, err_msg=k)


@pytest.mark.parametrize(
    ("mate", "shield"), [("random", None), ("scripted", None), ("random", "ssm")]
)
def test_equals_sync_vector_env_of_one_arm_envs(mate: str, shield: str | None) -> None:
    def single() -> gym.Env[Any, Any]:
        env = SharedWorkspaceEnv(dynamics="kinematic", mate_policy=mate, shield=shield)
        return TimeLimit(env, 40)

    oracle = SyncVectorEnv([single] * N, autoreset_mode=AutoresetMode.SAME_STEP)
    venv = SharedWorkspaceVectorEnv(N, mate_policy=mate, shield=shield)
    slowed = 0
    rng = np.random.default_rng(7)
    ends = {"terminated": 0, "truncated": 0}
    try:
        want, want_info = oracle.reset(seed=11)
        got, got_info = venv.reset(seed=11)
        _same_obs(got, want)
        np.testing.assert_allclose(got_info["distance_to_goal"], want_info["distance_to_goal"])
        for _ in range(STEPS):
            actions = rng.uniform(-1.0, 1.0, (N, 6))
            # Copy 0 pursues its box, so episodes end by success as well as by time.
            actions[0] = scripted_action(oracle.envs[0].unwrapped.world, "robot_1")
            want, w_rew, w_term, w_trunc, w_info = oracle.step(actions)
            got, g_rew, g_term, g_trunc, g_info = venv.step(actions)
            _same_obs(got, want)
            np.testing.assert_allclose(g_rew, w_rew, rtol=0, atol=1e-9)
            np.testing.assert_array_equal(g_term, w_term)
            np.testing.assert_array_equal(g_trunc, w_trunc)
            np.testing.assert_allclose(
                g_info["distance_to_goal"], w_info["distance_to_goal"], rtol=0, atol=1e-12
            )
            for key in ("is_success", "reward_case"):
                np.testing.assert_array_equal(g_info[key], w_info[key], err_msg=key)
            assert _plain(copy_infos(g_info, N)) == _plain(copy_infos(w_info, N))
            ended = w_term | w_trunc
            np.testing.assert_array_equal(g_info.get("_final_obs", np.zeros(N, bool)), ended)
            for c in np.flatnonzero(ended):
                _same_obs(g_info["final_obs"][c], w_info["final_obs"][c])
                final = [copy_infos(i["final_info"], N)[c] for i in (g_info, w_info)]
                assert _plain(final[0]) == _plain(final[1])
            slowed += int(np.sum(w_info["shield_intervened"]))
            ends["terminated"] += int(w_term.sum())
            ends["truncated"] += int(w_trunc.sum())
    finally:
        oracle.close()
        venv.close()
    assert ends["terminated"] >= 1 and ends["truncated"] >= 2
    # Shielded, the monitor slowed some commands (the batch's verdicts are compared above).
    assert (slowed > 0) == (shield is not None)


def _plain(x: Any) -> Any:
    """Comparable: floats rounded to 1e-9, arrays as lists of them, numpy scalars as
    Python ones."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return np.round(x.astype(np.float64), 9).tolist()
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return round(x, 9)
    return x


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="num_envs must be an int >= 1"):
        SharedWorkspaceVectorEnv(0)
    with pytest.raises(ValueError, match=r"dynamics='kinematic'.*SyncVectorEnv"):
        SharedWorkspaceVectorEnv(2, dynamics="physics")
    with pytest.raises(ValueError, match="obstacle_source='privileged'"):
        SharedWorkspaceVectorEnv(2, obstacle_source="camera_labels")
    with pytest.raises(ValueError, match="mate_policy"):
        SharedWorkspaceVectorEnv(2, mate_policy="dance")
    venv = SharedWorkspaceVectorEnv(2, mate_policy=lambda obs: np.zeros((3, 6)))
    try:
        with pytest.raises(RuntimeError, match="reset"):
            venv.step(np.zeros((2, 6)))
        venv.reset(seed=0)
        with pytest.raises(ValueError, match=r"actions must have shape \(2, 6\)"):
            venv.step(np.zeros(6))
        with pytest.raises(ValueError, match="mate_policy must return shape"):
            venv.step(np.zeros((2, 6)))
        venv.mate_policy = "idle"
        with pytest.raises(ValueError, match="finite"):
            venv.step(np.full((2, 6), np.nan))
        with pytest.raises(ValueError, match="2 seeds"):
            venv.reset(seed=[1, 2, 3])
    finally:
        venv.close()


def test_make_vec_builds_the_batched_env() -> None:
    venv = gym.make_vec("mldenv/SharedWorkspace-v0", num_envs=2, mate_policy="random")
    try:
        assert isinstance(venv, SharedWorkspaceVectorEnv)
        assert venv.max_episode_steps == 40 and venv.num_envs == 2
        obs, _ = venv.reset(seed=1)
        assert venv.observation_space.contains(obs)
        assert venv.single_action_space.shape == (6,)
    finally:
        venv.close()


def test_sb3_adapter_hands_over_ends_and_seeds() -> None:
    from stable_baselines3 import PPO

    venv = SB3VecEnv(SharedWorkspaceVectorEnv(2, max_episode_steps=5))
    try:
        venv.seed(4)
        first = venv.reset()
        again, _ = venv.venv.reset(seed=4)
        _same_obs(first, again)
        venv.seed(4)
        venv.reset()
        for _ in range(5):
            venv.step_async(np.zeros((2, 6), np.float32))
            _, rewards, dones, infos = venv.step_wait()
            assert rewards.dtype == np.float32 and len(infos) == 2
        assert dones.all()
        for info in infos:
            assert info["TimeLimit.truncated"] is True
            assert info["terminal_observation"]["joint_positions"].shape == (6,)
            assert isinstance(info["distance_to_goal"], float)
        # Five still steps end where the arm started: the next episode starts there too.
        np.testing.assert_allclose(
            infos[0]["terminal_observation"]["joint_positions"], first["joint_positions"][0]
        )
        model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)
        model.learn(32)
        assert model.num_timesteps == 32
    finally:
        venv.close()
