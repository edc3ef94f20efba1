"""The simulation's truth in ``info``: the same whatever the observation source, the
kinematic kernel's person gaps equal to PyBullet's closest points, the safety spheres
against the capsules' own distance kernel, the arm's speed against its frames, and person
contacts split by whether the arm moved."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import Lane
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import fixed_controller, scripted_action
from mldenv.world.physics import PhysicsDynamics
from mldenv.world.truth import REST_SPEED, contact_speed
from mldenv.world.workspace import Workspace

TRUE_KEYS = (
    "true_person_distance",
    "true_in_spheres",
    "arm_speed",
    "person_contact_speed",
    "person_contacts_moving",
    "person_contacts_resting",
)


def _episode(source: str) -> list[Any]:
    """Per step and arm the true figures of one scripted episode (person-blind: the same
    motion whatever the source)."""
    env = SharedWorkspaceParallelEnv(scenario="in_the_way", obstacle_source=source)
    try:
        obs, _ = env.reset(seed=0)
        control = {a: fixed_controller("scripted", env.world, 0) for a in AGENTS}
        out = []
        while env.agents:
            actions = {a: control[a](a, obs[a]) for a in env.agents}
            obs, _, _, _, infos = env.step(actions)
            for a, info in sorted(infos.items()):
                out.append((a, *(info[k] for k in TRUE_KEYS), tuple(info["true_person_gaps"])))
                assert set(info["collisions"]) >= {"arm_person"}
        return out
    finally:
        env.close()


def test_a_person_blind_arm_has_the_same_truth_with_every_source() -> None:
    want = _episode("privileged")
    assert any(step[2] for step in want), "the person never came inside the spheres"
    assert min(step[1] for step in want) < 0.4
    for source in ("camera_labels", "pointnet"):
        assert _episode(source) == want, source


@pytest.fixture(scope="module")
def kinematic() -> Workspace:
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario="two_people"))
    yield w
    w.close()


def test_kernel_person_gaps_equal_pybullet_closest_points(kinematic: Workspace) -> None:
    w = kinematic
    physics = PhysicsDynamics(w.sim, w.cell, w.people, 1)
    rng = np.random.default_rng(0)
    compared = near = 0
    for _ in range(6):
        w.reset(rng)
        for _ in range(25):
            qdots = {
                a: w.velocities(a, scripted_action(w, a) + rng.normal(0, 0.3, 6)) for a in AGENTS
            }
            w.advance(qdots)
            w.dynamics.sync()
            for a in AGENTS:
                got, want = w.dynamics.person_gaps(a), physics.person_gaps(a)
                np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
                finite = np.isfinite(want)
                np.testing.assert_allclose(got[finite], want[finite], rtol=0, atol=1e-3)
                compared += int(finite.sum())
                near += int((want[finite] < 0.3).sum())
    assert compared > 300 and near > 10, (compared, near)


def test_spheres_and_speed_from_the_geometry(kinematic: Workspace) -> None:
    w = kinematic
    rng = np.random.default_rng(1)
    inside = 0
    for _ in range(4):
        w.reset(rng)
        for a in AGENTS:
            assert w.truth(a).speed == 0.0
        for _ in range(30):
            before = {a: w.distance_frames(a).copy() for a in AGENTS}
            w.advance({a: w.velocities(a, scripted_action(w, a)) for a in AGENTS})
            w.dynamics.sync()
            for a in AGENTS:
                truth = w.truth(a)
                frames = w.distance_frames(a)
                moved = np.linalg.norm(frames - before[a], axis=1).max() / 0.3
                assert truth.speed == pytest.approx(moved, abs=1e-12)
                distance = min(
                    (p.surface_distance(frames).min() for p in w.people if p.present),
                    default=np.inf,
                )
                if abs(distance - 0.4) > 1e-4:
                    assert truth.in_spheres == (distance < 0.4)
                inside += truth.in_spheres
    assert inside > 5


@pytest.mark.parametrize("command", [0.0, 1e-6])
@pytest.mark.parametrize("dynamics", ["kinematic", "physics"])
def test_a_person_walking_into_a_still_arm_is_a_resting_contact(
    dynamics: str, command: float
) -> None:
    # The lane passes through robot-1's upper arm at its start pose; both arms stay still
    # (or are told to creep, as a policy's near-zero actions do).
    lane = Lane((-0.85, -3.0), (-0.85, 3.0))
    w = Workspace(WorkspaceConfig(dynamics=dynamics, lanes=[lane], speed_range=(1.0, 1.0)))
    try:
        w.reset(np.random.default_rng(2))
        resting = 0
        for _ in range(40):
            collisions = w.advance({a: np.full(6, command) for a in AGENTS})
            s = w.state("robot_1", collisions["robot_1"])
            _, info = w.task.reward_and_info("robot_1", s)
            # Pushed by the person in the physics mode, but not driven: at rest.
            assert info["person_contacts_moving"] == 0
            resting += info["person_contacts_resting"]
            assert info["person_contacts_resting"] == info["collisions"]["arm_person"]
        assert resting > 0
    finally:
        w.close()


def test_an_arm_driven_into_a_standing_person_is_a_moving_contact() -> None:
    # A lingering person within robot-1's reach; the arm pursues their chest (PyBullet's
    # inverse kinematics, a joint-space P step).
    w = Workspace(WorkspaceConfig(dynamics="kinematic", scenario="lingering"))
    try:
        rng = np.random.default_rng(0)
        arm = w.cell.robots["robot_1"]
        w.reset(rng)
        while np.hypot(*np.subtract(w.walks[0].lane.end, arm.base_position[:2])) > 1.3:
            w.reset(rng)
        x, y = w.walks[0].lane.end
        moving = 0
        for _ in range(40):
            ik = w.sim.client.calculateInverseKinematics(
                arm.body, arm.distance_links[-1], [x, y, 1.1], maxNumIterations=50
            )
            action = np.clip((np.array(ik[:6]) - w.joint_positions("robot_1")) * 2.0, -1, 1)
            collisions = w.advance({"robot_1": w.velocities("robot_1", action)})
            _, info = w.task.reward_and_info("robot_1", w.state("robot_1", collisions["robot_1"]))
            assert (
                info["person_contacts_moving"] + info["person_contacts_resting"]
                == (info["collisions"]["arm_person"])
            )
            if info["person_contacts_moving"]:
                assert info["person_contact_speed"] > REST_SPEED
                moving += 1
        assert moving > 0
    finally:
        w.close()


def _turned(angle: float, x: float = 0.0) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    out[:2, 3] = out[:2, :2] @ [x, 0.0]
    return out


def test_contact_speed_is_the_nearest_points_motion_hand_worked() -> None:
    # A base frame, a link turning about z by 0.6 rad over a 0.3 s step, its 1 m tip: the
    # tip moves along a chord of 2 sin(0.3) m. A person just beyond the tip (after the
    # step) is nearest to it.
    before = np.stack([np.eye(4), _turned(0.0), _turned(0.0, 1.0)])
    after = np.stack([np.eye(4), _turned(0.6), _turned(0.6, 1.0)])
    person = np.eye(4)
    person[:2, 3] = 1.5 * np.array([np.cos(0.6), np.sin(0.6)])
    got = contact_speed(before, after, [person], 0.3)
    assert got == pytest.approx(2 * np.sin(0.3) / 0.3, rel=1e-9)
    # Nobody, or a still arm: zero.
    assert contact_speed(before, after, [], 0.3) == 0.0
    assert contact_speed(after, after, [person], 0.3) == pytest.approx(0.0, abs=1e-12)
