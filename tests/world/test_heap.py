"""The heap and its gripper in both dynamics: piles laid on the table, every item in one
place (checked against the items' poses, an oracle independent of the heap's own
bookkeeping), the gripper's tolerance, speed and misses, drops into a box or not, the
kinematic mode's item contacts against PyBullet's closest points, bad input named."""

from __future__ import annotations

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sim.cell import AGENTS, BOX_HEIGHT, BOX_INNER_HALF, TABLE_HALF, TABLE_TOP
from mldenv.sim.items import ITEM_KINDS, KIND_NAMES, ItemBodies, lying_orientation
from mldenv.world.heap import PLACES, TOOL_CLEARANCE, GripperConfig, Heap
from mldenv.world.kinematic import arm_model
from mldenv.world.shift import ShiftConfig, ShiftWorld


@pytest.fixture(scope="module", params=["kinematic", "physics"])
def world(request: pytest.FixtureRequest) -> ShiftWorld:
    w = ShiftWorld(ShiftConfig(scenario="none", world={"dynamics": request.param}))
    yield w
    w.workspace.close()


def _tool(point: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # pointing down
    pose[:3, 3] = point
    return pose


def _places_from_poses(heap: Heap) -> list[str]:
    """Where each item in play lies, from its centre alone."""
    out = []
    for i, c in enumerate(heap.centres()):
        if heap.place[i] == PLACES.index("pool"):
            out.append("pool")
        elif heap.holder[i] >= 0:
            out.append("held")
        elif any(
            (np.abs(c[:2] - np.array(heap.cell.box_xy(a))) <= BOX_INNER_HALF).all()
            and c[2] < BOX_HEIGHT
            for a in AGENTS
        ):
            out.append("box")
        elif (np.abs(c[:2]) <= TABLE_HALF).all() and c[2] > TABLE_TOP:
            out.append("table")
        else:
            out.append("dropped")
    return out


def test_a_new_heap_lies_in_its_piles_on_the_table(world: ShiftWorld) -> None:
    world.reset(3)
    heap = world.heap
    assert heap.account() == {
        "table": 12,
        "held": 0,
        "box": 0,
        "dropped": 0,
        "lost": 0,
        "falling": 0,
    }
    on = heap.in_play()
    centres = heap.centres()[on]
    kinds = [heap.kinds[i] for i in np.flatnonzero(on)]
    assert sorted(kinds) == sorted(["bolt"] * 6 + ["nut"] * 6)
    # Resting on the top, within the region both arms reach (piles' centres and spread).
    assert (np.abs(centres[:, 0]) <= 0.15 + 0.07 * 4.0).all()
    # On the top (in the physics mode a dropped item may rest on another).
    assert (centres[:, 2] > TABLE_TOP).all() and (centres[:, 2] < TABLE_TOP + 0.08).all()
    if world.workspace.config.dynamics == "kinematic":
        # No two items laid into each other.
        reach = np.array([ITEM_KINDS[k].reach for k in kinds])
        d = np.linalg.norm(centres[:, None, :2] - centres[None, :, :2], axis=-1)
        apart = d + np.eye(len(d)) * 9 >= reach[:, None] + reach[None, :]
        assert apart.all()
    assert _places_from_poses(heap) == [PLACES[p] for p in heap.place]


def test_the_gripper_closes_only_near_and_slow_and_misses_as_drawn(world: ShiftWorld) -> None:
    world.reset(4)
    heap = world.heap
    item = int(np.flatnonzero(heap.place == PLACES.index("table"))[0])
    grip = heap.grip_point(item)
    rng = np.random.default_rng(0)
    far = grip + np.array([0.0, 0.0, heap.gripper.tolerance * 1.5])
    assert heap.try_grasp(0, item, _tool(far), 0.0, rng) is None
    assert heap.try_grasp(0, item, _tool(grip), heap.gripper.speed * 1.5, rng) is None
    sure = GripperConfig(failure=0.999)
    sure_miss = Heap(heap.sim, heap.cell, heap.items, heap.dynamics, sure, heap.field)
    sure_miss.place[:] = heap.place
    sure_miss.position, sure_miss.orientation = heap.position.copy(), heap.orientation.copy()
    assert sure_miss.try_grasp(0, item, _tool(grip), 0.0, rng) == "missed"
    assert heap.try_grasp(0, item, _tool(grip + np.array([0.005, 0.0, 0.0])), 0.0, rng) == "grasped"
    assert heap.held_by(0) == item and heap.holder[item] == 0
    assert heap.try_grasp(0, item, _tool(grip), 0.0, rng) is None  # holds one already
    # The tool's frame closes over the item's top by the clearance.
    kind = ITEM_KINDS[heap.kinds[item]]
    top = heap.centres()[item][2] + kind.top - kind.centre_height
    assert grip[2] == pytest.approx(top + TOOL_CLEARANCE)


def test_an_item_falls_into_the_box_it_is_let_go_over(world: ShiftWorld) -> None:
    world.reset(5)
    heap = world.heap
    item = int(np.flatnonzero(heap.place == PLACES.index("table"))[0])
    rng = np.random.default_rng(1)
    # Held where the tool is: over the table a release does nothing.
    assert heap.try_grasp(1, item, _tool(heap.grip_point(item)), 0.0, rng) == "grasped"
    assert heap.try_release(1, 0.0) == -1
    # Moved over robot_2's box (the kinematic heap carries it with the tool).
    box_xy = np.array(heap.cell.box_xy("robot_2"))
    over = _tool(np.array([*box_xy, BOX_HEIGHT + 0.2]))
    if heap.dynamics == "kinematic":
        heap.after_period(np.zeros((2, 6)), np.zeros((2, 6)), np.stack([over, over]))
    else:
        heap.items.detach(item, heap.cell.robots["robot_2"].body)
        kind = heap.items.kinds[item]
        heap.items.place(item, [*box_xy, BOX_HEIGHT + 0.1], lying_orientation(kind, 0.3))
        heap.items.attach(item, heap.cell.robots["robot_2"].body, heap._tool_links[1])
        heap._read()
    assert heap.try_release(1, heap.gripper.release_speed * 2) == -1  # too fast
    assert heap.try_release(1, 0.0) == 1
    heap.settle(240)
    assert heap.place[item] == PLACES.index("box") and heap.box[item] == 1
    assert heap.landed[-1] == item
    assert _places_from_poses(heap)[item] == "box"


def test_a_kinematic_arm_sweeping_through_an_item_knocks_it_out_of_its_way() -> None:
    world = ShiftWorld(ShiftConfig(scenario="none", world={"dynamics": "kinematic"}))
    try:
        world.reset(6)
        heap, w = world.heap, world.workspace
        sim, cell = world.sim, world.cell
        item = int(np.flatnonzero(heap.place == PLACES.index("table"))[0])
        centre = heap.centres()[item]
        arm = cell.robots["robot_1"]
        from mldenv.world.task import reaching_pose

        # The tool's end driven straight through the item's centre.
        q_through = reaching_pose(
            sim, arm, centre + np.array([0.0, 0.0, 0.02]), (1.0, 0.0, 0.0, 0.0)
        )
        q_now = w.joint_positions("robot_1")
        before = np.stack([q_now, w.joint_positions("robot_2")])
        after = np.stack([q_through, w.joint_positions("robot_2")])
        contacts = heap.after_period(before, after, np.stack([np.eye(4), np.eye(4)]))
        assert contacts[0] == 1 and contacts[1] == 0
        assert heap.last_arm[item] == 0
        # Now clear of the arm where the arm ended (its exact capsules).
        field = geometry.CellField([arm_model(sim, cell.robots[a]) for a in AGENTS])
        spheres = heap._spheres[item]
        frame = geometry.pose_to_matrix(heap.position[item], heap.orientation[item])
        points = spheres[:, :3] @ frame[:3, :3].T + frame[:3, 3]
        d = field.distances(after, points)[:, 0] - spheres[:, 3]
        assert d.min() > 0.0
    finally:
        world.workspace.close()


def test_every_item_is_in_one_place_at_every_step_of_a_shift(world: ShiftWorld) -> None:
    from mldenv.world.sorting import SortingCell

    cell = SortingCell(world, "turns")
    world.reset(7)
    cell.reset()
    while world.t < 25.0:
        world.step(cell.actions())
        counts = world.heap.account()
        assert sum(counts.values()) == int(world.heap.in_play().sum())
        assert counts["lost"] == 0
        held = [world.heap.held_by(a) for a in range(2)]
        assert all(int((world.heap.holder == a).sum()) <= 1 for a in range(2))
        assert len({h for h in held if h >= 0}) == sum(h >= 0 for h in held)
    world.finish()
    seen = _places_from_poses(world.heap)
    assert seen == [PLACES[p] for p in world.heap.place]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"tolerance": 0.0}, "tolerance"),
        ({"speed": float("nan")}, "speed"),
        ({"failure": 1.0}, "failure"),
        ({"release_speed": -1.0}, "release_speed"),
    ],
)
def test_bad_gripper_options_are_named(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GripperConfig(**options)


def test_the_pool_refuses_more_than_it_holds_and_unknown_kinds(world: ShiftWorld) -> None:
    world.reset(8)
    with pytest.raises(ValueError, match="pool has"):
        world.heap.tip(np.random.default_rng(0), ["bolt"] * 500, (0.0, 0.0), 0.05)
    with pytest.raises(ValueError, match="item kinds"):
        ItemBodies(world.sim, ["washer"])
    assert KIND_NAMES == ("bolt", "nut")
