"""The cell's distance field (what the segmenter reads): against PyBullet's own distances to
the UR10s' and the fixtures' collision shapes, on the camera's points of the cell, batched
as one by one, and bad input named."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv import geometry
from mldenv.perception.generation import SceneGenerator
from mldenv.sensing.labels import BOX, HUMAN, ROBOT, TABLE
from mldenv.sim.cell import AGENTS
from mldenv.world.cellfield import CHANNELS, FIXED_GROUPS, cell_field
from mldenv.world.config import WorkspaceConfig
from mldenv.world.kinematic import arm_model
from mldenv.world.workspace import Workspace

PROBE = 1e-3


@pytest.fixture(scope="module")
def world() -> Workspace:
    w = Workspace(WorkspaceConfig(human=False))
    yield w
    w.close()


@pytest.fixture(scope="module")
def field(world: Workspace) -> geometry.CellField:
    return cell_field(world.sim, world.cell)


def _probe(world: Workspace) -> int:
    c = world.sim.client
    return c.createMultiBody(0, c.createCollisionShape(c.GEOM_SPHERE, radius=PROBE))


def _pybullet_distance(world: Workspace, probe: int, body: int) -> tuple[float, int] | None:
    """The distance from the probe's centre to ``body``'s collision shapes, and the link
    nearest; None beyond a metre."""
    hits = world.sim.client.getClosestPoints(probe, body, 1.0)
    if not hits:
        return None
    nearest = min(hits, key=lambda h: h[8])
    return nearest[8] + PROBE, nearest[4]


def test_distances_match_pybullet_where_the_nearest_solid_is_a_capsule(
    world: Workspace, field: geometry.CellField
) -> None:
    c = world.sim.client
    probe = _probe(world)
    rng = np.random.default_rng(3)
    robots = [world.cell.robots[a] for a in AGENTS]
    # Capsule links (the base and the gripper are hulls: their holding capsule is larger).
    capsule_links = {
        link for link, _, solid in arm_model(world.sim, robots[0]).parts if solid.kind == "capsule"
    }
    exact = 0
    for _ in range(4):
        q = np.stack([rng.uniform(r.lower, r.upper) for r in robots])
        for r, qa in zip(robots, q, strict=True):
            r.reset(qa)
        # Probes around the arms: near their links' segments, in and out of the capsules.
        centres = np.vstack([np.vstack(r.long_links()) for r in robots])
        points = centres[rng.integers(len(centres), size=60)] + rng.normal(0, 0.12, (60, 3))
        d = field.distances(q, points)
        for p, row in zip(points, d, strict=True):
            c.resetBasePositionAndOrientation(probe, p, (0, 0, 0, 1))
            for a, r in enumerate(robots):
                found = _pybullet_distance(world, probe, r.body)
                if found is None:
                    # Farther than a metre: PyBullet reports nothing, the field a distance.
                    assert row[a] > 1.0 - 1.5e-3
                    continue
                true, nearest = found
                # The capsules hold the solids: never farther than the solids themselves
                # (1 mm: PyBullet's margin on hulls).
                assert row[a] <= true + 1.5e-3
                if nearest in capsule_links and true > 0:
                    assert row[a] == pytest.approx(true, abs=1e-4)
                    exact += 1
    assert exact > 100
    c.removeBody(probe)


def test_fixed_groups_match_pybullet_boxes_exactly_and_hold_the_stands(
    world: Workspace, field: geometry.CellField
) -> None:
    c = world.sim.client
    cell = world.cell
    groups = {"table": [cell.table], "box": list(cell.boxes.values()), "stand": cell.stands}
    assert CHANNELS == (*AGENTS, *FIXED_GROUPS) and field.channels == len(CHANNELS)
    probe = _probe(world)
    rng = np.random.default_rng(5)
    q = np.zeros((2, 6))
    for name, bodies in groups.items():
        channel = CHANNELS.index(name)
        for body in bodies:
            lo, hi = (np.array(v) for v in c.getAABB(body))
            points = rng.uniform(lo - 0.1, hi + 0.1, (40, 3))
            d = field.distances(q, points)[:, channel]
            for p, got in zip(points, d, strict=True):
                c.resetBasePositionAndOrientation(probe, p, (0, 0, 0, 1))
                true = min(
                    (found[0] for b in bodies if (found := _pybullet_distance(world, probe, b))),
                    default=np.inf,
                )
                if name == "stand":
                    # A stand's prism by its holding capsule: never farther.
                    assert got <= true + 1.5e-3
                elif true > 0:
                    # Boxes exactly (PyBullet's margin inside their extents, as the field's).
                    assert got == pytest.approx(true, abs=1e-4)
    c.removeBody(probe)


def test_camera_points_on_the_arms_lie_on_them_and_people_outside() -> None:
    gen = SceneGenerator()
    try:
        field = cell_field(gen.world.sim, gen.world.cell)
        human_min = np.inf
        for seed in range(6):
            points, labels, joints = gen.scene(np.random.default_rng(seed), close_fraction=1.0)
            d = field.distances(joints, points)
            # The Rust camera's truth is the collision geometry: arm points on an arm's
            # capsule or on a stand (inside its holding capsule), table and box points on
            # their boxes.
            robot = d[labels == ROBOT]
            on_arm = np.abs(robot[:, :2].min(axis=1)) < 1e-3
            assert np.all(on_arm | (robot[:, CHANNELS.index("stand")] < 1e-3))
            for cls, name in ((TABLE, "table"), (BOX, "box")):
                assert np.all(np.abs(d[labels == cls, CHANNELS.index(name)]) < 1e-3)
            if (labels == HUMAN).any():
                human_min = min(human_min, float(d[labels == HUMAN].min()))
        # Nobody stands inside an arm or a fixture.
        assert 0 < human_min < np.inf
    finally:
        gen.close()


def test_a_batch_equals_its_clouds_and_float32_reads_as_float64(
    field: geometry.CellField,
) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (3, 2, 6))
    points = rng.uniform(-2, 2, (3, 500, 3))
    batch = field.distances(q, points)
    assert batch.shape == (3, 500, 5) and batch.dtype == np.float64
    for b in range(3):
        np.testing.assert_array_equal(batch[b], field.distances(q[b], points[b]))
    np.testing.assert_allclose(
        field.distances(q[0].astype(np.float32), points[0].astype(np.float32)),
        field.distances(
            q[0].astype(np.float32).astype(np.float64),
            points[0].astype(np.float32).astype(np.float64),
        ),
    )
    assert (field.arms, field.groups, field.dof) == (2, 3, 6)


@pytest.mark.parametrize(
    ("q", "points", "match"),
    [
        (np.zeros((2, 5)), np.zeros((4, 3)), "q must have shape"),
        (np.zeros((2, 6)), np.zeros((4, 2)), "points must have shape"),
        (np.full((2, 6), np.nan), np.zeros((4, 3)), "q"),
        (np.zeros((2, 6)), np.full((4, 3), np.inf), "points"),
        (np.zeros((3, 2, 6)), np.zeros((2, 4, 3)), "q must have shape"),
        (np.zeros((0, 2, 6)), np.zeros((0, 4, 3)), "at least one cloud"),
        (np.zeros((2, 6)), np.array([["a", "b", "c"]]), "real numbers"),
    ],
)
def test_bad_input_is_named(
    field: geometry.CellField, q: np.ndarray, points: np.ndarray, match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        field.distances(q, points)


def test_no_arm_and_a_group_without_solids_are_refused(world: Workspace) -> None:
    with pytest.raises(ValueError, match="at least one arm"):
        geometry.CellField([])
    model = arm_model(world.sim, world.cell.robots["robot_1"])
    ball = geometry.Solid("ball", (0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="without gaps"):
        geometry.CellField([model], [(1, np.eye(4), ball)])
    with pytest.raises(ValueError, match=r"fixtures\[0\] group must be >= 0"):
        geometry.CellField([model], [(-1, np.eye(4), ball)])
    with pytest.raises(ValueError, match=r"fixtures\[0\]"):
        geometry.CellField([model], [(0, np.eye(3), ball)])
