"""The shift's envs: Gymnasium's and PettingZoo's own checkers in both dynamics, the goal in
the observation where the world has it (transformed here with NumPy), a controller that
only reads the observation sorting items through the env's gripper, the reward's events,
bad options named."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import (
    env_reset_passive_checker,
    env_step_passive_checker,
)
from pettingzoo.test import parallel_api_test

import mldenv
from mldenv.envs.shift import ShiftEnv, ShiftTerms
from mldenv.world.shift import ShiftConfig
from mldenv.world.sorting import DOWN
from mldenv.world.task import reaching_pose

SHORT = {"duration": 6.0, "scenario": "none"}


def test_the_one_arm_env_passes_gymnasiums_checker() -> None:
    env = gym.make("mldenv/Shift-v0", shift=SHORT, dynamics="kinematic")
    try:
        check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()


def test_the_physics_env_keeps_gymnasiums_api_and_repeats_a_seed_closely() -> None:
    """Gymnasium's passive checks; a seed's shift again to a micrometre (PyBullet keeps
    what a saved state does not: its contact pairs' history, so not to the bit)."""
    env = ShiftEnv(shift=SHORT, dynamics="physics")
    try:
        obs, _ = env_reset_passive_checker(env, seed=123)
        again, _ = env.reset(seed=123)
        for key in obs:
            np.testing.assert_allclose(obs[key], again[key], atol=1e-5)
        for _ in range(3):
            env_step_passive_checker(env, env.action_space.sample())
        assert env.observation_space.contains(env.reset(seed=1)[0])
    finally:
        env.close()


def test_the_two_arm_env_passes_pettingzoos_checker() -> None:
    env = mldenv.shift_parallel_env(shift=SHORT, dynamics="kinematic", shield="ssm")
    try:
        parallel_api_test(env, num_cycles=25)
    finally:
        env.close()


def _world_goal(env: ShiftEnv, obs: dict) -> np.ndarray:
    arm = env.world.cell.robots[env.agent]
    rot = np.array(
        env.world.sim.client.getMatrixFromQuaternion(arm.base_orientation.tolist())
    ).reshape(3, 3)
    out: np.ndarray = rot @ obs["goal"].astype(np.float64) + arm.base_position
    return out


def test_a_controller_reading_only_the_observation_sorts_through_the_env() -> None:
    env = ShiftEnv(
        "robot_1", "idle", shift={"duration": 45.0, "scenario": "none"}, dynamics="kinematic"
    )
    try:
        obs, info = env.reset(seed=3)
        arm = env.world.cell.robots["robot_1"]
        total, events = 0.0, []
        for _ in range(150):
            goal = _world_goal(env, obs)
            np.testing.assert_allclose(goal, info["goal"], atol=1e-4)
            # Up, over the goal high (clear of the table and the boxes), then onto it.
            tool = env.world.workspace.distance_frames("robot_1")[3]
            near = np.linalg.norm(tool[:2] - goal[:2]) < 0.06
            if near:
                target = goal
            elif tool[2] < 0.95:
                target = np.array([*tool[:2], 1.0])
            else:
                target = np.array([*goal[:2], 1.0])
            q = env.world.workspace.joint_positions("robot_1")
            gap = reaching_pose(env.world.sim, arm, target, DOWN) - q
            action = 3.0 * gap / arm.max_velocity
            action /= max(1.0, float(np.abs(action).max()))
            obs, reward, terminated, truncated, info = env.step(action.astype(np.float32))
            total += reward
            events += info["events"]
            assert obs["holding"][0] == float(env.world.heap.held_by(0) >= 0)
            if terminated or truncated:
                break
        assert info["items_sorted"] >= 3 and info["wrong_box"] == 0
        assert events.count("sorted") == info["items_sorted"]
        assert events.count("grasped") >= info["items_sorted"]
        assert info["heap"]["lost"] == 0
    finally:
        env.close()


def test_the_events_are_what_the_reward_adds() -> None:
    terms = ShiftTerms()
    env = ShiftEnv("robot_2", "scripted", shift=SHORT, dynamics="kinematic")
    plain = ShiftEnv(
        "robot_2",
        "scripted",
        shift=SHORT,
        terms=ShiftTerms(0.0, 0.0, 0.0, 0.0, 0.0),
        dynamics="kinematic",
    )
    try:
        for e in (env, plain):
            e.reset(seed=5)
        rng = np.random.default_rng(0)
        dropped = 0
        for _ in range(15):
            a = rng.uniform(-1, 1, 6).astype(np.float32)
            _, r, *_, info = env.step(a)
            _, r0, *_, info0 = plain.step(a)
            assert info["events"] == info0["events"]
            heap = env.world.heap
            now = int(((heap.place == 4) & (heap.last_arm == 1)).sum())
            ev = info["events"]
            extra = (
                terms.grasped * ev.count("grasped")
                + terms.sorted * ev.count("sorted")
                - terms.wrong_box * ev.count("wrong_box")
                - terms.knock * (info["collisions"].get("arm_item", 0) > 0)
                - terms.dropped * (now - dropped)
            )
            dropped = now
            assert r - r0 == pytest.approx(extra, abs=1e-9)
    finally:
        env.close()
        plain.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"agent": "robot_3"}, "agent must be one of"),
        ({"mate_policy": "clever"}, "mate_policy must be one of"),
        ({"shift": {"items": -1}}, "items must be an integer"),
        ({"shift": {"colour": "red"}}, "shift options have no"),
        ({"flat_observation": True}, "Dict"),
        ({"render_mode": "human"}, "render_mode"),
        ({"shift": ShiftConfig(), "dynamics": "kinematic"}, "in the ShiftConfig's world"),
        (
            {"shift": {"world": {"dynamics": "kinematic"}}, "dynamics": "physics"},
            r"\['dynamics'\] are given both",
        ),
    ],
)
def test_bad_env_options_are_named(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ShiftEnv(**kwargs)


@pytest.mark.parametrize(
    ("terms", "error", "message"),
    [
        ({"sorted": -1.0}, ValueError, "ShiftTerms.sorted must be finite and >= 0"),
        ({"knock": float("nan")}, ValueError, "ShiftTerms.knock"),
        ({"grasped": "1"}, TypeError, "ShiftTerms.grasped must be a number"),
        ({"dropped": True}, TypeError, "ShiftTerms.dropped must be a number"),
    ],
)
def test_bad_reward_terms_are_named(terms: dict, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        ShiftTerms(**terms)
