"""The cell's layout: where things stand, and that the arms start clear of each other."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sim.cell import Cell, CellLayout
from mldenv.sim.simulation import Simulation


@pytest.fixture
def cell() -> Iterator[Cell]:
    sim = Simulation()
    yield Cell(sim)
    sim.close()


def mate_distances(cell: Cell, agent: str) -> np.ndarray:
    """Per distance frame of `agent`, the distance to the mate's 100-point link samples."""
    arm, mate = cell.robots[agent], cell.mate(agent)
    links = mate.long_links()
    samples = geometry.sample_links(links[:, 0], links[:, 1], 100)
    base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
    feats = geometry.obstacle_features(
        arm.distance_frame_positions(), base, np.zeros((0, 3)), np.zeros(0, np.int64), samples
    )
    return feats.joint_min_distances


def test_arms_face_each_other_across_the_table(cell: Cell) -> None:
    r1, r2 = cell.robots["robot_1"], cell.robots["robot_2"]
    np.testing.assert_allclose(r1.base_position, [-1.0, 0.0, 0.75])
    np.testing.assert_allclose(r2.base_position, [1.0, 0.0, 0.75])
    # At the start pose each tool leans out of its base towards the table's centre.
    for arm in (r1, r2):
        tool = arm.distance_frame_positions()[3]
        assert abs(tool[0]) < abs(arm.base_position[0]) - 0.2
        assert tool[2] > 0.75 + 0.04


@pytest.mark.parametrize("agent", ["robot_1", "robot_2"])
def test_start_poses_keep_the_mate_outside_the_safety_spheres(cell: Cell, agent: str) -> None:
    # The reward's 0.40 m spheres around the 4 frames must be empty at reset: otherwise
    # every step pays the -5 penalty whatever the policy does.
    d = mate_distances(cell, agent)
    assert (d > 0.40).all(), d
    _, case = geometry.piecewise_reward_case(1.0, d)
    assert case is geometry.RewardCase.FREE


def test_nothing_interpenetrates_at_reset(cell: Cell) -> None:
    c = cell.sim.client
    c.stepSimulation()
    arms = [a.body for a in cell.robots.values()]
    others = [cell.table, *cell.boxes.values(), cell.floor]
    for a in arms:
        for b in [*arms, *others]:
            if a == b:
                continue
            touching = [p for p in c.getContactPoints(a, b) if p[8] <= 0.0]
            assert not touching, (a, b, touching[:1])


def test_goals_are_the_box_openings(cell: Cell) -> None:
    np.testing.assert_allclose(cell.goal("robot_1"), [-0.55, -0.75, 0.25])
    np.testing.assert_allclose(cell.goal("robot_2"), [1.05, 0.95, 0.25])
    # The grey box is nearer the table than the white one (the paper's setting).
    assert np.hypot(*cell.goal("robot_1")[:2]) < np.hypot(*cell.goal("robot_2")[:2])
    with pytest.raises(ValueError, match="agent must be one of"):
        cell.goal("robot_3")


def test_closer_bases_put_the_mate_inside_the_spheres() -> None:
    # The layout rule has teeth: a separation well below 2 m breaks it.
    sim = Simulation()
    try:
        tight = Cell(sim, CellLayout(base_separation=0.8))
        assert (mate_distances(tight, "robot_1") < 0.40).any()
    finally:
        sim.close()


def test_bad_layouts_are_rejected() -> None:
    with pytest.raises(ValueError, match="base_separation"):
        CellLayout(base_separation=0.5)
    with pytest.raises(ValueError, match="start_pose"):
        CellLayout(start_pose=(0.0, 1.0))
    with pytest.raises(ValueError, match="start_spread"):
        CellLayout(start_spread=2.0)


def item_offsets(cell: Cell) -> list[float]:
    c = cell.sim.client
    out = []
    for arm in cell.robots.values():
        assert arm.item_link is not None
        item = np.array(c.getLinkState(arm.body, arm.item_link, computeForwardKinematics=True)[4])
        out.append(float(np.linalg.norm(item - arm.distance_frame_positions()[3])))
    return out


def test_each_arm_holds_its_own_item_while_it_moves(cell: Cell) -> None:
    c = cell.sim.client
    masses = {
        agent: c.getDynamicsInfo(arm.body, arm.item_link)[0] for agent, arm in cell.robots.items()
    }
    # robot-1 holds the bolt (0.25 kg), robot-2 the nut (0.06 kg): distinct assets.
    assert masses == {"robot_1": pytest.approx(0.25), "robot_2": pytest.approx(0.06)}
    # PyBullet keeps link frames in single precision here: 1e-6 m is exact for this.
    assert max(item_offsets(cell)) < 1e-6
    for _ in range(240):
        for arm in cell.robots.values():
            arm.command_velocities([0.3, 0.2, -0.2, 0.1, 0.0, 0.5])
        cell.sim.step()
    assert max(item_offsets(cell)) < 1e-6


def test_seeded_resets_vary_repeat_and_stay_clear(cell: Cell) -> None:
    poses = []
    for seed in (0, 1, 0):
        cell.reset(np.random.default_rng(seed))
        poses.append(np.concatenate([a.joint_positions() for a in cell.robots.values()]))
        assert max(item_offsets(cell)) < 1e-6
        for agent in cell.robots:
            assert (mate_distances(cell, agent) > 0.40).all()
    np.testing.assert_array_equal(poses[0], poses[2])
    assert np.abs(poses[0] - poses[1]).max() > 0.01
    nominal = np.array(cell.layout.start_pose)
    for p in poses:
        assert np.abs(p[:6] - nominal).max() <= cell.layout.start_spread + 1e-12
