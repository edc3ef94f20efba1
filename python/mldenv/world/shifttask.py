"""The work of a shift's arms (:class:`ShiftTask`: which kinds each sorts, the item it goes
for, where it takes it) and what a shift measures of each (:class:`ShiftMetrics`, from the
simulation's truth).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from mldenv.sim.cell import AGENTS, SHARED_ACCESS, Cell
from mldenv.sim.items import KIND_NAMES
from mldenv.world.config import LAYOUTS
from mldenv.world.heap import KIND_BOX, REACH, Heap
from mldenv.world.itemsight import HELD_RADIUS, Sight
from mldenv.world.shiftconfig import ATTEMPTS, HOME, SKIP_SECONDS, box_drop_point

__all__ = ["Clock", "ShiftMetrics", "ShiftTask"]

FloatArray = npt.NDArray[np.float64]


class Clock(Protocol):
    """What the task reads of its shift: the arms at work and the time."""

    active: set[int]
    t: float


@dataclass
class ShiftMetrics:
    """One arm's shift, from the simulation's truth (the heap's places, the bodies'
    contacts and gaps). Contacts count the control periods in which the arm touched
    that kind of body."""

    items_sorted: int = 0
    """Items it let go of over their own box that landed there."""
    wrong_box: int = 0
    """Items it let go of that landed in the other box."""
    grasp_failures: int = 0
    arm_arm_contacts: int = 0
    person_contacts_moving: int = 0
    person_contacts_resting: int = 0
    table_contacts: int = 0
    box_stand_contacts: int = 0
    """Contacts with a box, a stand or the floor."""
    item_knocks: int = 0
    """Contacts with an item it was not holding."""
    shield_stops: int = 0
    shield_time_lost: float = 0.0
    time_in_spheres: float = 0.0
    min_person_distance: float = math.inf
    sorted_at: list[float] = field(default_factory=list)
    """When each sorted item landed, seconds into the shift."""

    def record(self, minutes_worked: float, dropped: int) -> dict[str, Any]:
        """The shift's record of this arm (``minutes_worked``: the time items per minute
        are counted over; ``dropped``: the items it last held or pushed that lie off the
        table and in no box, counted from the heap at the end)."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        out["dropped"] = dropped
        rate = self.items_sorted / minutes_worked if minutes_worked > 0 else 0.0
        out["items_per_minute"] = round(rate, 6)
        near = self.min_person_distance
        out["min_person_distance"] = None if math.isinf(near) else round(near, 6)
        out["time_in_spheres"] = round(self.time_in_spheres, 6)
        out["shield_time_lost"] = round(self.shield_time_lost, 6)
        out["sorted_at"] = [round(t, 3) for t in self.sorted_at]
        return out


class ShiftTask:
    """The work each arm is given: which kinds it sorts, the item it goes for (by its key
    in what the arms see of the heap, :mod:`~mldenv.world.itemsight`), where it takes it.

    Args:
        clock: the shift's arms at work and its time.
        heap: the shift's items (what an arm holds).
        cell: the cell (the arms' bases, the boxes).
        layout: the cell's layout's name (``"shared"``: each arm reaches both boxes).
        sight: what the arms know of the items on the table.
    """

    def __init__(self, clock: Clock, heap: Heap, cell: Cell, layout: str, sight: Sight) -> None:
        self.clock, self.heap, self.cell, self.sight = clock, heap, cell, sight
        self.claims: dict[int, int] = {}
        #: Per arm holding an item: the kind it believes it holds (its box's).
        self.belief: dict[int, str] = {}
        #: Per arm with a claim: its item's kind as seen when it claimed it.
        self.claimed_kinds: dict[int, str] = {}
        self.attempts: dict[int, int] = {}
        self.skip: dict[tuple[int, int], float] = {}
        self._bases = np.array([cell.robots[a].base_position[:2] for a in AGENTS])
        # Whether each arm reaches each box: the shared layout's boxes, both; the paper's,
        # its own.
        self.reaches_both_boxes = layout == "shared" or LAYOUTS[layout] == SHARED_ACCESS

    def reset(self) -> None:
        self.claims.clear()
        self.belief.clear()
        self.claimed_kinds.clear()
        self.attempts.clear()
        self.skip.clear()
        self.sight.reset()

    def kinds(self, arm: int) -> tuple[str, ...]:
        """The kinds arm ``arm`` sorts now: its own, and its mate's too when the mate is out
        (failed or not in the cell) and it reaches the mate's box."""
        own = KIND_NAMES[arm]
        mate = 1 - arm
        if mate not in self.clock.active and self.reaches_both_boxes:
            return KIND_NAMES
        return (own,)

    def reachable(self, arm: int, xy: FloatArray) -> npt.NDArray[np.bool_]:
        """(M,) whether arm ``arm``'s tool reaches each of the (M, 2) points on the table."""
        d = np.linalg.norm(np.asarray(xy).reshape(-1, 2) - self._bases[arm], axis=1)
        out: npt.NDArray[np.bool_] = d <= REACH
        return out

    def box_of(self, key: int) -> int:
        """The box (index into AGENTS) the item seen under ``key`` belongs in, by its kind
        as seen."""
        return AGENTS.index(KIND_BOX[self.sight.kind(key)])

    def box_held(self, arm: int) -> int:
        """The box (index into AGENTS) of the kind arm ``arm`` believes it holds (-1 while
        it holds nothing)."""
        kind = self.belief.get(arm)
        return -1 if kind is None else AGENTS.index(KIND_BOX[kind])

    def grip_point(self, key: int) -> FloatArray:
        """(3,) where the tool closes on the item seen under ``key``."""
        return self.sight.grip_point(key)

    def centre(self, key: int) -> FloatArray:
        """(3,) the grip centre of the item seen under ``key``."""
        return self.sight.centre(key)

    def candidates(self, arm: int) -> npt.NDArray[np.int64]:
        """The keys of the items arm ``arm`` may go for: seen on the table, of its kinds,
        in its reach, not claimed by its mate nor left by it lately; the nearest to its
        base first."""
        s, t = self.sight, self.clock.t
        kinds = self.kinds(arm)
        free = np.array([k in kinds for k in s.kinds], dtype=bool)
        mate_claim = self.claims.get(1 - arm, -1)
        free &= s.keys != mate_claim
        for (a, key), until in list(self.skip.items()):
            if until <= t:
                del self.skip[(a, key)]
            elif a == arm:
                free &= s.keys != key
        keys, centres = s.keys[free], s.centres[free, :2]
        keep = self.reachable(arm, centres)
        keys, centres = keys[keep], centres[keep]
        order = np.argsort(np.linalg.norm(centres - self._bases[arm], axis=1), kind="stable")
        out: npt.NDArray[np.int64] = keys[order]
        return out

    def claim(self, arm: int, allowed: Callable[[int], bool] | None = None) -> int:
        """The key of the item arm ``arm`` goes for: its claim while it holds that item or
        it is still seen on the table, else the first of its :meth:`candidates` that
        ``allowed`` lets it take (-1 if none)."""
        key = self.claims.get(arm, -1)
        if self.heap.held_by(arm) >= 0 or (key >= 0 and self.sight.index(key) >= 0):
            return key
        self.claims.pop(arm, None)
        for key in self.candidates(arm):
            if allowed is None or allowed(int(key)):
                self.claims[arm] = int(key)
                self.claimed_kinds[arm] = self.sight.kind(int(key))
                self.attempts[arm] = 0
                return int(key)
        return -1

    def grasped(self, arm: int, item: int) -> None:
        """Arm ``arm``'s gripper closed on heap item ``item`` going for its claim: it
        believes it holds the kind the sight tells there (its claim's, as seen when it
        claimed it, where the sight cannot tell), and the item is off the table."""
        key = self.claims.get(arm, -1)
        kind = self.sight.kind_held(item, key)
        self.belief[arm] = kind if kind is not None else self.claimed_kinds[arm]
        self.sight.forget(key)
        # The gripper closes on the real item nearest the tool: where that is not the one
        # claimed, the one it took is gone from the table too.
        taken = self.sight.nearest(self.heap.centres()[item], HELD_RADIUS)
        if taken >= 0:
            self.sight.forget(taken)

    def released(self, arm: int) -> None:
        """Arm ``arm`` let its item go: no claim, no belief."""
        self.unclaim(arm)
        self.belief.pop(arm, None)

    def unclaim(self, arm: int) -> None:
        """Arm ``arm`` goes for nothing now."""
        self.claims.pop(arm, None)
        self.claimed_kinds.pop(arm, None)

    def missed(self, arm: int) -> None:
        """Arm ``arm``'s gripper missed its claim: after :data:`ATTEMPTS` misses it leaves
        the item for :data:`SKIP_SECONDS`."""
        self.attempts[arm] = self.attempts.get(arm, 0) + 1
        if self.attempts[arm] >= ATTEMPTS:
            self.give_up(arm)

    def give_up(self, arm: int) -> None:
        """Arm ``arm`` leaves its claim for :data:`SKIP_SECONDS`."""
        key = self.claims.get(arm, -1)
        self.unclaim(arm)
        if key >= 0:
            self.skip[(arm, key)] = self.clock.t + SKIP_SECONDS

    def goal(self, arm: int) -> tuple[FloatArray, bool]:
        """(3,) the point arm ``arm``'s tool goes for now and whether it is a box: the
        drop point of the box of the kind it believes it holds, else its claim's grip
        point, else its :data:`HOME`."""
        if arm in self.belief:
            box = KIND_BOX[self.belief[arm]]
            return box_drop_point(self.cell.box_xy(box)), True
        key = self.claims.get(arm, -1)
        if key >= 0 and self.sight.index(key) >= 0:
            return self.sight.grip_point(key), False
        return np.array(HOME[AGENTS[arm]]), False
