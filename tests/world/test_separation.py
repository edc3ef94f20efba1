"""Speed and separation monitoring: the kernel's capsules hold the UR10's solids, its
scales follow the protective separation distance worked by hand, bad input is named, and
in the cell no controller (scripted, random) touches a person while it moves, in both
dynamics and with the camera's remembered points."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv import geometry
from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.sim.cell import AGENTS
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import fixed_controller
from mldenv.world.kinematic import arm_model
from mldenv.world.separation import ISO_13855_SPEED, STOPPING_TIME, Shield, SsmConfig
from mldenv.world.workspace import Workspace


@pytest.fixture(scope="module")
def world() -> Workspace:
    w = Workspace(WorkspaceConfig(dynamics="kinematic"))
    w.reset(np.random.default_rng(0))
    return w


@pytest.fixture(scope="module")
def model(world: Workspace) -> geometry.ArmModel:
    return arm_model(world.sim, world.cell.robots["robot_1"])


def _monitor(model: geometry.ArmModel, stopping: float = 0.0) -> geometry.SeparationMonitor:
    return geometry.SeparationMonitor([model], 0.3, stopping, 0.05, 0.0, 0.01)


def _one(
    monitor: geometry.SeparationMonitor,
    q: np.ndarray,
    qdot: np.ndarray,
    person: np.ndarray,
    speeds: list[float],
) -> geometry.Verdicts:
    """The verdict on one command of the monitor's one arm, as scalars' (1, 1) arrays."""
    return monitor.verdicts(q[None, None], qdot[None, None], person, speeds, [len(person)])


def test_the_capsules_hold_every_vertex_of_the_arms_solids(
    world: Workspace, model: geometry.ArmModel
) -> None:
    monitor = _monitor(model)
    rng = np.random.default_rng(1)
    arm = world.cell.robots["robot_1"]
    for _ in range(5):
        q = rng.uniform(arm.lower, arm.upper)
        arm.reset(q)
        links = arm.link_poses()
        caps = monitor.capsules(0, q)
        assert len(caps) == len(model.parts)
        for (link, local, solid), cap in zip(model.parts, caps, strict=True):
            frame = (model.base if link < 0 else links[link]) @ local
            if solid.kind == "convex":
                corners = solid.vertices
            elif solid.kind == "box":
                corners = np.array(np.meshgrid(*[[-h, h] for h in solid.params])).reshape(3, -1).T
            else:
                continue
            world_pts = corners @ frame[:3, :3].T + frame[:3, 3]
            d = geometry.point_segment_distance(world_pts, cap[:3], cap[3:6])
            # 1e-6: the kernel makes its rotations exact from PyBullet's float32 frames.
            assert (d <= cap[6] - solid.margin + 1e-6).all(), (link, d.max(), cap[6])


def test_scale_follows_the_protective_distance(world: Workspace, model: geometry.ArmModel) -> None:
    monitor = _monitor(model)
    q = world.joint_positions("robot_1")
    qdot = np.full(6, 1.0)
    tool = world.distance_frames("robot_1")[3]
    far = np.array([[*tool, *tool, 0.0]]) + np.array([[3, 0, 0, 3, 0, 0, 0]])

    def verdict(offset: float, speed: float) -> geometry.Verdicts:
        at = tool + np.array([offset, 0.0, 0.0])
        person = np.array([[*at, *at, 0.0]])
        return _one(monitor, q, qdot, person, [speed])

    assert _one(monitor, q, qdot, far, [1.6]).scale[0, 0] == 1.0
    scales = [verdict(d, ISO_13855_SPEED).scale[0, 0] for d in (1.6, 1.2, 0.9, 0.7)]
    assert scales == sorted(scales, reverse=True) and scales[0] > scales[-1]
    # Inside v_h T_r + C + Z_r of the tool: a protective stop, whatever the command.
    near = verdict(0.4, ISO_13855_SPEED)
    assert near.stop[0, 0] and near.scale[0, 0] == 0.0
    assert near.protective[0, 0] == pytest.approx(1.6 * 0.3 + 0.06)
    # The same spot next to a person standing still leaves some motion.
    assert verdict(0.4, 0.0).scale[0, 0] > 0.0
    # Where it slows, S_p at the granted scale is the separation itself.
    v = verdict(0.9, ISO_13855_SPEED)
    assert 0 < v.scale[0, 0] < 1
    assert v.protective[0, 0] == pytest.approx(v.separation[0, 0], abs=1e-9)
    # A still command is never stopped: there is nothing to slow.
    person = np.array([[*tool, *tool, 0.0]])
    rest = _one(monitor, q, np.zeros(6), person, [1.6])
    assert rest.scale[0, 0] == 1.0 and not rest.stop[0, 0]


def test_a_motion_still_braking_takes_room(world: Workspace, model: geometry.ArmModel) -> None:
    monitor = _monitor(model, stopping=0.15)
    q = world.joint_positions("robot_1")
    tool = world.distance_frames("robot_1")[3] + np.array([1.6, 0.0, 0.0])
    person = np.array([[*tool, *tool, 0.0]])
    qdot = np.full((1, 1, 6), 0.5)
    at_rest = monitor.verdicts(q[None, None], qdot, person, [1.6], [1])
    braking = monitor.verdicts(q[None, None], qdot, person, [1.6], [1], current=2 * qdot)
    assert 0 < braking.scale[0, 0] < at_rest.scale[0, 0]
    # Zero current is rest.
    same = monitor.verdicts(q[None, None], qdot, person, [1.6], [1], current=0 * qdot)
    assert same.scale[0, 0] == at_rest.scale[0, 0]


def test_verdicts_of_a_batch_are_each_commands_own(
    world: Workspace, model: geometry.ArmModel
) -> None:
    models = [model, arm_model(world.sim, world.cell.robots["robot_2"])]
    monitor = geometry.SeparationMonitor(models, 0.3, 0.1, 0.05, 0.0, 0.01)
    assert len(monitor) == 2
    rng = np.random.default_rng(2)
    arm = world.cell.robots["robot_1"]
    # 4 commands of 2 arms: 8, enough for rayon's threads.
    q = rng.uniform(arm.lower, arm.upper, (4, 2, 6))
    qdot = rng.uniform(-2, 2, (4, 2, 6))
    people = rng.uniform([-1.5, -1.5, 0, -1.5, -1.5, 0, 0], [1.5, 1.5, 2, 1.5, 1.5, 2, 0.2], (7, 7))
    counts = np.array([3, 0, 2, 2])
    batch = monitor.verdicts(q, qdot, people, np.full(7, 1.6), counts)
    starts = np.concatenate([[0], np.cumsum(counts)])
    for i in range(4):
        rows = people[starts[i] : starts[i + 1]]
        for a in range(2):
            alone = geometry.SeparationMonitor([models[a]], 0.3, 0.1, 0.05, 0.0, 0.01)
            one = _one(alone, q[i, a], qdot[i, a], rows, [1.6] * len(rows))
            for got, want in zip(batch, one, strict=True):
                assert got[i, a] == want[0, 0]
    assert (batch.scale[1] == 1.0).all() and (batch.separation[1] == np.inf).all()
    assert batch.stop.any() and (batch.scale < 1).any(), "nothing to compare"


def test_bad_input_is_named(model: geometry.ArmModel) -> None:
    monitor = _monitor(model)
    q, v = np.zeros((1, 1, 6)), np.zeros((1, 1, 6))
    person = np.zeros((1, 7))
    with pytest.raises(ValueError, match="reaction_time"):
        geometry.SeparationMonitor([model], 0.0, 0.1, 0.05)
    with pytest.raises(ValueError, match="intrusion"):
        geometry.SeparationMonitor([model], 0.3, 0.1, -0.05)
    with pytest.raises(ValueError, match="at least one arm"):
        geometry.SeparationMonitor([], 0.3, 0.1, 0.05)
    with pytest.raises(ValueError, match=r"arms\[0\]"):
        geometry.SeparationMonitor([model._replace(parents=np.zeros(2, np.int64))], 0.3, 0.1, 0.05)
    with pytest.raises(ValueError, match=r"arm must lie in \[0, 1\)"):
        monitor.capsules(1, np.zeros(6))
    with pytest.raises(ValueError, match=r"q .*\(N, 1, 6\)"):
        monitor.verdicts(np.zeros((1, 1, 5)), v, person, [1.0], [1])
    with pytest.raises(ValueError, match="qdot"):
        monitor.verdicts(q, np.full((1, 1, 6), np.nan), person, [1.0], [1])
    with pytest.raises(ValueError, match="people"):
        monitor.verdicts(q, v, np.zeros((1, 6)), [1.0], [1])
    with pytest.raises(ValueError, match="speeds"):
        monitor.verdicts(q, v, person, [1.0, 2.0], [1])
    with pytest.raises(ValueError, match="speeds"):
        monitor.verdicts(q, v, person, [-1.0], [1])
    with pytest.raises(ValueError, match="counts"):
        monitor.verdicts(q, v, person, [1.0], [2])
    with pytest.raises(ValueError, match="radii"):
        monitor.verdicts(q, v, np.array([[0, 0, 0, 0, 0, 0, -1.0]]), [1.0], [1])
    with pytest.raises(ValueError, match="current"):
        monitor.verdicts(q, v, person, [1.0], [1], current=np.zeros((1, 1, 5)))
    # Counts that would wrap around i64 to the right sum: named, no panic.
    big = np.array([2**63 - 1, 2**63 - 1, 2], dtype=np.int64)
    with pytest.raises(ValueError, match="counts"):
        monitor.verdicts(np.zeros((3, 1, 6)), np.zeros((3, 1, 6)), np.zeros((0, 7)), [], big)
    with pytest.raises(ValueError, match=r"ssm\.checks must be at most the 3 physics steps"):
        Workspace(WorkspaceConfig(shield="ssm", ssm=SsmConfig(checks=4), physics_hz=10.0))
    with pytest.raises(ValueError, match=r"ssm\.reaction_time must be at least"):
        Workspace(WorkspaceConfig(shield="ssm", ssm=SsmConfig(reaction_time=0.01)))
    with pytest.raises(ValueError, match=r"speed_range goes up to 2\.0"):
        WorkspaceConfig(shield="ssm", speed_range=(0.3, 2.0))
    with pytest.raises(ValueError, match="shield"):
        WorkspaceConfig(shield="iso")
    with pytest.raises(ValueError, match=r"ssm\.person_speed"):
        SsmConfig(person_speed=-1.0)
    with pytest.raises(ValueError, match=r"ssm\.reaction_time"):
        SsmConfig(reaction_time=0.0)
    with pytest.raises(ValueError, match=r"ssm\.checks"):
        SsmConfig(checks=0)
    with pytest.raises(ValueError, match=r"ssm\.checks must be 1 with dynamics='kinematic'"):
        Workspace(WorkspaceConfig(dynamics="kinematic", shield="ssm", ssm=SsmConfig(checks=2)))
    with pytest.raises(ValueError, match="measured_speed"):
        WorkspaceConfig(
            shield="ssm", ssm=SsmConfig(measured_speed=True), obstacle_source="pointnet"
        )


def _moving_contacts(controller: str, episodes: int, **world: object) -> tuple[int, int, int]:
    """Moving-arm person contacts, interventions and successes of ``controller`` on both
    arms over seeded ``in_the_way`` episodes."""
    env = SharedWorkspaceParallelEnv(scenario="in_the_way", shield="ssm", **world)
    moving = slowed = success = 0
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=500 + i)
            control = {a: fixed_controller(controller, env.world, i) for a in AGENTS}
            while env.agents:
                obs, _, terms, _, infos = env.step({a: control[a](a, obs[a]) for a in env.agents})
                for a, info in infos.items():
                    moving += info["person_contacts_moving"]
                    slowed += info["shield_intervened"]
                    success += terms[a]
                    assert 0.0 <= info["shield_scale"] <= 1.0
                    # The period's mean scale over its checks; a stop at any of them.
                    assert not info["shield_stop"] or info["shield_scale"] < 1.0
    finally:
        env.close()
    return moving, slowed, success


@pytest.mark.parametrize(
    ("controller", "dynamics", "episodes"),
    [
        ("random", "kinematic", 12),
        ("scripted", "kinematic", 12),
        ("random", "physics", 3),
        ("scripted", "physics", 4),
    ],
)
def test_no_controller_touches_a_person_while_it_moves(
    controller: str, dynamics: str, episodes: int
) -> None:
    moving, slowed, _ = _moving_contacts(controller, episodes, dynamics=dynamics)
    assert moving == 0
    assert slowed > 0, "the person never came near enough to slow an arm"


def test_the_camera_shield_holds_with_what_it_saw() -> None:
    moving, slowed, _ = _moving_contacts("random", 2, obstacle_source="camera_labels")
    assert moving == 0 and slowed > 0


def test_unseen_points_grow_with_their_age_and_are_forgotten(model: geometry.ArmModel) -> None:
    shield = Shield(SsmConfig(memory=0.6), [model, model], 0.3, "kinematic", camera=True)
    a = np.array([[1.0, 0.0, 1.0]])
    rows, speeds = shield.points(0, 0.0, a)
    np.testing.assert_array_equal(rows, [[1, 0, 1, 1, 0, 1, 0]])
    rows, _ = shield.points(0, 0.3, np.zeros((0, 3)))
    np.testing.assert_allclose(rows, [[1, 0, 1, 1, 0, 1, 1.6 * 0.3]])
    rows, _ = shield.points(0, 0.6, np.zeros((0, 3)))
    np.testing.assert_allclose(rows[:, 6], [1.6 * 0.6])
    rows, speeds = shield.points(0, 0.9, np.zeros((0, 3)))
    assert len(rows) == 0 and len(speeds) == 0
    shield.points(0, 1.2, a)
    shield.reset(0)
    assert len(shield.points(0, 1.5, np.zeros((0, 3)))[0]) == 0
    # Seen again, a remembered place is dropped: the frame shows what is there now.
    shield.reset(0)
    shield.points(0, 0.0, np.array([[1.0, 0.0, 1.0], [2.0, 0.0, 1.0]]))
    rows, _ = shield.points(0, 0.3, np.zeros((0, 3)), lambda p: p[:, 0] < 1.5)
    np.testing.assert_allclose(rows, [[2, 0, 1, 2, 0, 1, 1.6 * 0.3]])
    assert Shield(SsmConfig(), [model], 0.3, "physics", camera=False).monitor.dof == 6
    assert STOPPING_TIME["kinematic"] == 0.0


def test_a_measured_standing_person_lets_the_arm_closer(world: Workspace) -> None:
    models = [arm_model(world.sim, world.cell.robots[a]) for a in AGENTS]
    pose = np.eye(4)
    tool = world.distance_frames("robot_1")[3]
    pose[:2, 3] = tool[:2] + np.array([0.0, 0.75])
    iso = Shield(SsmConfig(), models, 0.3, "kinematic", camera=False)
    measured = Shield(SsmConfig(measured_speed=True), models, 0.3, "kinematic", camera=False)
    q = np.array([[world.joint_positions(a) for a in AGENTS]])
    qdot = np.full((1, 2, 6), 0.5)
    for s in (iso, measured):
        s.bodies(0, [pose], 0.0)  # the frame before: the person stood here already
        s.apply(q, qdot, [s.bodies(0, [pose], 0.3)], [0])
    # The same standing person: 1.6 m/s assumed against 0 + the 0.3 m/s margin measured.
    assert measured.scale[0, 0] > iso.scale[0, 0]


def test_the_physics_arm_stops_within_the_stopping_time() -> None:
    """T_s of the physics mode is what the simulated UR10 does: from full speed on every
    joint, commanded to rest, it is still within STOPPING_TIME["physics"], and no joint
    travels farther than the linear brake the monitor assumes (v0 T_s / 2)."""
    w = Workspace(WorkspaceConfig(dynamics="physics", human=False))
    rng = np.random.default_rng(0)
    c, dt = w.sim.client, 1.0 / w.config.physics_hz
    slowest, longest = 0.0, 0.0
    ts = STOPPING_TIME["physics"]
    try:
        for trial in range(8):
            w.reset(rng)
            arm = w.cell.robots[AGENTS[trial % 2]]
            arm.command_velocities(rng.choice([-1.0, 1.0], 6) * arm.max_velocity)
            for _ in range(24):
                c.stepSimulation()
            v0 = arm.joint_velocities()
            assert np.abs(v0).max() > 1.0, "not at speed"
            q0 = arm.joint_positions()
            arm.command_velocities(np.zeros(6))
            steps, travel = 0, np.zeros(6)
            while np.abs(arm.joint_velocities()).max() >= 1e-3 and steps < 240:
                c.stepSimulation()
                steps += 1
                travel = np.maximum(travel, np.abs(arm.joint_positions() - q0))
            slowest = max(slowest, steps * dt)
            longest = max(longest, float((travel / (np.abs(v0) * ts / 2)).max()))
    finally:
        w.close()
    assert 0.0 < slowest <= ts
    assert 0.5 < longest <= 1.0, longest


def test_a_person_walking_into_an_arm_the_shield_stopped_is_a_resting_contact() -> None:
    """The physics shield stops an arm mid-period; a person who then walks into it (and
    pushes it) touches an arm at rest: the contact is classed by the command in force at
    the contact, not by the period's first one."""
    from mldenv.learning.config import TRAINING_JOINT_LIMITS

    env = SharedWorkspaceParallelEnv(
        dynamics="physics",
        scenario="in_the_way",
        shield="ssm",
        action_scale=0.5,
        joint_limits=TRAINING_JOINT_LIMITS,
    )
    moving = resting = 0
    try:
        # 10044-10046: the person's push outlasts the period it began in.
        for seed in [10044, 10045, 10046, *range(10088, 10096)]:
            obs, _ = env.reset(seed=seed)
            control = {a: fixed_controller("scripted", env.world, seed) for a in AGENTS}
            while env.agents:
                obs, _, _, _, infos = env.step({a: control[a](a, obs[a]) for a in env.agents})
                for info in infos.values():
                    moving += info["person_contacts_moving"]
                    resting += info["person_contacts_resting"] * info["shield_stop"]
    finally:
        env.close()
    assert moving == 0 and resting > 0


def test_bodies_placed_in_rust_are_the_capsules_placed_by_numpy(
    world: Workspace, model: geometry.ArmModel
) -> None:
    from mldenv.sim.people import CAPSULES

    monitor = _monitor(model, 0.1)
    rng = np.random.default_rng(4)
    arm = world.cell.robots["robot_1"]
    q = rng.uniform(arm.lower, arm.upper, (3, 1, 6))
    qdot = rng.uniform(-2, 2, (3, 1, 6))
    frames = np.tile(np.eye(4), (4, 1, 1))
    for f in frames:
        yaw = rng.uniform(-np.pi, np.pi)
        f[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        f[:2, 3] = rng.uniform(-1.5, 1.5, 2)
    speeds = rng.uniform(0.0, 1.6, 4)
    counts = np.array([2, 0, 2])
    got = monitor.verdicts(q, qdot, frames, speeds, counts, body=CAPSULES)

    def place(f: np.ndarray) -> np.ndarray:
        a = CAPSULES[:, :3] @ f[:3, :3].T + f[:3, 3]
        b = CAPSULES[:, 3:6] @ f[:3, :3].T + f[:3, 3]
        return np.column_stack([a, b, CAPSULES[:, 6]])

    placed = [place(f) for f in frames]
    rows = np.concatenate(placed)
    want = monitor.verdicts(q, qdot, rows, np.repeat(speeds, len(CAPSULES)), counts * 6)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-12)
    assert (got.scale < 1).any()
    with pytest.raises(ValueError, match="people"):
        monitor.verdicts(q, qdot, rows, speeds, counts, body=CAPSULES)
    with pytest.raises(ValueError, match="body"):
        monitor.verdicts(q, qdot, frames, speeds, counts, body=np.zeros((0, 7)))
