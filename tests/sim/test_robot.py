"""The UR10 asset and its Python side against the published kinematics and limits."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv.sim.robot import DISTANCE_FRAMES, JOINT_NAMES, UR10
from mldenv.sim.simulation import ASSETS, Simulation

# Published UR10 values (Universal Robots' DH table and the common URDF's limits): the
# oracle the project's URDF is checked against, written out here independently of it.
DH_D = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
DH_A = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
MASSES = {
    "shoulder_link": 7.778,
    "upper_arm_link": 12.93,
    "forearm_link": 3.87,
    "wrist_1_link": 1.96,
    "wrist_2_link": 1.96,
    "wrist_3_link": 0.202,
}
EFFORT = (330.0, 330.0, 150.0, 54.0, 54.0, 54.0)
VELOCITY = (2.16, 2.16, 3.15, 3.2, 3.2, 3.2)
POSITION = (2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi)


def dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """The 6 DH frames of the UR10 at joint angles q, in the DH base frame."""
    t = np.eye(4)
    out = []
    for i in range(6):
        ct, st = np.cos(q[i]), np.sin(q[i])
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, DH_A[i] * ct],
                [st, ct * ca, -ct * sa, DH_A[i] * st],
                [0.0, sa, ca, DH_D[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        out.append(t)
    return out


# The URDF's base_link is the DH base turned half a turn about z (REP-103 axes).
BASE_LINK_FROM_DH = np.diag([-1.0, -1.0, 1.0])


@pytest.fixture
def sim() -> Iterator[Simulation]:
    s = Simulation()
    yield s
    s.close()


def test_asset_ships_inside_the_package() -> None:
    assert (ASSETS / "ur10" / "ur10.urdf").is_file()


def test_joint_limits_and_masses_are_the_published_ones(sim: Simulation) -> None:
    arm = UR10(sim)
    np.testing.assert_allclose(arm.max_effort, EFFORT)
    np.testing.assert_allclose(arm.max_velocity, VELOCITY)
    np.testing.assert_allclose(arm.upper, POSITION, rtol=1e-12)
    np.testing.assert_allclose(arm.lower, -np.array(POSITION), rtol=1e-12)
    c = sim.client
    names = [c.getJointInfo(arm.body, j)[1].decode() for j in arm.joints]
    assert tuple(names) == JOINT_NAMES
    for j in range(c.getNumJoints(arm.body)):
        link = c.getJointInfo(arm.body, j)[12].decode()
        if link in MASSES:
            assert c.getDynamicsInfo(arm.body, j)[0] == pytest.approx(MASSES[link])


@pytest.mark.parametrize("seed", range(5))
def test_tool_and_wrist_positions_follow_the_dh_model(sim: Simulation, seed: int) -> None:
    arm = UR10(sim)
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 6)
    arm.reset(q)
    frames = dh_frames(q)
    got = arm.distance_frame_positions()
    # tool0 is the DH flange frame; forearm_link and wrist_1_link sit on the elbow and
    # wrist-1 axes, whose DH origins they share up to the offsets along those axes.
    # PyBullet recovers link frames from centre-of-mass frames: sub-micrometre rounding.
    np.testing.assert_allclose(got[3], BASE_LINK_FROM_DH @ frames[5][:3, 3], atol=1e-6)
    for urdf, dh in ((1, 1), (2, 2)):
        axis = BASE_LINK_FROM_DH @ frames[dh - 1][:3, 2]
        offset = got[urdf] - BASE_LINK_FROM_DH @ frames[dh][:3, 3]
        np.testing.assert_allclose(np.cross(offset, axis), 0.0, atol=1e-6)
    np.testing.assert_allclose(arm.joint_positions(), q, atol=1e-12)


def test_long_links_span_shoulder_elbow_and_wrist(sim: Simulation) -> None:
    arm = UR10(sim)
    arm.reset([0.0, -np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    links = arm.long_links()
    assert links.shape == (2, 2, 3)
    np.testing.assert_allclose(links[0, 1], links[1, 0])
    # Pointing straight up: the forearm is vertical and 0.5723 long; the elbow sits 0.612
    # above the shoulder-lift joint and 0.1719 back along the joint axis (the elbow offset).
    (s0, s1), (f0, f1) = links
    np.testing.assert_allclose(f1 - f0, [0.0, 0.0, 0.5723], atol=1e-6)
    rise = s1 - s0
    assert rise[2] == pytest.approx(0.612, abs=1e-6)
    assert np.hypot(rise[0], rise[1]) == pytest.approx(0.1719, abs=1e-6)


def test_velocity_commands_are_followed_and_clipped(sim: Simulation) -> None:
    arm = UR10(sim)
    arm.reset([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    target = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 10.0])
    for _ in range(120):
        arm.command_velocities(target)
        sim.step()
    v = arm.joint_velocities()
    assert v[0] == pytest.approx(0.5, abs=1e-3)
    # 10 rad/s asked of wrist 3, whose limit is 3.2 rad/s.
    assert v[5] == pytest.approx(3.2, abs=1e-3)
    np.testing.assert_allclose(v[1:5], 0.0, atol=1e-2)


def test_bad_joint_angles_are_rejected(sim: Simulation) -> None:
    arm = UR10(sim)
    with pytest.raises(ValueError, match="6 finite joint angles"):
        arm.reset([0.0] * 5)
    with pytest.raises(ValueError, match="6 finite joint angles"):
        arm.reset([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="outside the joint limits"):
        arm.reset([0.0, 0.0, 4.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="6 finite joint velocities"):
        arm.command_velocities([0.0, np.inf, 0.0, 0.0, 0.0, 0.0])


def test_distance_frames_are_the_originals() -> None:
    assert DISTANCE_FRAMES == ("upper_arm_link", "forearm_link", "wrist_1_link", "tool0")


def test_simulations_are_independent_and_close_twice() -> None:
    a, b = Simulation(), Simulation()
    arm_a, arm_b = UR10(a), UR10(b)
    arm_a.reset([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert arm_b.joint_positions()[0] == 0.0
    a.close()
    a.close()
    with pytest.raises(RuntimeError, match="closed"):
        _ = a.client
    assert arm_b.joint_positions()[0] == 0.0
    b.close()


def test_scratch_files_go_with_the_simulation() -> None:
    import gc

    s = Simulation()
    UR10(s, held_item="cell/bolt.urdf")
    scratch = s._scratch
    assert any(scratch.iterdir())
    s.close()
    assert not scratch.exists()
    t = Simulation()
    UR10(t)
    scratch = t._scratch
    del t
    gc.collect()
    assert not scratch.exists()


def test_restricted_limits_are_enforced_and_checked() -> None:
    import math

    import numpy as np

    from mldenv.world.config import WorkspaceConfig
    from mldenv.world.workspace import Workspace

    limits = [(-2 * math.pi, 2 * math.pi)] * 6
    limits[1] = (-math.pi, 0.5)
    limits[2] = (-math.pi, math.pi)
    w = Workspace(WorkspaceConfig(human=False, joint_limits=limits))
    try:
        w.reset(np.random.default_rng(0))
        arm = w.cell.robots["robot_2"]
        assert arm.lower[1] == -math.pi and arm.upper[1] == 0.5
        for _ in range(8):
            w.advance(
                {"robot_1": np.zeros(6), "robot_2": w.velocities("robot_2", [0, -1, 0, 0, 0, 0])}
            )
        assert arm.joint_positions()[1] >= -math.pi - 1e-3
        with pytest.raises(ValueError, match="within the URDF"):
            arm.restrict_limits(np.full(6, -7.0), np.full(6, 7.0))
        with pytest.raises(ValueError, match="6 finite"):
            arm.restrict_limits(np.zeros(5), np.ones(5))
    finally:
        w.close()
    with pytest.raises(ValueError, match="6 \\(lower, upper\\) pairs"):
        WorkspaceConfig(joint_limits=[(0.0, 1.0)])
