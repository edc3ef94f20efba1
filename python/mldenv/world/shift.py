"""A segregation shift: two arms sort a heap of bolts and nuts into their boxes beside a
person, for a shift's duration.

:class:`ShiftWorld` is the cell of :class:`~mldenv.world.workspace.Workspace` without the
place task's items in hand (``held_items=False``), with a :class:`~mldenv.world.heap.Heap`
of items on the table, the simulated gripper, and the work each arm is given
(:class:`ShiftTask`): the item it goes for (its kind's, within its reach, not claimed by its
mate) and, holding one, the box that item belongs in. Each control period it takes one
velocity command per arm (from any controller: the scripted cell of
:mod:`mldenv.world.sorting`, a learned arm, a user), lets the shield judge them as in every
env, steps the cell, closes and opens the grippers where they can, brings the operator's
batches, and adds the period to each arm's :class:`ShiftMetrics`, every figure from the
simulation's truth (the heap's places, the bodies' contacts and gaps).

People: ``scenario="operator"`` (the default) sends an operator to the table once per
``visit_every`` seconds of shift, who tips ``batch`` new items onto the heap while there
(the ``operator`` family of :mod:`~mldenv.world.scenarios`); ``"none"`` leaves the cell
empty; any other family (or a mix) keeps people coming on its walks for the whole shift.

An arm can fail (:meth:`ShiftWorld.fail`): a protective stop that does not clear; it
holds still from then on, its item in its gripper. With the ``shared`` layout (both boxes
within reach of both arms) its mate then sorts both kinds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.backends import make_camera
from mldenv.sensing.pointcloud import PointCloudSensor
from mldenv.sim.cell import AGENTS
from mldenv.sim.items import KIND_NAMES
from mldenv.sim.people import Walk
from mldenv.world.heap import DROPPED, FALLING, TABLE, Heap
from mldenv.world.itemsight import TABLE_CAMERA, CameraSight, Sight, TrueSight
from mldenv.world.kinematic import KinematicDynamics, arm_model
from mldenv.world.observation import ArmState
from mldenv.world.physics import ITEM_CONTACT
from mldenv.world.shiftconfig import (
    BATCH_X,
    BATCH_Y,
    HOME,
    QUIET,
    SETTLE_STEPS,
    ShiftConfig,
    box_drop_point,
)
from mldenv.world.shifttask import ShiftMetrics, ShiftTask
from mldenv.world.workspace import Workspace

__all__ = [
    "HOME",
    "ShiftConfig",
    "ShiftMetrics",
    "ShiftTask",
    "ShiftWorld",
    "box_drop_point",
]

FloatArray = npt.NDArray[np.float64]


def _table_labeller() -> Callable[[FloatArray], npt.NDArray[np.int64]]:
    """The shipped table segmenter as a function of a cloud's (N, 3) world points."""
    # Imported here: torch is needed only by the PointNet source.
    from mldenv.sensing.segmenter import Segmenter, shipped_table_segmenter

    segmenter = Segmenter(shipped_table_segmenter(), self_filter=None)

    def labels(points: FloatArray) -> npt.NDArray[np.int64]:
        return segmenter.labels(points)

    return labels


class ShiftWorld:
    """The cell, the heap and the task of a shift (see the module docstring).

    Args:
        config: the shift's options.
        gui: open PyBullet's GUI.
        active: the arms at work (one arm alone: the other stands still at its start
            pose, its box out of its reach no matter).
    """

    def __init__(
        self, config: ShiftConfig, gui: bool = False, active: Sequence[str] = AGENTS
    ) -> None:
        unknown = sorted(set(active) - set(AGENTS))
        if unknown or not active:
            raise ValueError(f"active must name one or both of {AGENTS}, got {list(active)}")
        self.config = config
        self.active_names = tuple(a for a in AGENTS if a in active)
        pool = [k for k in KIND_NAMES for _ in range(config.capacity)]
        self.workspace = Workspace(config.workspace_config(), gui=gui, items=pool)
        w = self.workspace
        assert w.items is not None
        self.cell, self.sim = w.cell, w.sim
        kinematic = isinstance(w.dynamics, KinematicDynamics)
        field_ = (
            geometry.CellField([arm_model(self.sim, self.cell.robots[a]) for a in AGENTS])
            if kinematic
            else None
        )
        self.heap = Heap(self.sim, self.cell, w.items, w.config.dynamics, config.gripper, field_)
        self.task = ShiftTask(self, self.heap, self.cell, config.layout, self._sight())
        #: The arms whose next item the world chooses itself (arms that only move: a learned
        #: policy's, a user's); a controller that chooses them (the scripted cell, whose
        #: coordination decides which) takes its arms out.
        self.auto_claim = set(range(len(AGENTS)))
        #: Each arm's state after the last period (or the reset), as its env observes it.
        self.states: dict[str, ArmState] = {}
        self.period = w.config.control_period
        self.active: set[int] = set()
        self.failed: dict[int, float] = {}
        self.metrics = [ShiftMetrics() for _ in AGENTS]
        self.t = 0.0
        self.steps = 0
        self._rng = np.random.default_rng(0)
        self._walk_rng = np.random.default_rng(0)
        self._grip_rng = np.random.default_rng(0)
        self._visits: list[float] = []
        self._tips: list[tuple[float, FloatArray, np.random.Generator]] = []
        self._visit_rngs: list[np.random.Generator] = []
        self.events: list[tuple[float, str, str]] = []
        self.cleared_at: float | None = None
        self._tools_before = self._tool_frames()
        self._speeds = np.zeros(len(AGENTS))
        # The physics' snapshot every shift starts from (:meth:`reset`), taken at the first
        # shift's start, not here: controllers built beside the world read PyBullet too.
        self._built: int | None = None

    # -- a new shift -------------------------------------------------------------------------

    def reset(self, seed: int) -> None:
        """A new shift: the arms at their start poses, the heap dropped in piles, the
        people's first walks (the operator's visits drawn)."""
        if self._built is None and self.workspace.config.dynamics == "physics":
            # The physics' state at the first shift's start, taken once (its contact
            # caches too): every shift starts from it, so that a seed gives the same shift
            # however many came before. The first start is made twice: PyBullet keeps
            # what a snapshot does not (the pairs it has met), and the second start is
            # the one every later start repeats.
            self._built = self.sim.client.saveState()
            self._start(seed)
        self._start(seed)

    def _start(self, seed: int) -> None:
        # Separate streams: the walks, the heap and the gripper draw the same whatever the
        # controllers do (one grasp more or less changes no one's walk).
        walks, heap, grip, visits = np.random.SeedSequence(seed).spawn(4)
        rng = np.random.default_rng(heap)
        self._rng, self._walk_rng = rng, np.random.default_rng(walks)
        self._grip_rng = np.random.default_rng(grip)
        # One stream per operator visit (its walk, its batch): the same visits whatever the
        # arms did before.
        self._visit_rngs = [np.random.default_rng(s) for s in visits.spawn(self.config.visits)]
        w, cfg = self.workspace, self.config
        if self._built is not None:
            self.sim.client.restoreState(self._built)
        w.reset(self._walk_rng)
        self.heap.reset()
        self.task.reset()
        self.active = {AGENTS.index(a) for a in self.active_names}
        self.failed = {}
        self.metrics = [ShiftMetrics() for _ in AGENTS]
        self.t, self.steps, self.cleared_at = 0.0, 0, None
        self.events = []
        kinds = [KIND_NAMES[i % 2] for i in range(cfg.items)]
        if cfg.items % 2:
            kinds[-1] = KIND_NAMES[int(rng.integers(2))]
        piles = np.array_split(np.array(kinds)[rng.permutation(cfg.items)], cfg.piles)
        region = np.array(cfg.heap_region)
        for pile in piles:
            if len(pile):
                centre = rng.uniform(-region, region)
                self.heap.tip(rng, [str(k) for k in pile], centre, cfg.pile_spread, dropped=False)
        self.heap.settle(SETTLE_STEPS)
        self._visits = []
        if cfg.scenario == "operator":
            for k in range(cfg.visits):
                lo = k * cfg.visit_every
                hi = min((k + 1) * cfg.visit_every, cfg.duration - QUIET)
                self._visits.append(
                    float(rng.uniform(lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo)))
                )
            # The operator waits outside until the first visit.
            self._send_operator_later()
        self._tips = []
        self._tools_before = self._tool_frames()
        self._speeds = np.zeros(len(AGENTS))
        self.states = {a: w.state(a) for a in AGENTS}
        self.task.sight.update()
        self._claim()

    def _send_operator_later(self) -> None:
        """Parks the operator (slot 0) outside until their next visit: a walk that starts
        after the shift ends is no one in the cell."""
        w = self.workspace
        if w.walks:
            far = Walk(w.walks[0].lane, 1.0, 0.0, delay=self.config.duration + 3600.0)
            w.give_walk(0, far)

    def fail(self, agent: str) -> None:
        """``agent`` stops for good now (a protective stop that does not clear)."""
        if agent not in self.active_names:
            raise ValueError(
                f"the failing arm must be one at work, {self.active_names}, got {agent!r}"
            )
        arm = AGENTS.index(agent)
        self.active.discard(arm)
        self.failed[arm] = self.t
        if self.heap.held_by(arm) < 0:
            self.task.unclaim(arm)
        self.events.append((self.t, agent, "failed"))

    # -- one control period ------------------------------------------------------------------

    def step(self, actions: Mapping[str, npt.ArrayLike]) -> dict[str, dict[str, Any]]:
        """One control period: each active arm's action (in [-1, 1]^6; missing: still),
        the shield's judgement, the cell stepped, the grippers, the operator; returns each
        arm's info for the period."""
        w = self.workspace
        qdots = {}
        for a, agent in enumerate(AGENTS):
            action = actions.get(agent)
            if a in self.active and action is not None:
                qdots[agent] = w.velocities(agent, action)
            else:
                qdots[agent] = np.zeros(6)
        q_before = np.stack([w.joint_positions(a) for a in AGENTS])
        collisions = w.advance(qdots)
        self.t = w.t
        self.steps += 1
        if self.config.scenario not in ("operator", "none"):
            w.renew_walks(self._walk_rng)
        q_after = np.stack([w.joint_positions(a) for a in AGENTS])
        tools = self._tool_frames()
        moved = tools[:, :3, 3] - self._tools_before[:, :3, 3]
        self._speeds = np.linalg.norm(moved, axis=1) / self.period
        self._tools_before = tools
        knocks = self.heap.after_period(q_before, q_after, tools)
        self.task.sight.update()
        events: list[list[str]] = [
            self._gripper(a, tools[a]) if a in self.active else [] for a in range(len(AGENTS))
        ]
        for item in self.heap.landed:
            arm = int(self.heap.last_arm[item])
            right = int(self.heap.box[item]) == int(self.heap.target_box[item])
            if arm >= 0:
                events[arm].append("sorted" if right else "wrong_box")
        self.heap.landed.clear()
        self._operator()
        self._claim()
        infos = {}
        for a, agent in enumerate(AGENTS):
            c = collisions[agent]
            c[ITEM_CONTACT] = int(c.get(ITEM_CONTACT, 0)) + int(knocks[a])
            state = w.state(agent, {k: v for k, v in c.items() if k != ITEM_CONTACT})
            self.states[agent] = state
            self._add(a, c, state, events[a])
            infos[agent] = self._info(a, c, state, events[a])
        if self.cleared_at is None and self.heap.in_play().any() and not self._work_left():
            self.cleared_at = self.t
        return infos

    def _claim(self) -> None:
        """The next item of every arm at work whose items the world chooses and that has
        none (or whose item is gone)."""
        for a in sorted(self.auto_claim & self.active):
            self.task.claim(a)

    def _work_left(self) -> bool:
        """Whether an arm at work holds an item, or an item lies on the table that an arm
        at work sorts and reaches (the truth, whatever the arms see), or the operator still
        brings some this shift."""
        heap = self.heap
        if self._visits or self._tips or any(heap.held_by(a) >= 0 for a in self.active):
            return True
        if (heap.place == FALLING).any():
            return True
        on = np.flatnonzero(heap.place == TABLE)
        xy = heap.centres()[on, :2]
        for a in self.active:
            mine = np.array([heap.kinds[i] in self.task.kinds(a) for i in on], dtype=bool)
            if (mine & self.task.reachable(a, xy)).any():
                return True
        return False

    def _tool_frames(self) -> FloatArray:
        """(2, 4, 4) the arms' tool frames now."""
        poses = self.workspace.dynamics.link_poses()[0]
        link = self.cell.robots[AGENTS[0]].distance_links[-1]
        out: FloatArray = poses[:, link]
        return out

    def _sight(self) -> Sight:
        """What the arms know of the heap, by the obstacle source
        (:mod:`~mldenv.world.itemsight`)."""
        w = self.workspace
        if w.config.obstacle_source == "privileged":
            return TrueSight(self.heap)
        camera = make_camera(self.sim, TABLE_CAMERA, w.config.camera_backend)
        sensor = PointCloudSensor(
            camera, w.body_classes(), CameraSight.cloud_config(w.config.sensor_noise)
        )
        labeller = _table_labeller() if w.config.obstacle_source == "pointnet" else None

        def holding() -> FloatArray:
            held = [a for a in range(len(AGENTS)) if self.heap.held_by(a) >= 0]
            out: FloatArray = self._tools_before[held][:, :2, 3].reshape(-1, 2)
            return out

        return CameraSight(sensor, labeller, holding)

    def _gripper(self, arm: int, tool: FloatArray) -> list[str]:
        """Closes or opens arm ``arm``'s gripper where it can; the events."""
        heap, task, speed = self.heap, self.task, float(self._speeds[arm])
        held = heap.held_by(arm)
        if held >= 0:
            box = heap.try_release(arm, speed)
            if box < 0:
                return []
            task.released(arm)
            return ["released"]
        key = task.claims.get(arm, -1)
        if key < 0:
            return []
        # The gripper closes on the real item nearest the tool, whatever the arm saw.
        item = heap.nearest_free(tool[:3, 3])
        result = heap.try_grasp(arm, item, tool, speed, self._grip_rng) if item >= 0 else None
        if result == "missed":
            task.missed(arm)
            return ["missed"]
        if result == "grasped":
            task.grasped(arm, item)
            return ["grasped"]
        return []

    def _operator(self) -> None:
        """Sends the operator on their visits and tips each batch when they stand at the
        table."""
        w, cfg = self.workspace, self.config
        if self._visits and self.t >= self._visits[0]:
            self._visits.pop(0)
            rng = self._visit_rngs.pop(0)
            tools = {a: self._tools_before[i][:3, 3] for i, a in enumerate(AGENTS)}
            walk = w.scenarios.draw(rng, 0, lambda: tools)
            w.give_walk(0, walk)
            arrive = self.t + walk.delay + walk.length / walk.speed
            spot = np.array(walk.lane.end)
            centre = np.array([np.clip(spot[0], -BATCH_X, BATCH_X), np.sign(spot[1]) * BATCH_Y])
            self._tips.append((arrive + min(1.0, walk.pause / 2), centre, rng))
        while self._tips and self.t >= self._tips[0][0]:
            _, centre, rng = self._tips.pop(0)
            kinds = [KIND_NAMES[int(k)] for k in rng.integers(0, 2, cfg.batch)]
            # What finds no room on the table stays with the operator.
            q = np.stack([w.joint_positions(a) for a in AGENTS])
            self.heap.tip(rng, kinds, centre, cfg.pile_spread, partial=True, arms=q)
            self.events.append((self.t, "operator", "tipped"))
            self.cleared_at = None

    def _add(self, arm: int, c: Mapping[str, int], state: ArmState, events: Sequence[str]) -> None:
        m = self.metrics[arm]
        m.items_sorted += events.count("sorted")
        m.wrong_box += events.count("wrong_box")
        m.grasp_failures += events.count("missed")
        if "sorted" in events:
            m.sorted_at.append(self.t)
        m.arm_arm_contacts += int(c["arm_arm"] > 0)
        m.table_contacts += int(c["arm_table"] > 0)
        m.box_stand_contacts += int(c["arm_fixture"] > 0)
        m.item_knocks += int(c.get(ITEM_CONTACT, 0) > 0)
        truth = state.truth
        touched = int(c["arm_person"] > 0)
        m.person_contacts_moving += touched if truth.moving else 0
        m.person_contacts_resting += 0 if truth.moving else touched
        if truth.in_spheres:
            m.time_in_spheres += self.period
        gaps = truth.person_gaps
        if len(gaps):
            m.min_person_distance = min(m.min_person_distance, float(np.min(gaps)))
        scale, stop, intervened = state.shield
        if intervened:
            m.shield_time_lost += (1.0 - float(scale)) * self.period
        m.shield_stops += int(stop)

    def _info(
        self, arm: int, c: Mapping[str, int], state: ArmState, events: Sequence[str]
    ) -> dict[str, Any]:
        goal, is_box = self.task.goal(arm)
        return {
            "events": list(events),
            "goal": goal,
            "goal_is_box": is_box,
            "holding": self.heap.held_by(arm) >= 0,
            "collisions": dict(c),
            "distance_to_goal": float(np.linalg.norm(self._tools_before[arm][:3, 3] - goal)),
            "tool_speed": float(self._speeds[arm]),
            "true_person_gaps": state.truth.person_gaps,
            "true_in_spheres": state.truth.in_spheres,
            "shield_scale": state.shield[0],
            "shield_stop": state.shield[1],
            "shield_intervened": state.shield[2],
        }

    # -- the end of a shift ------------------------------------------------------------------

    @property
    def done(self) -> bool:
        """Whether the shift's time is up."""
        return self.t >= self.config.duration - 1e-9

    def finish(self) -> None:
        """The end of the shift: the physics lets what falls land (the arms still) before
        the heap is counted."""
        self.heap.settle(SETTLE_STEPS)
        for item in self.heap.landed:
            arm = int(self.heap.last_arm[item])
            if arm >= 0:
                right = int(self.heap.box[item]) == int(self.heap.target_box[item])
                m = self.metrics[arm]
                if right:
                    m.items_sorted += 1
                    m.sorted_at.append(self.t)
                else:
                    m.wrong_box += 1
        self.heap.landed.clear()

    def records(self) -> list[dict[str, Any]]:
        """One record per arm of the shift so far (the metrics of :class:`ShiftMetrics`,
        items per minute over the minutes worked: until the heap was cleared with no
        batch to come, else the whole shift), and the heap's places."""
        heap = self.heap
        places = heap.account()
        worked = (self.cleared_at if self.cleared_at is not None else self.t) / 60.0
        out = []
        for a, agent in enumerate(AGENTS):
            dropped = int(((heap.place == DROPPED) & (heap.last_arm == a)).sum())
            rec = self.metrics[a].record(worked, dropped)
            rec.update(
                agent=agent,
                active=a in self.active or a in self.failed,
                failed_at=self.failed.get(a),
                shift_seconds=round(self.t, 6),
                minutes_worked=round(worked, 6),
                cleared_at=self.cleared_at,
                left=places["table"],
                held=places["held"],
                in_boxes=places["box"],
                off_table=places["dropped"],
                falling=places["falling"],
                lost=places["lost"],
                items_in_play=int(heap.in_play().sum()),
            )
            out.append(rec)
        return out
