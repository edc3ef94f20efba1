"""The shift: the scripted cell sorts a heap into the right boxes without touching its
mate, the reach and the shared layout measured by PyBullet's own kinematics, the
operator's batches, one arm alone and one failing, the same seed the same shift, the
metrics from the truth, bad options named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mldenv.sim.cell import AGENTS, SHARED_ACCESS, TABLE_HALF, TABLE_TOP, CellLayout
from mldenv.sim.robot import UR10
from mldenv.sim.simulation import Simulation
from mldenv.world.heap import KIND_BOX, REACH
from mldenv.world.shift import ShiftConfig, ShiftWorld, box_drop_point
from mldenv.world.sorting import DOWN, SortingCell
from mldenv.world.task import reaching_pose


def run(
    world: ShiftWorld, cell: SortingCell, seed: int, fail: tuple[str, float] | None = None
) -> list[dict]:
    world.reset(seed)
    cell.reset()
    while not world.done:
        if fail is not None and world.t >= fail[1] and AGENTS.index(fail[0]) in world.active:
            world.fail(fail[0])
        world.step(cell.actions())
    world.finish()
    return world.records()


@pytest.fixture(scope="module")
def kinematic() -> ShiftWorld:
    w = ShiftWorld(ShiftConfig(duration=60.0, scenario="none", world={"dynamics": "kinematic"}))
    yield w
    w.workspace.close()


def _tool_at(sim: Simulation, arm: UR10, q: np.ndarray) -> np.ndarray:
    arm.reset(q)
    state = sim.client.getLinkState(arm.body, arm.distance_links[-1], computeForwardKinematics=True)
    return np.array(state[4])


@pytest.mark.parametrize("layout", [CellLayout(), SHARED_ACCESS])
def test_the_reach_the_task_assumes_is_the_arms(layout: CellLayout) -> None:
    """Every table point within REACH of an arm's base, and the boxes each layout gives an
    arm, are reached pointing down by the inverse kinematics to the millimetre (PyBullet's
    forward kinematics the judge)."""
    sim = Simulation()
    try:
        arms = {
            "robot_1": UR10(sim, (-1.0, 0.0, 0.75)),
            "robot_2": UR10(sim, (1.0, 0.0, 0.75), (0.0, 0.0, 1.0, 0.0)),
        }
        start = np.array((0.0, -2.0, 1.6, -1.2, -math.pi / 2, 0.0))
        rng = np.random.default_rng(0)
        for agent, arm in arms.items():
            base = arm.base_position[:2]
            checked = 0
            for xy in rng.uniform(-np.array(TABLE_HALF), TABLE_HALF, (60, 2)):
                if np.linalg.norm(xy - base) > REACH:
                    continue
                point = np.array([*xy, TABLE_TOP + 0.08])
                arm.reset(start)
                q = reaching_pose(sim, arm, point, DOWN)
                assert np.linalg.norm(_tool_at(sim, arm, q) - point) < 2e-3, (agent, xy)
                checked += 1
            assert checked >= 15
            own = [agent] if layout == CellLayout() else list(AGENTS)
            for box in own:
                xy = layout.grey_box_xy if box == "robot_1" else layout.white_box_xy
                point = box_drop_point(xy)
                arm.reset(start)
                q = reaching_pose(sim, arm, point, DOWN)
                assert np.linalg.norm(_tool_at(sim, arm, q) - point) < 2e-3, (agent, box)
    finally:
        sim.close()


def test_turns_sorts_the_whole_heap_into_the_right_boxes(kinematic: ShiftWorld) -> None:
    cell = SortingCell(kinematic, "turns")
    for seed in (101, 102):
        records = run(kinematic, cell, seed)
        heap = kinematic.heap
        assert sum(r["items_sorted"] for r in records) == 12
        assert all(r["wrong_box"] == 0 and r["arm_arm_contacts"] == 0 for r in records)
        assert records[0]["lost"] == 0 and records[0]["left"] == 0
        for i in np.flatnonzero(heap.in_play()):
            assert AGENTS[int(heap.box[i])] == KIND_BOX[heap.kinds[i]]
        assert records[0]["cleared_at"] is not None
        for r in records:
            assert r["items_per_minute"] == pytest.approx(
                r["items_sorted"] / (r["cleared_at"] / 60.0), rel=1e-6
            )
            assert len(r["sorted_at"]) == r["items_sorted"]


def test_the_same_seed_gives_the_same_shift(kinematic: ShiftWorld) -> None:
    cell = SortingCell(kinematic, "turns")
    assert run(kinematic, cell, 103) == run(kinematic, cell, 103)


def test_blind_arms_meet_where_turns_keep_them_apart(kinematic: ShiftWorld) -> None:
    blind = SortingCell(kinematic, "blind")
    contacts = sum(r["arm_arm_contacts"] for s in (104, 105) for r in run(kinematic, blind, s))
    assert contacts > 0
    turns = SortingCell(kinematic, "turns")
    assert sum(r["arm_arm_contacts"] for s in (104, 105) for r in run(kinematic, turns, s)) == 0


def test_one_arm_alone_sorts_its_kind_and_leaves_the_rest() -> None:
    w = ShiftWorld(
        ShiftConfig(duration=60.0, scenario="none", world={"dynamics": "kinematic"}),
        active=("robot_2",),
    )
    try:
        records = run(w, SortingCell(w, "turns"), 106)
        assert records[0]["items_sorted"] == 0 and not records[0]["active"]
        nuts = sum(k == "nut" for k, p in zip(w.heap.kinds, w.heap.in_play(), strict=True) if p)
        assert records[1]["items_sorted"] == nuts and records[1]["left"] == 12 - nuts
    finally:
        w.workspace.close()


def test_the_mates_failure_leaves_both_kinds_to_the_other_with_shared_boxes() -> None:
    w = ShiftWorld(
        ShiftConfig(
            duration=60.0, scenario="none", layout="shared", world={"dynamics": "kinematic"}
        )
    )
    try:
        cell = SortingCell(w, "turns")
        kinds = set()
        for seed in (107, 108, 109):
            records = run(w, cell, seed, fail=("robot_2", 8.0))
            assert records[1]["failed_at"] == pytest.approx(8.1, abs=0.31)
            assert all(r["wrong_box"] == 0 and r["arm_arm_contacts"] == 0 for r in records)
            landed = [i for i in np.flatnonzero(w.heap.box >= 0) if w.heap.last_arm[i] == 0]
            kinds |= {w.heap.kinds[i] for i in landed}
        assert kinds == {"bolt", "nut"}
    finally:
        w.workspace.close()


def test_the_operator_tips_batches_and_the_shield_keeps_them_untouched() -> None:
    cfg = ShiftConfig(duration=90.0, world={"dynamics": "kinematic", "shield": "ssm"})
    assert cfg.visits == 2 and cfg.capacity == 24
    w = ShiftWorld(cfg)
    try:
        cell = SortingCell(w, "turns")
        for seed in (110, 111):
            records = run(w, cell, seed)
            assert records[0]["items_in_play"] == 12 + 2 * cfg.batch
            assert [e for e in w.events if e[2] == "tipped"] and len(w.events) >= 2
            assert all(r["person_contacts_moving"] == 0 for r in records)
            assert records[0]["lost"] == 0
            # Every item in one place, by the truth.
            places = ("left", "held", "in_boxes", "off_table", "falling", "lost")
            assert sum(records[0][k] for k in places) == records[0]["items_in_play"]
            assert sum(r["dropped"] for r in records) <= records[0]["off_table"]
    finally:
        w.workspace.close()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"items": 0}, "items must be an integer"),
        ({"items": 2.5}, "items must be an integer"),
        ({"duration": 0.0}, "duration"),
        ({"duration": float("inf")}, "duration"),
        ({"items": 400}, "does not fit on the table"),
        ({"layout": "round"}, "layout must be one of"),
        ({"scenario": "dancing"}, "scenario must be among"),
        ({"world": {"held_items": True}}, "world must not set"),
        ({"world": {"dynamics": "warp"}}, "dynamics must be one of"),
        ({"heap_region": (0.9, 0.1)}, "heap_region"),
        ({"gripper": {"tolerance": -1.0}}, "tolerance"),
        ({"gripper": {"grip": 1.0}}, "gripper has no"),
        ({"items": True}, "items must be an integer"),
        ({"duration": True}, "duration"),
        ({"heap_region": (0.6, 0.4)}, "reaches"),
        ({"scenario": ("operator", "crossing")}, "takes no mix"),
        ({"world": {"wings": 2}}, "world has no"),
    ],
)
def test_bad_shift_options_are_named(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ShiftConfig(**options)


def test_a_shifts_options_come_back_from_their_dict() -> None:
    cfg = ShiftConfig(
        items=10,
        scenario=("crossing",),
        layout="shared",
        gripper={"tolerance": 0.03},
        world={"dynamics": "kinematic"},
    )
    assert ShiftConfig.from_dict(cfg.to_dict()) == cfg


def test_bad_arms_and_controllers_are_named(kinematic: ShiftWorld) -> None:
    with pytest.raises(ValueError, match="coordination must be one of"):
        SortingCell(kinematic, "chaos")
    for gain in (0.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="gain must be a finite number"):
            SortingCell(kinematic, "turns", gain=gain)
    with pytest.raises(ValueError, match="the failing arm must be one at work"):
        kinematic.fail("robot_3")
    with pytest.raises(ValueError, match="active must name"):
        ShiftWorld(ShiftConfig(scenario="none"), active=("robot_3",))
