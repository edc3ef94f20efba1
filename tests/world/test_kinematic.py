"""The kinematic mode against PyBullet, the simulation it stands in for: the same link
frames, the same contacts and distances on thousands of random configurations (near
contacts included), the exact integral of the commanded velocities, the people on their
walks, and a slow motion into the table stopped where the physics stops it (a fast one
folds the physics's arm)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import DEFAULT_LANES, Walk
from mldenv.world.config import WorkspaceConfig
from mldenv.world.kinematic import walk_tuple
from mldenv.world.workspace import Workspace

TABLE, FIXTURE, ARM, PERSON = range(4)


@pytest.fixture(scope="module")
def world() -> Iterator[Workspace]:
    w = Workspace(WorkspaceConfig(dynamics="kinematic"))
    w.reset(np.random.default_rng(0))
    yield w
    w.close()


def pose_both(world: Workspace, rng: np.random.Generator) -> None:
    """Random angles within the limits for both arms, in PyBullet and in the kernel."""
    for a, agent in enumerate(AGENTS):
        arm = world.cell.robots[agent]
        q = rng.uniform(arm.lower, arm.upper)
        arm.reset(q)
        world.dynamics.kernel.set_angles(0, a, q)


def stand(world: Workspace, xy: tuple[float, float], heading: float) -> None:
    """The person standing at ``xy`` facing ``heading``, in PyBullet and in the kernel (a
    walk that has just arrived there and pauses)."""
    t = float(world.dynamics.kernel.times()[0])
    back = (xy[0] - 1e-3 * np.cos(heading), xy[1] - 1e-3 * np.sin(heading))
    walk = (back, xy, 1.0, 1e9, 0.0, t - 1e-3)
    world.dynamics.kernel.set_walk(0, 0, walk)
    world.people[0].place(xy, heading)


def pybullet_gaps(world: Workspace, agent: str) -> list[float]:
    """The arm's distance to the table, the other fixtures, the other arm and the person
    by PyBullet's ``getClosestPoints`` (infinite beyond 5 cm); the base link only for the
    arm and the person, as it stands on its stand."""
    c = world.sim.client
    arm = world.cell.robots[agent]
    links = range(c.getNumJoints(arm.body))
    cell = world.cell
    fixtures = [cell.floor, *cell.stands, *cell.boxes.values()]
    out = []
    for bodies in ([cell.table], fixtures):
        best = np.inf
        for b in bodies:
            for link in links:
                for p in c.getClosestPoints(arm.body, b, 0.05, linkIndexA=link):
                    best = min(best, p[8])
        out.append(best)
    for other in (cell.mate(agent).body, world.people[0].body):
        out.append(min((p[8] for p in c.getClosestPoints(arm.body, other, 0.05)), default=np.inf))
    return out


def test_link_frames_are_pybullets(world: Workspace) -> None:
    rng = np.random.default_rng(1)
    c = world.sim.client
    worst_position, worst_rotation = 0.0, 0.0
    for _ in range(200):
        pose_both(world, rng)
        for a, agent in enumerate(AGENTS):
            body = world.cell.robots[agent].body
            frames = world.dynamics.kernel.link_poses(a)[0]
            states = c.getLinkStates(body, list(range(len(frames))), computeForwardKinematics=1)
            for frame, state in zip(frames, states, strict=True):
                want = geometry.pose_to_matrix(state[4], state[5])
                worst_position = max(worst_position, np.abs(frame[:3, 3] - want[:3, 3]).max())
                worst_rotation = max(worst_rotation, np.abs(frame[:3, :3] - want[:3, :3]).max())
    # PyBullet keeps its link frames in float32: about 1e-7 at a metre.
    assert worst_position < 1e-6 and worst_rotation < 1e-6


def boundary(world: Workspace, rng: np.random.Generator, kind: int, target: float) -> bool:
    """Moves robot-1 (in the kernel) to where its gap of ``kind`` is within 0.1 mm of
    ``target``, by bisection between a random pose and one that touches; False if the two
    poses found do not straddle it."""
    kernel = world.dynamics.kernel
    arm = world.cell.robots["robot_1"]
    lo = rng.uniform(arm.lower, arm.upper)
    hi = rng.uniform(arm.lower, arm.upper)

    def gap(s: float) -> float:
        kernel.set_angles(0, 0, lo + s * (hi - lo))
        return float(kernel.gaps()[0, 0, kind])

    if not (gap(0.0) > target > gap(1.0)) or not np.isfinite(gap(0.0)):
        return False
    a, b = 0.0, 1.0
    for _ in range(60):
        m = 0.5 * (a + b)
        if gap(m) > target:
            a = m
        else:
            b = m
        if abs(gap(m) - target) < 1e-4:
            break
    arm.reset(lo + m * (hi - lo))
    return abs(gap(m) - target) < 1e-4


def test_contacts_and_gaps_agree_with_pybullet(world: Workspace) -> None:
    rng = np.random.default_rng(2)
    kernel = world.dynamics.kernel
    cases = agreed = near = 0
    worst = [0.0] * 4
    while cases < 10_000:
        if cases % 3 == 0:
            # A near contact: a gap placed within 1 mm either side of touching.
            kind = int(rng.choice([TABLE, FIXTURE]))
            if not boundary(world, rng, kind, rng.uniform(-1e-3, 1e-3)):
                continue
            near += 1
        else:
            pose_both(world, rng)
        if cases % 5 == 0:
            stand(world, tuple(rng.uniform([-1.8, -1.2], [-0.2, 1.2])), rng.uniform(0, 2 * np.pi))
        else:
            world.people[0].place((0.0, 0.0), 0.0, present=False)
            kernel.set_walk(0, 0, None)
        ours = kernel.gaps()[0]
        for a, agent in enumerate(AGENTS if cases % 3 else AGENTS[:1]):
            theirs = pybullet_gaps(world, agent)
            for k in range(4):
                g, want = float(ours[a, k]), theirs[k]
                if not (np.isfinite(want) or g < 0.05):
                    continue
                # Touching: the same verdict. Apart: the same distance (PyBullet reports
                # distances out to 5 cm; overlaps differ in depth, not in sign).
                assert (g <= 0) == (want <= 0), (agent, k, g, want)
                if g > 0 and np.isfinite(want):
                    worst[k] = max(worst[k], abs(g - want))
                agreed += 1
        cases += 1
    assert near >= 3000 and agreed > 10_000
    # Both in f64 but for PyBullet's float32 poses: the fixtures' gaps agree to about
    # 1e-11 m, the moving bodies' to tens of micrometres.
    assert max(worst) < 1e-4, worst


def test_free_motion_is_the_exact_integral_and_people_walk_as_in_python(
    world: Workspace,
) -> None:
    kernel = world.dynamics.kernel
    rng = np.random.default_rng(3)
    arm = world.cell.robots["robot_1"]
    # Up and away from everything: the upper arm pointing up, the elbow straight.
    q0 = np.array([0.3, -1.57, 0.0, -1.57, 0.0, 0.0])
    for _ in range(20):
        v = rng.uniform(-0.4, 0.4, 6)
        kernel.set_angles(0, 0, q0)
        kernel.set_angles(0, 1, world.cell.robots["robot_2"].joint_positions())
        contacts, when, kind = kernel.advance(np.stack([v, np.zeros(6)])[None], 0.3, 72)
        assert (contacts == 0).all() and np.isnan(when).all() and (kind == -1).all()
        want = np.clip(q0 + v * 0.3, arm.lower, arm.upper)
        np.testing.assert_array_equal(kernel.angles()[0, 0], want)
    # The walk of the Python side, term for term.
    for i in range(50):
        lane = DEFAULT_LANES[i % 3]
        walk = Walk(lane, rng.uniform(0.3, 1.5), rng.uniform(1, 3), rng.uniform(0, 3))
        begins = rng.uniform(0, 10)
        kernel.set_walk(0, 0, walk_tuple(walk, begins))
        t = begins + rng.uniform(0, walk.duration)
        kernel.set_time(0, t)
        (x, y), heading, present = walk.position(t - begins)
        poses, here = kernel.people_poses()
        assert bool(here[0, 0]) == present
        if present:
            np.testing.assert_allclose(poses[0, 0, :2, 3], (x, y), atol=1e-12)
            np.testing.assert_allclose(
                poses[0, 0, :2, 0], (np.cos(heading), np.sin(heading)), atol=1e-12
            )
    kernel.set_walk(0, 0, None)


def _driven_into_the_table(speed: float) -> dict[str, np.ndarray]:
    """Robot-1 above the table's near edge, its shoulder lift driving the tool down at
    ``speed`` rad/s for 12 periods: its angles at the end, per mode (the table touched)."""
    start = np.array([0.0, -1.2, 1.2, -1.6, -1.57, 0.0])
    lift = np.zeros(6)
    lift[1] = speed
    stopped = {}
    for dynamics in ("physics", "kinematic"):
        w = Workspace(WorkspaceConfig(dynamics=dynamics, human=False))
        try:
            w.reset(np.random.default_rng(0))
            w.dynamics.sync()
            w.cell.robots["robot_1"].reset(start)
            w.dynamics.arms_reset()
            touched = 0
            for _ in range(12):
                c = w.advance({"robot_1": lift, "robot_2": np.zeros(6)})
                touched += c["robot_1"]["arm_table"]
            assert touched > 0, dynamics
            stopped[dynamics] = w.joint_positions("robot_1") - start
        finally:
            w.close()
    return stopped


def test_a_motion_into_the_table_stops_where_the_physics_stops_it() -> None:
    stopped = _driven_into_the_table(0.3)
    assert abs(stopped["physics"][1] - stopped["kinematic"][1]) < 0.05, stopped


def test_driven_fast_into_the_table_the_physics_folds_the_arm_the_kinematic_stops_it() -> None:
    # At the training's top shoulder speed (half the UR10's 2.09 rad/s) PyBullet's elbow
    # motor yields to the contact: the forearm folds over a radian while the shoulder
    # presses on, where a real controller's protective stop (the kinematic mode's) holds
    # the whole arm at the first touch. docs/environments.md says what this costs transfer.
    stopped = _driven_into_the_table(1.0472)
    assert stopped["physics"][2] < -1.0 and stopped["physics"][1] > 1.0, stopped
    slow = _driven_into_the_table(0.3)
    np.testing.assert_allclose(stopped["kinematic"], slow["kinematic"], atol=0.05)
    assert abs(stopped["kinematic"][2]) < 1e-9, stopped
