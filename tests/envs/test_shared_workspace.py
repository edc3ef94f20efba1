"""``mldenv/SharedWorkspace-v0`` as Gymnasium users meet it."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mldenv  # noqa: F401  (registers the id)
from mldenv.envs.shared_workspace import SharedWorkspaceEnv

ID = "mldenv/SharedWorkspace-v0"


@pytest.fixture
def env() -> Iterator[gym.Env]:
    e = gym.make(ID)
    yield e
    e.close()


def rollout(env: gym.Env, seed: int, steps: int) -> list:
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(1234)
    out = [(obs, info)]
    for _ in range(steps):
        step = env.step(rng.uniform(-1, 1, 6).astype(np.float32))
        out.append(step)
        if step[2] or step[3]:
            obs, info = env.reset()
            out.append((obs, info))
    return out


def same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize(
    "kwargs", [{}, {"agent": "robot_2", "human": False}, {"flat_observation": True}]
)
def test_gymnasium_env_checker_passes(kwargs: dict) -> None:
    # filterwarnings = error in pyproject: any warning from the checker fails the test.
    e = SharedWorkspaceEnv(**kwargs)
    try:
        check_env(e, skip_render_check=True)
    finally:
        e.close()


def test_same_seed_and_actions_give_identical_rollouts() -> None:
    a, b = gym.make(ID), gym.make(ID)
    try:
        assert same(rollout(a, 7, 60), rollout(b, 7, 60))
    finally:
        a.close()
        b.close()


def test_seeds_draw_different_walks_and_start_poses(env: gym.Env) -> None:
    env.reset(seed=1)
    base = env.unwrapped
    walk1, q1 = base.walk, base.arm.joint_positions()
    env.reset(seed=2)
    assert base.walk != walk1
    assert not np.array_equal(base.arm.joint_positions(), q1)
    speeds = set()
    for s in range(20):
        env.reset(seed=s)
        speeds.add(round(base.walk.speed, 6))
        assert 0.3 <= base.walk.speed <= 1.5
    assert len(speeds) == 20


def test_reset_after_an_episode_matches_a_fresh_reset() -> None:
    a, b = gym.make(ID), gym.make(ID)
    try:
        rollout(a, 3, 45)
        assert same(a.reset(seed=11), b.reset(seed=11))
    finally:
        a.close()
        b.close()


def test_episode_is_truncated_at_40_steps(env: gym.Env) -> None:
    env.reset(seed=0)
    for i in range(40):
        _, _, terminated, truncated, info = env.step(np.zeros(6, np.float32))
        assert not terminated
        assert truncated == (i == 39)
    assert set(info) >= {
        "distance_to_goal",
        "person_distances",
        "mate_distances",
        "collisions",
        "reward_case",
        "is_success",
    }
    assert set(info["collisions"]) == {"arm_person", "arm_arm", "arm_table", "arm_fixture"}


def test_reward_is_the_papers_on_the_step_distances() -> None:
    from mldenv import geometry

    env = gym.make(ID, reward="paper")
    try:
        env.reset(seed=5)
        _, reward, _, _, info = env.step(np.zeros(6, np.float32))
    finally:
        env.close()
    joint = np.minimum(info["person_distances"], info["mate_distances"])
    assert reward == pytest.approx(geometry.piecewise_reward(info["distance_to_goal"], joint))


def test_bad_actions_and_misuse() -> None:
    e = SharedWorkspaceEnv()
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(6))
    e.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        e.step(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        e.step(np.array([0, 0, np.nan, 0, 0, 0]))
    # Out of range is clipped, not refused.
    e.step(np.full(6, 7.0))
    e.close()
    e.close()
    for bad in (
        {"agent": "robot_3"},
        {"mate_policy": "dance"},
        {"max_obstacles": 0},
        {"safety_radius": -1.0},
    ):
        with pytest.raises(ValueError):
            SharedWorkspaceEnv(**bad)


@pytest.mark.parametrize("policy", ["idle", "random", "scripted", "callable"])
def test_mate_policies_move_the_mate_as_asked(policy: str) -> None:
    seen = []

    def mate(obs):  # type: ignore[no-untyped-def]
        seen.append(obs)
        return np.full(6, 0.2)

    e = SharedWorkspaceEnv(mate_policy=mate if policy == "callable" else policy, human=False)
    try:
        e.reset(seed=0)
        q0 = e.mate.joint_positions()
        for _ in range(3):
            e.step(np.zeros(6))
        moved = np.abs(e.mate.joint_positions() - q0).max()
        if policy == "idle":
            # Held at zero velocity against gravity, a velocity-controlled arm creeps by
            # a millirad or so; a moving one covers tenths of a radian.
            assert moved < 1e-2
        else:
            assert moved > 0.05
        if policy == "callable":
            assert len(seen) == 3 and e.observation_space.contains(seen[0])
    finally:
        e.close()


def test_flat_observation_is_the_originals_90_vector() -> None:
    e = SharedWorkspaceEnv(flat_observation=True, human=False)
    try:
        obs, _ = e.reset(seed=0)
        assert obs.shape == (90,)
        # Two mate links fill two slots; the other five hold the padding value 10.
        pts = obs[6:].reshape(7, 4, 3)
        assert np.all(pts[2:] == 10.0)
        assert np.all(np.abs(pts[:2]) < 10.0)
    finally:
        e.close()


def test_render_shows_the_cell() -> None:
    e = gym.make(ID, render_mode="rgb_array")
    try:
        e.reset(seed=0)
        img = e.render()
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        assert img.std() > 10
    finally:
        e.close()


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_ten_thousand_reset_step_cycles_keep_memory_flat() -> None:
    # One physics substep per step keeps the loop fast; the clients, bodies and buffers
    # created per cycle are what would leak.
    e = SharedWorkspaceEnv(control_period=1 / 240, human=True)
    try:
        for i in range(10_000):
            if i == 1_000:
                warm = _rss_mb()
            e.reset(seed=i)
            e.step(np.zeros(6, np.float32))
        assert _rss_mb() - warm < 8.0, (warm, _rss_mb())
    finally:
        e.close()


def test_two_envs_in_one_process_do_not_disturb_each_other() -> None:
    a, b = gym.make(ID), gym.make(ID)
    solo = gym.make(ID)
    try:
        a.reset(seed=4)
        b.reset(seed=9)
        solo.reset(seed=4)
        act = np.full(6, 0.3, np.float32)
        for _ in range(5):
            b.step(-act)
            got = a.step(act)
            want = solo.step(act)
        assert same(got, want)
    finally:
        for e in (a, b, solo):
            e.close()


def _make() -> gym.Env:
    # A spawned worker unpickles this by reference, importing this module (and so mldenv,
    # which registers the id) first.
    return gym.make(ID, human=False)


def test_works_in_subprocesses_started_with_spawn() -> None:
    from gymnasium.vector import AsyncVectorEnv

    vec = AsyncVectorEnv([_make, _make], context="spawn")
    try:
        obs, _ = vec.reset(seed=[0, 1])
        assert obs["joint_positions"].shape == (2, 6)
        obs, rewards, *_ = vec.step(np.zeros((2, 6), np.float32))
        assert rewards.shape == (2,) and np.isfinite(rewards).all()
    finally:
        vec.close()


def test_several_people_each_walk_their_own_way() -> None:
    e = SharedWorkspaceEnv(people=3)
    try:
        e.reset(seed=2)
        walks = e.world.walks
        assert len(walks) == 3 and len({(w.lane, w.speed) for w in walks}) == 3
        # Long enough for every walk to bring its person in: one cluster per person.
        seen = 0
        for _ in range(40):
            obs, *_ = e.step(np.zeros(6, np.float32))
            sources = int(obs["obstacle_mask"].sum())
            seen = max(seen, sources)
        assert seen == 3 + 2  # three people and the mate's two links
    finally:
        e.close()
    with pytest.raises(ValueError, match="people"):
        SharedWorkspaceEnv(people=0)


def test_fixed_path_is_the_originals_every_episode() -> None:
    from mldenv.sim.people import ORIGINAL_WALK

    e = SharedWorkspaceEnv(fixed_path=True)
    try:
        for seed in (0, 1, 2):
            e.reset(seed=seed)
            assert e.walk == ORIGINAL_WALK
        assert ORIGINAL_WALK.speed == 0.9
    finally:
        e.close()


def _rollout_in_worker(seed: int) -> list:
    e = gym.make(ID)
    try:
        return rollout(e, seed, 50)
    finally:
        e.close()


def test_rollouts_are_identical_across_processes() -> None:
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(1) as pool:
        theirs = pool.apply(_rollout_in_worker, (13,))
    assert same(_rollout_in_worker(13), theirs)


def test_render_shows_the_person() -> None:
    e = SharedWorkspaceEnv(render_mode="rgb_array")
    try:
        e.reset(seed=0)
        person = e.world.people[0]
        person.place((0.0, -0.9), 0.0, present=False)
        without = e.render()
        person.place((0.0, -0.9), 0.0, present=True)
        with_person = e.render()
        changed = np.abs(with_person.astype(int) - without.astype(int)).sum(axis=2) > 30
        assert changed.sum() > 200, changed.sum()
    finally:
        e.close()
