"""The collaborative cell of the paper: two UR10s on stands facing each other across a
shared table, and the two goal boxes.

Layout (world frame, metres, z up, floor at 0): the table's centre is the origin; robot-1
stands at ``x = -base_separation / 2`` facing +x, robot-2 at ``+base_separation / 2``
facing -x. The default separation is 2.0 m: in a prototype with bases 1.6 m apart an idle
mate reached into robot-1's 0.40 m safety spheres at reset, so every step paid the
reward's penalty (here, at the start pose, the mate's long links stay 1.36 m away). The grey box
(robot-1's goal) stands on the floor by the table on robot-1's side; the white box
(robot-2's) farther out on robot-2's side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv.sim.robot import UR10
from mldenv.sim.simulation import Simulation

__all__ = [
    "AGENTS",
    "BOX_HEIGHT",
    "BOX_INNER_HALF",
    "SHARED_ACCESS",
    "TABLE_HALF",
    "TABLE_TOP",
    "Cell",
    "CellLayout",
]

#: The two arms, by the names every env, log and model directory uses.
AGENTS = ("robot_1", "robot_2")

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CellLayout:
    """Where everything in the cell stands."""

    base_separation: float = 2.0
    """Distance between the two arms' base axes."""
    stand_height: float = 0.75
    """Height of the stands, so of the arms' bases."""
    grey_box_xy: tuple[float, float] = (-0.55, -0.75)
    """Floor position of robot-1's goal box (near the table)."""
    white_box_xy: tuple[float, float] = (1.05, 0.95)
    """Floor position of robot-2's goal box (farther from the table)."""
    start_pose: tuple[float, ...] = (0.0, -2.0, 1.6, -1.2, -math.pi / 2, 0.0)
    """Nominal joint angles at reset: tool above the near edge of the table, clear of the
    mate's safety spheres."""
    start_spread: float = 0.25
    """Half-width (rad) of the uniform draw around ``start_pose`` of each of the first four
    joints at a seeded reset."""

    def __post_init__(self) -> None:
        if not self.base_separation > 0.6:
            raise ValueError(
                f"base_separation must exceed the stands' 0.6 m, got {self.base_separation}"
            )
        if not self.stand_height > 0:
            raise ValueError(f"stand_height must be > 0, got {self.stand_height}")
        if len(self.start_pose) != 6:
            raise ValueError(f"start_pose must hold 6 joint angles, got {len(self.start_pose)}")
        if not 0 <= self.start_spread <= 1.0:
            raise ValueError(f"start_spread must be in [0, 1] rad, got {self.start_spread}")


#: The layout where both boxes stand within reach of both arms (the paper's "shared access
#: to each"): by the table's long sides, half way between the arms (the grey one, robot-1's,
#: on the side the people come from). Measured: each arm's tool reaches 0.35 m over either
#: box's centre, pointing down, within a millimetre by PyBullet's inverse kinematics
#: (``tests/world/test_shift.py``).
SHARED_ACCESS = CellLayout(grey_box_xy=(0.0, -0.62), white_box_xy=(0.0, 0.62))

#: Height of the goal boxes' walls (assets/cell/box_*.urdf).
BOX_HEIGHT = 0.25
#: Half the inside of a box (x, y): 0.4 x 0.3 m outside, walls 1 cm thick.
BOX_INNER_HALF = (0.19, 0.14)
#: The table's top: its height and half its extent (x, y) about the origin (cell/table.urdf).
TABLE_TOP = 0.75
TABLE_HALF = (0.6, 0.4)
#: Half the side of the floor slab, metres.
FLOOR_HALF_WIDTH = 25.0


class Cell:
    """The static cell and its two arms, loaded into one :class:`Simulation`.

    Args:
        sim: the simulation to load into.
        layout: where everything stands (None: :class:`CellLayout`'s defaults).
        held_items: each arm holds its item from the start (robot-1 a bolt, robot-2 a
            nut), as the paper's place task has it; False for a shift, where the arms
            pick their items (:mod:`mldenv.sim.items`).
    """

    def __init__(
        self, sim: Simulation, layout: CellLayout | None = None, held_items: bool = True
    ) -> None:
        self.sim = sim
        self.layout = layout = layout or CellLayout()
        c = sim.client
        # A thin slab rather than PyBullet's plane: a plane's bounds are infinite, so every
        # arm link pairs with it in the broadphase at every physics step (about 7% of the
        # stepping); the slab pairs only with links near the floor. Half 25 m wide: beyond
        # any camera's far plane from inside the cell.
        self.floor = c.createMultiBody(
            0,
            c.createCollisionShape(
                c.GEOM_BOX, halfExtents=[FLOOR_HALF_WIDTH, FLOOR_HALF_WIDTH, 0.05]
            ),
            basePosition=[0.0, 0.0, -0.05],
        )
        self.table = sim.load_urdf("cell/table.urdf", useFixedBase=True)
        half = layout.base_separation / 2
        self.stands = [
            sim.load_urdf("cell/stand.urdf", basePosition=[x, 0.0, 0.0], useFixedBase=True)
            for x in (-half, half)
        ]
        facing_minus_x = [0.0, 0.0, 1.0, 0.0]
        # The place task's pick is done: each arm holds its item.
        self.held_items = held_items
        bolt, nut = ("cell/bolt.urdf", "cell/nut.urdf") if held_items else (None, None)
        self.robots = {
            "robot_1": UR10(sim, (-half, 0.0, layout.stand_height), held_item=bolt),
            "robot_2": UR10(sim, (half, 0.0, layout.stand_height), facing_minus_x, held_item=nut),
        }
        self.boxes = {
            "robot_1": sim.load_urdf(
                "cell/box_grey.urdf", basePosition=[*layout.grey_box_xy, 0.0], useFixedBase=True
            ),
            "robot_2": sim.load_urdf(
                "cell/box_white.urdf", basePosition=[*layout.white_box_xy, 0.0], useFixedBase=True
            ),
        }
        self.reset()

    def reset(self, rng: np.random.Generator | None = None) -> None:
        """Puts both arms at rest at their start pose (drawn around the nominal one when
        ``rng`` is given); their items are part of them."""
        for agent in self.robots:
            self.reset_arm(agent, rng)

    def reset_arm(self, agent: str, rng: np.random.Generator | None = None) -> None:
        """Puts one arm at rest at its start pose, the other arm left as it is."""
        if agent not in self.robots:
            raise ValueError(f"agent must be one of {sorted(self.robots)}, got {agent!r}")
        q = np.array(self.layout.start_pose)
        if rng is not None:
            spread = self.layout.start_spread
            q[:4] += rng.uniform(-spread, spread, 4)
        self.robots[agent].reset(q)

    def goal(self, agent: str) -> FloatArray:
        """(3,) the point an agent's tool must reach: the centre of its box's opening."""
        if agent not in self.robots:
            raise ValueError(f"agent must be one of {sorted(self.robots)}, got {agent!r}")
        xy = self.box_xy(agent)
        return np.array([xy[0], xy[1], BOX_HEIGHT])

    def box_xy(self, agent: str) -> tuple[float, float]:
        """Floor position of ``agent``'s box."""
        return self.layout.grey_box_xy if agent == "robot_1" else self.layout.white_box_xy

    def mate(self, agent: str) -> UR10:
        """The other arm."""
        if agent not in self.robots:
            raise ValueError(f"agent must be one of {sorted(self.robots)}, got {agent!r}")
        return self.robots["robot_2" if agent == "robot_1" else "robot_1"]
