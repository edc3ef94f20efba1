"""Scenarios: seeded (the same walks in another process), each family's distribution where
its docstring puts it (the body's gap to the arm's path measured with the capsules'
single-precision kernel, not the scenarios' own), no foot in a fixture (checked by dense
sampling, not the scenarios' analytic test), bad names named."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import mldenv  # noqa: F401 (registers the id)
from mldenv import geometry
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import BODY, DEFAULT_LANES, Walk
from mldenv.world import scenarios as sc
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace

DRAWS = 60


@pytest.fixture(scope="module")
def world() -> Workspace:
    w = Workspace(WorkspaceConfig(dynamics="kinematic"))
    yield w
    w.close()


def _draws(world: Workspace, name: str, seed: int = 0) -> list[tuple[Walk, dict[str, np.ndarray]]]:
    """``DRAWS`` walks of ``name``, each from a fresh reset's tools."""
    s = world.scenarios
    family = sc.Scenarios((name,), s.default, s.bases, s.goals, s.footprints)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(DRAWS):
        world.reset(rng)
        tools = {a: world.distance_frames(a)[3] for a in AGENTS}
        out.append((family.draw(rng, 0, lambda t=tools: t), tools))
    return out


def _gap_to_path(world: Workspace, xy, heading: float, agent: str, tool, share: float) -> float:
    """The body at ``xy`` facing ``heading`` against 60 points of the arm's path, through
    ``geometry.point_capsule_distance`` (parry3d, f32)."""
    goal = world.task.goal(agent)
    path = tool + (goal - tool) * np.linspace(1.0 - share, 1.0, 60)[:, None]
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    at = np.array([xy[0], xy[1], 0.0])
    return min(
        float(geometry.point_capsule_distance(path, rot @ a + at, rot @ b + at, r).min())
        for _, a, b, r in BODY
    )


def _nearest_agent_gap(world: Workspace, walk: Walk, tools, at, share: float) -> float:
    (x0, y0), (x1, y1) = walk.lane.start, walk.lane.end
    heading = math.atan2(y1 - y0, x1 - x0)
    return min(_gap_to_path(world, at, heading, a, tools[a], share) for a in AGENTS)


def test_in_the_way_stands_by_an_arms_path_about_when_it_arrives(world: Workspace) -> None:
    fits = 0
    for walk, tools in _draws(world, "in_the_way"):
        gap = _nearest_agent_gap(world, walk, tools, walk.lane.end, 0.6)
        fits += 0.2 - 1e-3 <= gap <= 0.6 + 1e-3
        assert 1.2 - 1e-9 <= walk.length <= 2.2 + 1e-9
        assert 4.0 <= walk.pause <= 9.0 and walk.speed <= sc.FASTEST + 1e-12
        arrival = walk.delay + walk.length / walk.speed
        # On time, unless it would take more than the fastest walk to get there.
        assert arrival <= 2.4 + 1e-9 or walk.speed == pytest.approx(sc.FASTEST)
    assert fits >= 0.9 * DRAWS, fits


def test_crossing_passes_an_arms_path_at_speed(world: Workspace) -> None:
    fits = 0
    for walk, tools in _draws(world, "crossing", seed=1):
        middle = np.add(walk.lane.start, walk.lane.end) / 2
        fits += 0.2 - 1e-3 <= _nearest_agent_gap(world, walk, tools, middle, 0.5) <= 0.6 + 1e-3
        assert walk.length == pytest.approx(2 * sc.CROSSING_HALF)
        assert 1.0 <= walk.speed <= 1.6 and 2.0 <= walk.pause <= 4.0
    assert fits >= 0.9 * DRAWS, fits


def test_lingering_stands_within_reach_most_of_the_episode(world: Workspace) -> None:
    bases = [world.cell.robots[a].base_position[:2] for a in AGENTS]
    for walk, _ in _draws(world, "lingering", seed=2):
        reach = min(math.dist(walk.lane.end, b) for b in bases)
        assert 0.6 - 1e-9 <= reach <= 1.3 + 1e-9
        assert 9.0 <= walk.pause <= 14.0 and 1.5 - 1e-9 <= walk.length <= 3.0 + 1e-9


def _footprint_gap(footprints: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(M,) each floor point's distance to the nearest footprint rectangle."""
    lo, hi = footprints[None, :, :2], footprints[None, :, 2:]
    out = np.maximum(np.maximum(lo - points[:, None], points[:, None] - hi), 0.0)
    return np.hypot(out[..., 0], out[..., 1]).min(axis=1)


def test_the_operator_walks_to_the_tables_long_side_and_stays_a_while(world: Workspace) -> None:
    for walk, _ in _draws(world, "operator", seed=5):
        x, y = walk.lane.end
        # By a long side (the top spans |y| <= 0.4), clear of it by the legs' reach.
        assert abs(x) <= 0.6 + 1e-9 and 0.62 - 1e-9 <= abs(y) <= 0.72 + 1e-9
        assert 2.0 - 1e-9 <= walk.length <= 3.5 + 1e-9
        assert 3.0 <= walk.pause <= 5.0 and walk.speed <= sc.FASTEST + 1e-12
        # Walks towards the table: the start is farther from it.
        assert abs(walk.lane.start[1]) > abs(y)


@pytest.mark.parametrize("name", ["in_the_way", "crossing", "lingering", "operator"])
def test_no_walk_puts_a_foot_in_a_fixture(world: Workspace, name: str) -> None:
    for walk, _ in _draws(world, name, seed=3):
        a, b = np.array(walk.lane.start), np.array(walk.lane.end)
        pts = a + (b - a) * np.linspace(0.0, 1.0, 1000)[:, None]
        assert _footprint_gap(world.scenarios.footprints, pts).min() > sc.FOOT_RADIUS


def test_the_lane_test_agrees_with_dense_sampling(world: Workspace) -> None:
    rng = np.random.default_rng(4)
    starts = rng.uniform(-2.5, 2.5, (600, 2))
    ends = np.where(rng.uniform(size=(600, 1)) < 0.2, starts, rng.uniform(-2.5, 2.5, (600, 2)))
    got = sc._free(world.scenarios.footprints, starts, ends)
    bound = sc.FOOT_RADIUS + sc.CLEARANCE
    checked = 0
    for s, e, ok in zip(starts, ends, got, strict=True):
        gap = _footprint_gap(
            world.scenarios.footprints, s + (e - s) * np.linspace(0, 1, 4000)[:, None]
        )
        if abs(gap.min() - bound) > 2e-3:
            assert ok == (gap.min() > bound), (s, e, gap.min())
            checked += 1
    assert checked > 500 and 0.05 < got.mean() < 0.95


def test_two_people_brings_the_second_person() -> None:
    cfg = WorkspaceConfig(dynamics="kinematic", scenario="two_people")
    assert cfg.people == 2
    w = Workspace(cfg)
    try:
        rng = np.random.default_rng(5)
        for _ in range(10):
            w.reset(rng)
            first, second = w.walks
            assert 4.0 <= first.pause <= 9.0  # in the way
            assert second.length == pytest.approx(2 * sc.CROSSING_HALF)  # crossing
    finally:
        w.close()


def test_a_mix_draws_from_each_of_its_scenarios() -> None:
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario=("default", "lingering")))
    try:
        rng = np.random.default_rng(6)
        kinds = set()
        for _ in range(30):
            w.reset(rng)
            (walk,) = w.walks
            kinds.add("default" if walk.lane in DEFAULT_LANES else "lingering")
            if walk.lane not in DEFAULT_LANES:
                assert walk.pause >= 9.0
        assert kinds == {"default", "lingering"}
    finally:
        w.close()


SCRIPT = textwrap.dedent(
    """
    import json, numpy as np
    from mldenv.world.config import WorkspaceConfig
    from mldenv.world.workspace import Workspace
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario="two_people"))
    rng = np.random.default_rng(7)
    out = []
    for _ in range(5):
        w.reset(rng)
        out.append([[*x.lane.start, *x.lane.end, x.speed, x.pause, x.delay] for x in w.walks])
    print(json.dumps(out))
    """
)


def test_the_same_seed_gives_the_same_people_in_another_process() -> None:
    here = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=120
    )
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario="two_people"))
    try:
        rng = np.random.default_rng(7)
        mine = []
        for _ in range(5):
            w.reset(rng)
            mine.append([[*x.lane.start, *x.lane.end, x.speed, x.pause, x.delay] for x in w.walks])
    finally:
        w.close()
    assert json.loads(here.stdout.strip().splitlines()[-1]) == mine


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"scenario": "stampede"}, "scenario must be among"),
        ({"scenario": ()}, "scenario must name at least one"),
        ({"scenario": ("default", "nope")}, r"\['nope'\]"),
        ({"scenario": "crossing", "fixed_path": True}, "fixed_path"),
        ({"scenario": None}, "scenario must be a name or a sequence of names"),
        ({"scenario": ("default", 3)}, "scenario must be a name or a sequence of names"),
    ],
)
def test_bad_scenarios_are_named(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        WorkspaceConfig(**options)
    with pytest.raises(ValueError, match=message):
        gym.make("mldenv/SharedWorkspace-v0", **options)


@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
def test_the_passing_mate_crosses_the_shared_zone_whatever_it_is_told(dynamics: str) -> None:
    w = Workspace(WorkspaceConfig(dynamics=dynamics, scenario="mate_passing"))
    try:
        paths = []
        for command in (np.zeros(6), np.ones(6)):
            w.reset(np.random.default_rng(8))
            home = w.distance_frames(sc.PASSER)[3].copy()
            tools = []
            for _ in range(40):
                w.advance({"robot_1": np.zeros(6), sc.PASSER: command})
                tools.append(w.distance_frames(sc.PASSER)[3].copy())
            tools = np.array(tools)
            assert np.linalg.norm(tools - sc.SHARED_POINT, axis=1).min() < 0.05
            assert np.linalg.norm(tools[-1] - home) < 0.05
            paths.append(tools)
        np.testing.assert_allclose(paths[0], paths[1], atol=1e-6)
    finally:
        w.close()


def test_a_mix_passes_the_mate_in_some_episodes() -> None:
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario=("default", "mate_passing")))
    try:
        rng = np.random.default_rng(9)
        passed = []
        for _ in range(12):
            w.reset(rng)
            start = w.distance_frames(sc.PASSER)[3].copy()
            moved = 0.0
            for _ in range(20):
                w.advance({})
                moved = max(moved, np.linalg.norm(w.distance_frames(sc.PASSER)[3] - start))
            passed.append(moved > 0.1)
        assert 0 < sum(passed) < len(passed)
    finally:
        w.close()
