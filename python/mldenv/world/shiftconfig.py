"""A shift's options (:class:`ShiftConfig`) and the places every part of a shift shares:
each arm's home, where a box takes its items.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv.sim.cell import AGENTS, BOX_HEIGHT, BOX_INNER_HALF, TABLE_HALF, TABLE_TOP
from mldenv.sim.items import ITEM_KINDS, KIND_NAMES
from mldenv.world.config import LAYOUTS, WorkspaceConfig
from mldenv.world.heap import REACH, SPACING, GripperConfig
from mldenv.world.scenarios import scenario_names

__all__ = [
    "ATTEMPTS",
    "BATCH_X",
    "BATCH_Y",
    "HOME",
    "NEAR_TABLE",
    "QUIET",
    "SETTLE_STEPS",
    "SKIP_SECONDS",
    "ShiftConfig",
    "box_drop_point",
]

FloatArray = npt.NDArray[np.float64]
#: Each arm's base axis stands this far from the table's centre, along x.
BASE_X = 1.0

#: Where each arm's tool waits when it has no work: over its own end of the table, high.
HOME = {AGENTS[0]: (-0.55, 0.0, 1.05), AGENTS[1]: (0.55, 0.0, 1.05)}
#: Attempts at an item before an arm leaves it for a while, and how long (s).
ATTEMPTS = 3
SKIP_SECONDS = 10.0
#: Physics steps the dropped heap settles for before a shift starts.
SETTLE_STEPS = 240
#: Where an operator's batch lands, from the spot they stand at: on the table's near half,
#: within the region both arms reach.
BATCH_X = 0.15
BATCH_Y = 0.2
#: The last seconds of a shift, in which no operator comes (their batch would not be
#: sorted).
QUIET = 15.0
#: A box whose inside comes closer than this (m) to the table's edge is dropped into from
#: over the table's height.
NEAR_TABLE = 0.15


def box_drop_point(xy: Sequence[float]) -> FloatArray:
    """(3,) where a tool lets go of an item over the box standing at ``xy``: over its
    centre, high enough that a hanging bolt clears the rim; just over the table's top
    where the box stands within :data:`NEAR_TABLE` of the table (lower, the wrist would
    touch the table's edge)."""
    gap = max(
        abs(xy[0]) - TABLE_HALF[0] - BOX_INNER_HALF[0],
        abs(xy[1]) - TABLE_HALF[1] - BOX_INNER_HALF[1],
    )
    height = TABLE_TOP + 0.12 if gap < NEAR_TABLE else BOX_HEIGHT + 0.17
    return np.array([xy[0], xy[1], height])


@dataclass(frozen=True)
class ShiftConfig:
    """A shift's options."""

    items: int = 12
    """Items in the heap at the start, both kinds (half each, the odd one drawn)."""
    piles: int = 3
    """Piles the heap is dropped in."""
    pile_spread: float = 0.07
    """Radius (m) of a pile."""
    heap_region: tuple[float, float] = (0.15, 0.22)
    """Half extents (x, y), m, about the table's centre where the piles' centres fall:
    within both arms' reach."""
    duration: float = 120.0
    """Seconds of shift."""
    scenario: str | Sequence[str] = "operator"
    """``"operator"``, ``"none"`` or scenario families (see the module docstring)."""
    batch: int = 6
    """Items an operator tips per visit."""
    visit_every: float = 60.0
    """Seconds of shift per operator visit (one in each such stretch, not in the last
    15 s of the shift)."""
    layout: str = "paper"
    """Where the boxes stand: ``"paper"`` or ``"shared"`` (:data:`~mldenv.world.config.LAYOUTS`)."""
    gripper: GripperConfig = field(default_factory=GripperConfig)
    world: Mapping[str, Any] = field(default_factory=dict)
    """The cell's other options, as :class:`~mldenv.world.config.WorkspaceConfig` names
    them (``dynamics``, ``obstacle_source``, ``shield``, ``ssm``, ...)."""

    def __post_init__(self) -> None:
        _integer("items", self.items, 1)
        _integer("piles", self.piles, 1)
        _integer("batch", self.batch, 1)
        for name in ("duration", "visit_every", "pile_spread"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise ValueError(
                    f"{name} must be a finite number of seconds or metres > 0, got {value!r}"
                )
        self._check_heap()
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {tuple(LAYOUTS)}, got {self.layout!r}")
        if isinstance(self.gripper, Mapping):
            names = {f.name for f in fields(GripperConfig)}
            unknown = sorted(set(self.gripper) - names)
            if unknown:
                raise ValueError(f"gripper has no {unknown}; its options: {sorted(names)}")
            object.__setattr__(self, "gripper", GripperConfig(**self.gripper))
        if not isinstance(self.gripper, GripperConfig):
            raise ValueError(f"gripper must be a GripperConfig, got {type(self.gripper).__name__}")
        owned = {"held_items", "layout", "human", "scenario", "people"}
        clash = sorted(owned & set(self.world))
        if clash:
            raise ValueError(f"world must not set {clash}: the shift sets them ({sorted(owned)})")
        known = {f.name for f in fields(WorkspaceConfig)}
        unknown = sorted(set(self.world) - known)
        if unknown:
            raise ValueError(f"world has no {unknown}; the cell's options: {sorted(known - owned)}")
        if self.scenario != "none":
            families = scenario_names(self.scenario)
            if "operator" in families and len(families) > 1:
                raise ValueError(
                    "scenario 'operator' is the shift's visitor: it takes no mix with others, "
                    f"got {self.scenario!r}"
                )
            object.__setattr__(self, "scenario", families[0] if len(families) == 1 else families)
        # The cell's options fail here, not at the first shift.
        self.workspace_config()

    def _check_heap(self) -> None:
        """The heap's region within both arms' reach, and its items within what that
        region holds laid apart."""
        region = tuple(self.heap_region)
        if len(region) != 2 or not all(
            isinstance(r, int | float) and 0 <= r <= h
            for r, h in zip(region, TABLE_HALF, strict=True)
        ):
            raise ValueError(
                f"heap_region must be (x, y) half extents within the table's {TABLE_HALF}, "
                f"got {self.heap_region!r}"
            )
        object.__setattr__(self, "heap_region", (float(region[0]), float(region[1])))
        # Every pile's centre (anywhere in the region) within both arms' reach.
        corner = np.array(region)
        far = float(np.hypot(BASE_X + corner[0], corner[1]))
        if far > REACH:
            raise ValueError(
                f"heap_region {self.heap_region!r} reaches {far:.2f} m from an arm's base: "
                f"both arms reach {REACH} m"
            )
        most = reachable_capacity()
        if self.items > most:
            raise ValueError(
                f"a heap of {self.items} items does not fit on the table within both arms' "
                f"reach ({most} at most, laid apart)"
            )

    @property
    def visits(self) -> int:
        """Operator visits in a shift: one per ``visit_every`` seconds of it, none starting
        in its last :data:`QUIET` seconds."""
        if self.scenario != "operator" or self.duration <= QUIET:
            return 0
        return math.ceil((self.duration - QUIET) / self.visit_every)

    @property
    def capacity(self) -> int:
        """Items of each kind the pool holds: enough for every batch of one kind."""
        return self.items + self.visits * self.batch

    def workspace_config(self) -> WorkspaceConfig:
        """The cell's options (the shift's layout, no items in hand)."""
        human = self.scenario != "none"
        scenario = self.scenario if human else "default"
        return WorkspaceConfig(
            held_items=False,
            layout=self.layout,
            human=human,
            scenario=scenario,
            **dict(self.world),
        )

    def to_dict(self) -> dict[str, Any]:
        """Every field, as :meth:`from_dict` takes it back (a JSON- or TOML-ready
        mapping)."""
        out: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        out["heap_region"] = list(self.heap_region)
        if not isinstance(self.scenario, str):
            out["scenario"] = list(self.scenario)
        out["gripper"] = {f.name: getattr(self.gripper, f.name) for f in fields(self.gripper)}
        out["world"] = dict(self.world)
        return out

    @classmethod
    def from_dict(cls, options: Mapping[str, Any]) -> ShiftConfig:
        """From a mapping of its fields (a TOML table); unknown keys are named."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise ValueError(f"shift options have no {unknown}; they are {sorted(names)}")
        return cls(**options)


def _integer(name: str, value: object, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")


@functools.cache
def reachable_capacity() -> int:
    """How many items (half bolts, half nuts) lie apart on the part of the table both arms
    reach, at most: that area over each item's share of it (its reach and half the
    spacing, as a disc), packed as discs pack at best (0.9)."""
    g = np.linspace(-1.0, 1.0, 201)
    x, y = np.meshgrid(g * TABLE_HALF[0], g * TABLE_HALF[1])
    both = (np.hypot(BASE_X + np.abs(x), y) <= REACH) & (np.abs(x) <= TABLE_HALF[0] - 0.05)
    both &= np.abs(y) <= TABLE_HALF[1] - 0.05
    area = both.mean() * 4 * TABLE_HALF[0] * TABLE_HALF[1]
    share = np.mean([math.pi * (ITEM_KINDS[k].reach + SPACING / 2) ** 2 for k in KIND_NAMES])
    return int(0.9 * area / share)
