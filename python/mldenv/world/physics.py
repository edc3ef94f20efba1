"""The physics mode's dynamics: PyBullet steps the cell.

Each control period holds the arms' velocity commands in PyBullet's motors for
``substeps`` physics steps, placing the people on their walks before every step, and
counts the contact points with penetration of every step by what the arm touches. The
bodies' state lives in PyBullet, so reading it is reading PyBullet.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from mldenv.sim.cell import AGENTS, Cell
from mldenv.sim.people import Person, Walk
from mldenv.sim.simulation import Simulation
from mldenv.world.truth import driven

__all__ = ["ITEM_CONTACT", "NO_CONTACTS", "PhysicsDynamics"]

FloatArray = npt.NDArray[np.float64]

#: The contact kinds of ``info["collisions"]``, none counted: what an arm touched (the
#: table; the floor, the stands and the boxes; the other arm; a person).
NO_CONTACTS = {"arm_table": 0, "arm_fixture": 0, "arm_arm": 0, "arm_person": 0}
#: The kind of an arm's contact with a loose item (a shift's: :mod:`mldenv.world.heap`),
#: counted beside :data:`NO_CONTACTS` when there are items.
ITEM_CONTACT = "arm_item"
#: Farthest gap (m) :meth:`PhysicsDynamics.person_gaps` measures: a person farther from
#: every link counts as infinitely far (the cell's floor is 5 m across).
GAP_HORIZON = 8.0


class PhysicsDynamics:
    """Steps ``cell`` and ``people`` in ``sim`` with PyBullet (see the module docstring).

    Args:
        substeps: physics steps per control period.
        items: loose item bodies (a shift's) whose contacts with an arm count as
            :data:`ITEM_CONTACT`; the arm's hold on one (a constraint) makes none.
    """

    name = "physics"

    def __init__(
        self,
        sim: Simulation,
        cell: Cell,
        people: Sequence[Person],
        substeps: int,
        items: Sequence[int] = (),
    ) -> None:
        self.sim, self.cell, self.people, self.substeps = sim, cell, list(people), substeps
        self._none = {**NO_CONTACTS, ITEM_CONTACT: 0} if items else dict(NO_CONTACTS)
        self._arms = {cell.robots[a].body: a for a in AGENTS}
        fixtures = [cell.floor, *cell.stands, *cell.boxes.values()]
        self._kinds = {
            agent: {
                **{p.body: "arm_person" for p in self.people},
                cell.mate(agent).body: "arm_arm",
                cell.table: "arm_table",
                **dict.fromkeys(fixtures, "arm_fixture"),
                **dict.fromkeys(items, ITEM_CONTACT),
            }
            for agent in AGENTS
        }
        #: Per arm, after a regulated :meth:`advance`: whether it was commanded to move, or
        #: still moving (braking), when a person contact began (a check may stop it
        #: mid-period, and a person who walks into it once it is at rest, and pushes it,
        #: touches an arm at rest).
        self.driven_at_contact: dict[str, bool] = {}
        # Per arm, across periods: whether a person touches it, and whether its motion
        # is a push's (set by a contact, cleared when it is at rest untouched).
        self._touching = dict.fromkeys(AGENTS, False)
        self._pushed = dict.fromkeys(AGENTS, False)
        # Per arm: physics steps left in which it may still be braking.
        self._window = dict.fromkeys(AGENTS, 0)

    def arms_reset(self, cell: int = 0, agents: Sequence[str] = AGENTS) -> None:
        """The arms were put at new poses in PyBullet: its state is the state (and no one
        touches or pushes them)."""
        for agent in agents:
            self._touching[agent] = self._pushed[agent] = False
            self._window[agent] = 0

    def walks_changed(self, walks: Sequence[Walk], starts: Sequence[float], cell: int = 0) -> None:
        """The people follow their walks step by step in :meth:`advance`."""

    def set_time(self, t: float, cell: int = 0) -> None:
        """The world's clock is the workspace's: the people follow it in :meth:`advance`."""

    def sync(self) -> None:
        """PyBullet holds the state already."""

    def advance(
        self,
        qdots: dict[str, FloatArray],
        walks: Sequence[Walk],
        starts: Sequence[float],
        t: float,
        regulate: Callable[[float], dict[str, FloatArray]] | None = None,
        every: int = 0,
        braking: int = 0,
    ) -> tuple[dict[str, dict[str, int]], float]:
        """Holds the velocities for one control period from world time ``t``, moving the
        people every physics step; returns per arm the contact points with penetration, by
        kind, and the world time after the period. ``regulate``: every ``every`` physics
        steps into the period, the velocities to hold from then on (a shield's check at
        that world time); ``braking``: physics steps an arm may still move after its
        command stops it (its joint speeds are read only then, or after a push)."""
        c = self.sim.client
        dt = 1.0 / self.sim.physics_hz
        collisions = {a: dict(self._none) for a in AGENTS}
        # Velocity targets persist in PyBullet's motors: set once for the whole period.
        for agent, qdot in qdots.items():
            self.cell.robots[agent].command_velocities(qdot)
        contacts = c.getContactPoints
        arms, kinds = self._arms, self._kinds
        commanded = {a: bool(driven(q)) for a, q in qdots.items()}
        self.driven_at_contact = dict.fromkeys(AGENTS, False)
        touching, pushed, window = self._touching, self._pushed, self._window
        for k in range(self.substeps):
            for person, walk, start in zip(self.people, walks, starts, strict=False):
                person.follow(walk, t - start)
            if regulate is not None and k and k % every == 0:
                for agent, qdot in regulate(t).items():
                    self.cell.robots[agent].command_velocities(qdot)
                    commanded[agent] = bool(driven(qdot))
            moving = dict(commanded)
            if regulate is not None:
                for agent in AGENTS:
                    window[agent] = braking if moving.get(agent) else max(window[agent] - 1, 0)
                    if moving.get(agent) or not (window[agent] or pushed[agent]):
                        continue
                    # Still moving (braking) by itself, not from a person's push.
                    going = bool(driven(self.cell.robots[agent].joint_velocities()))
                    pushed[agent] = pushed[agent] and (going or touching[agent])
                    moving[agent] = going and not pushed[agent]
            began = dict.fromkeys(AGENTS, False)
            self.sim.step()
            t += dt
            # One query for every contact of the step; only points in contact count, as
            # PyBullet also reports near misses.
            for p in contacts():
                if p[8] > 0.0:
                    continue
                for arm_body, other in ((p[1], p[2]), (p[2], p[1])):
                    owner = arms.get(arm_body)
                    key = kinds[owner].get(other) if owner is not None else None
                    if owner is not None and key is not None:
                        collisions[owner][key] += 1
                        if key == "arm_person":
                            began[owner] = True
            for agent in AGENTS:
                if began[agent] and not touching[agent] and moving.get(agent, False):
                    self.driven_at_contact[agent] = True
                touching[agent] = began[agent]
                pushed[agent] = pushed[agent] or began[agent]
        # The action is held for the period, then zeroed, as in the original.
        for arm in self.cell.robots.values():
            arm.command_velocities(np.zeros(6))
        return collisions, t

    def joint_positions(self, agent: str, cell: int = 0) -> FloatArray:
        return self.cell.robots[agent].joint_positions()

    def distance_frames(self, agent: str, cell: int = 0) -> FloatArray:
        return self.cell.robots[agent].distance_frame_positions()

    def link_poses(self) -> FloatArray:
        """(1, 2, J, 4, 4) both arms' link frames."""
        return np.array([[self.cell.robots[a].link_poses() for a in AGENTS]])

    def people_poses(self, cell: int = 0) -> list[FloatArray]:
        """(4, 4) body frames of the people present."""
        return [p.pose_matrix() for p in self.people if p.present]

    def all_angles(self, cells: Sequence[int]) -> FloatArray:
        """(1, 2, 6) both arms' joint angles (one cell)."""
        return np.array([[self.cell.robots[a].joint_positions() for a in AGENTS]])

    def people_frames(self, cell: int = 0) -> FloatArray:
        """(P, 4, 4) the same as one array."""
        return np.array(self.people_poses(cell), dtype=np.float64).reshape(-1, 4, 4)

    def person_gaps(self, agent: str, cell: int = 0) -> FloatArray:
        """(P,) the true gap from ``agent``'s links (its held item too) to each person's
        body, metres (infinite for a person not in the scene): PyBullet's closest points
        between the collision shapes, negative where they overlap."""
        c = self.sim.client
        arm = self.cell.robots[agent].body
        out = np.full(len(self.people), np.inf)
        for i, person in enumerate(self.people):
            if person.present:
                points = c.getClosestPoints(arm, person.body, GAP_HORIZON)
                out[i] = min((p[8] for p in points), default=np.inf)
        return out
