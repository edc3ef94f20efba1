"""The place task on its own: the goal is the centre of the box's opening, the reward is
the paper's Eq. 1 on the state's distances with ``reward="paper"`` and the wait reward's
terms on the state by default, success is the tolerance, and the pose above the box is
fixed at the episode's start."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv import geometry
from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.sim.cell import AGENTS, BOX_HEIGHT
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import fixed_controller, scripted_action
from mldenv.world.task import PlaceTask
from mldenv.world.workspace import Workspace


@pytest.fixture(scope="module")
def world() -> Iterator[Workspace]:
    w = Workspace(WorkspaceConfig(human=False, goal_tolerance=0.1, reward="paper"))
    w.reset(np.random.default_rng(3))
    yield w
    w.close()


def test_reward_and_info_are_the_papers_on_the_state(world: Workspace) -> None:
    for agent in AGENTS:
        s = world.state(agent)
        reward, info = world.task.reward_and_info(agent, s)
        goal = world.task.goal(agent)
        assert goal[2] == BOX_HEIGHT
        d_goal = float(np.linalg.norm(s.joints[3] - goal))
        want, case = geometry.piecewise_reward_case(d_goal, s.features.joint_min_distances)
        assert reward == want and info["reward_case"] == case.name.lower()
        assert info["distance_to_goal"] == d_goal
        assert info["is_success"] == (d_goal <= 0.1)
        np.testing.assert_array_equal(info["mate_distances"], s.features.mate_min_distances)


def test_the_default_reward_prices_the_person_and_the_arms_speed() -> None:
    env = SharedWorkspaceParallelEnv(scenario="lingering", dynamics="kinematic")
    try:
        env.reset(seed=11)
        seen = set()
        rng = np.random.default_rng(0)
        for _ in range(40):
            actions = {a: rng.uniform(-1, 1, 6).astype(np.float32) for a in env.agents}
            _, rewards, _, _, infos = env.step(actions)
            for agent, info in infos.items():
                d = info["distance_to_goal"]
                near = max(0.0, 1.0 - float(np.min(info["person_distances"])) / 0.4)
                want = 2.0 if d <= 0.15 and near == 0 else -d / 2
                want -= near * (1.0 + 4.0 * info["arm_speed"]) + (near > 0)
                touched = info["collisions"]
                want -= 10.0 * bool(info["person_contacts_moving"] or touched["arm_arm"])
                want -= 0.5 * bool(touched["arm_table"]) + 0.5 * bool(touched["arm_fixture"])
                assert rewards[agent] == pytest.approx(want)
                seen.add(near > 0)
            if not env.agents:
                env.reset(seed=12)
        assert seen == {True, False}  # a person came inside a sphere, and was outside
    finally:
        env.close()


def test_the_pose_above_the_box_is_kept_from_the_episode_start(world: Workspace) -> None:
    target = world.task.target_pose("robot_1").copy()
    arm = world.cell.robots["robot_1"]
    arm.reset(np.clip(arm.joint_positions() + 0.2, arm.lower, arm.upper))
    np.testing.assert_array_equal(world.task.target_pose("robot_1"), target)
    action = scripted_action(world, "robot_1")
    np.testing.assert_allclose(
        action, np.clip(2.0 * (target - arm.joint_positions()) / arm.max_velocity, -1, 1)
    )
    world.reset_arm("robot_1", np.random.default_rng(4))
    assert not np.array_equal(world.task.target_pose("robot_1"), target)


def test_a_task_without_an_episode_and_unknown_names_raise(world: Workspace) -> None:
    task = PlaceTask(world.sim, world.cell, world.config)
    with pytest.raises(RuntimeError, match="reset"):
        task.target_pose("robot_1")
    with pytest.raises(ValueError, match="agent"):
        task.reward_and_info("robot_3", world.state("robot_1"))
    with pytest.raises(ValueError, match="controller must be one of"):
        fixed_controller("dance", world, 0)
