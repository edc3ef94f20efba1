"""Scenarios: named, seeded families of what the people do in an episode, each a
distribution of walks, drawn from the cell as it stands when the walk begins.

- ``default``: today's lanes (:data:`~mldenv.sim.people.DEFAULT_LANES` or the config's),
  a speed from ``speed_range``, a pause of 1 to 3 s at the lane's end, a start 0 to 3 s in.
- ``in_the_way``: a person walks 1.2 to 2.2 m to a spot by an arm's box whose body lies
  0.2 to 0.6 m from the arm's path (the straight line from its tool, where the walk
  begins, to its box's opening, on its last 60%), arriving 0.6 to 2.4 s in, about when
  an arm gets there (a direct arm needs about 2 s), and stays 4 to 9 s.
- ``crossing``: a person crosses the cell on a straight 6 m line past an arm's box, within
  0.2 to 0.6 m of the path's last half, at 1.0 to 1.6 m/s, timed to pass 0.8 to 2.6 s in;
  after 2 to 4 s outside they cross back.
- ``lingering``: a person walks 1.5 to 3 m to a spot within an arm's reach (0.6 to 1.3 m
  from its base axis) and stands there for 9 to 14 s, most of an episode.
- ``two_people``: the first person ``in_the_way``, the second ``crossing``.
- ``operator``: a person with a reason to be there walks 2 to 3.5 m to a spot by the
  table's long side (beside the boxes), arriving 0.5 to 6 s in, stays 3 to 5 s (a shift's
  operator tips a new batch of items onto the heap then: :mod:`mldenv.world.shift`), and
  walks back out.
- ``mate_passing``: the people as ``default``; robot-2 (:data:`PASSER`) is driven
  through the shared zone, its tool to :data:`SHARED_POINT` over the table's centre and
  back to its start pose, starting 0 to 1.5 s in (:class:`MatePass`; its own controller's
  commands go unused while the scenario drives it): robot-1's test, with its mate in its
  way. Not for training robot-2 (its actions would not be the ones executed).

The arm is drawn per walk (either). No spot or lane puts a foot in the table, the stands or
the boxes: the spots and lanes each family draws from are those of :data:`POOL` candidates
that clear their footprints, worked out once per cell (:class:`Scenarios`); a walk draws
:data:`DRAWS` of them and takes the first whose body meets its family's distance to the
arm's path (the first drawn if none does). A walk costs one vectorised distance query of
those bodies to the path (tens of microseconds); the same generator state gives the same
walks in every process.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np
import numpy.typing as npt

from mldenv.sim.cell import AGENTS
from mldenv.sim.people import Lane, Person, Walk, body_distances

__all__ = [
    "FOOT_RADIUS",
    "PASSER",
    "SCENARIOS",
    "SHARED_POINT",
    "DefaultWalks",
    "MatePass",
    "Scenarios",
    "scenario_names",
    "scenario_people",
]

SCENARIOS = (
    "default",
    "in_the_way",
    "crossing",
    "lingering",
    "two_people",
    "mate_passing",
    "operator",
)
#: The arm ``mate_passing`` drives, the point its tool passes through (0.3 m over the
#: table's centre) and how near (rad, every joint) a waypoint counts as reached.
PASSER = "robot_2"
SHARED_POINT = (0.0, 0.0, 1.05)
PASS_TOLERANCE = 0.05
#: How far the legs reach from the body's axis (at 0.1 m, radius 0.07): what stands on
#: the floor. The torso and arms (0.85 m up and higher) pass over the table's top (0.75 m),
#: the stands (0.75 m) and the boxes' rims (0.25 m).
FOOT_RADIUS = 0.17
#: Margin (m) between a foot and a footprint.
CLEARANCE = 0.03
#: Candidate spots or lanes per family and arm, of which those that clear the footprints
#: make the pool walks are drawn from.
POOL = 4096
#: Pool entries a walk draws; the first that meets its family's distance is taken.
DRAWS = 24
#: The fastest a scenario's person walks, m/s.
FASTEST = 1.6
#: Half the length of a crossing, m.
CROSSING_HALF = 3.0

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class DefaultWalks:
    """The ``default`` family's options: the lanes, the speeds, the latest start (s)."""

    lanes: Sequence[Lane]
    speed_range: tuple[float, float]
    latest_start: float


def scenario_names(value: str | Sequence[str]) -> tuple[str, ...]:
    """``value`` (a scenario's name or a sequence of them: a mix, one drawn per walk) as a
    tuple of names; raises ValueError naming what is wrong."""
    if isinstance(value, str):
        names: tuple[str, ...] = (value,)
    elif isinstance(value, Sequence) and all(isinstance(v, str) for v in value):
        names = tuple(value)
    else:
        raise ValueError(f"scenario must be a name or a sequence of names, got {value!r}")
    if not names:
        raise ValueError("scenario must name at least one scenario")
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        raise ValueError(f"scenario must be among {SCENARIOS}, got {unknown}")
    return names


def scenario_people(names: Sequence[str]) -> int:
    """The people the scenarios need at least."""
    return 2 if "two_people" in names else 1


@dataclass
class MatePass:
    """``mate_passing``'s drive of :data:`PASSER`: from ``start`` seconds into the episode,
    joint-space pursuit of each waypoint in turn (the scripted controller's gain), then
    still."""

    start: float
    waypoints: list[FloatArray]
    reached: int = 0

    def command(
        self, t: float, q: FloatArray, max_velocity: FloatArray, scale: float
    ) -> FloatArray:
        """The joint velocities (rad/s) at world time ``t`` and joint angles ``q``."""
        while self.reached < len(self.waypoints):
            gap = self.waypoints[self.reached] - q
            if np.abs(gap).max() >= PASS_TOLERANCE:
                break
            self.reached += 1
        if t < self.start or self.reached == len(self.waypoints):
            return np.zeros_like(q)
        action = np.clip(2.0 * gap / max_velocity, -1.0, 1.0)
        out: FloatArray = action * max_velocity * scale
        return out


class Scenarios:
    """The walks of scenarios ``names`` in one cell (a mix: one name drawn per walk).

    Args:
        names: from :data:`SCENARIOS`.
        default: the ``default`` family's lanes, speeds and latest start.
        bases: each arm's base (x, y).
        goals: each arm's goal (x, y, z): its box's opening.
        footprints: (F, 4) floor rectangles (x_min, y_min, x_max, y_max) no foot may
            stand in: the table, the stands, the boxes.
    """

    def __init__(
        self,
        names: Sequence[str],
        default: DefaultWalks,
        bases: Mapping[str, FloatArray],
        goals: Mapping[str, FloatArray],
        footprints: FloatArray,
    ) -> None:
        self.names = scenario_names(names)
        self.default = default
        self.bases = {a: np.asarray(bases[a], dtype=np.float64)[:2] for a in AGENTS}
        self.goals = {a: np.asarray(goals[a], dtype=np.float64) for a in AGENTS}
        self.footprints = np.asarray(footprints, dtype=np.float64).reshape(-1, 4)

    def draw(
        self, rng: np.random.Generator, slot: int, tools: Callable[[], Mapping[str, FloatArray]]
    ) -> Walk:
        """One walk for person ``slot``; ``tools`` gives the arms' tool positions now
        (asked only by the families that read them)."""
        names = self.names
        name = names[0] if len(names) == 1 else names[int(rng.integers(len(names)))]
        if name == "two_people":
            name = "in_the_way" if slot == 0 else "crossing"
        if name in ("default", "mate_passing"):
            d = self.default
            walk = Person.draw_walk(rng, d.lanes, d.speed_range)
            return Walk(walk.lane, walk.speed, walk.pause, float(rng.uniform(0.0, d.latest_start)))
        agent = AGENTS[int(rng.integers(len(AGENTS)))]
        starts, ends, bodies = self._pool(name, agent)
        pick = rng.integers(len(starts), size=DRAWS)
        if name == "lingering":
            i = int(pick[0])
            return self._walk_to(rng, starts[i], ends[i], (0.5, 2.5), (0.5, 1.2), (9.0, 14.0))
        if name == "operator":
            i = int(pick[0])
            return self._walk_to(rng, starts[i], ends[i], (0.5, 6.0), (0.8, 1.3), (3.0, 5.0))
        start, end = starts[pick], ends[pick]
        share = 0.6 if name == "in_the_way" else 0.5
        gaps = self._path_gaps(agent, tools()[agent], bodies[pick], share)
        i = _first((gaps >= 0.2) & (gaps <= 0.6))
        if name == "in_the_way":
            return self._walk_to(rng, start[i], end[i], (0.6, 2.4), (0.8, 1.5), (4.0, 9.0))
        arrival = float(rng.uniform(0.8, 2.6))
        speed = float(rng.uniform(1.0, FASTEST))
        delay = max(0.0, arrival - CROSSING_HALF / speed)
        return Walk(_lane(start[i], end[i]), speed, float(rng.uniform(2.0, 4.0)), delay)

    def pass_start(self, rng: np.random.Generator) -> float | None:
        """When this episode's mate starts passing (None: it does not): every episode of
        ``mate_passing``, one in as many as the mix has names otherwise. Draws nothing
        when the scenarios do not include it."""
        if "mate_passing" not in self.names:
            return None
        if len(self.names) > 1 and rng.uniform() >= 1.0 / len(self.names):
            return None
        return float(rng.uniform(0.0, 1.5))

    def _pool(self, name: str, agent: str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The (K, 2) starts and ends of the family's lanes for ``agent`` that clear the
        footprints (for ``in_the_way`` and ``lingering`` the end is the spot), and the
        (K, 4, 4) pose of the body where it is measured against the arm's path (at the
        spot, or where a crossing passes the goal, facing along the lane)."""
        key = (
            name,
            agent,
            self.bases[agent].tobytes(),
            self.goals[agent].tobytes(),
            self.footprints.tobytes(),
        )
        return _pools(*key)

    def _path_gaps(
        self, agent: str, tool: FloatArray, bodies: FloatArray, share: float
    ) -> FloatArray:
        """(M,) the gap (m) from the body at each of the (M, 4, 4) poses to the arm's path:
        the straight line from ``tool`` to its goal, in space, on its last ``share``."""
        goal = self.goals[agent]
        path = tool + (goal - tool) * np.linspace(1.0 - share, 1.0, 8)[:, None]
        gaps: FloatArray = body_distances(bodies, path).min(axis=1)
        return gaps

    @staticmethod
    def _walk_to(
        rng: np.random.Generator,
        start: FloatArray,
        spot: FloatArray,
        arrival: tuple[float, float],
        speeds: tuple[float, float],
        pause: tuple[float, float],
    ) -> Walk:
        """A walk from ``start`` to ``spot`` arriving within ``arrival`` seconds: the speed
        drawn from ``speeds``, raised up to :data:`FASTEST` if it would come late, the
        delay what is left; then a pause drawn from ``pause``."""
        length = float(np.linalg.norm(spot - start))
        when = float(rng.uniform(*arrival))
        speed = float(rng.uniform(*speeds))
        if length / speed > when:
            speed = min(FASTEST, length / when)
        delay = max(0.0, when - length / speed)
        return Walk(_lane(start, spot), speed, float(rng.uniform(*pause)), delay)


@cache
def _pools(
    name: str, agent: str, base_b: bytes, goal_b: bytes, footprints_b: bytes
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A family's pool of lanes (see :meth:`Scenarios._pool`), from a generator seeded by
    the family and the arm alone: the same pool in every process and cell."""
    base = np.frombuffer(base_b)
    goal = np.frombuffer(goal_b)[:2]
    footprints = np.frombuffer(footprints_b).reshape(-1, 4)
    rng = np.random.default_rng([SCENARIOS.index(name), AGENTS.index(agent)])
    n = POOL
    if name == "lingering":
        ends = base + _directions(rng, n) * rng.uniform(0.6, 1.3, (n, 1))
        starts = ends + _directions(rng, n) * rng.uniform(1.5, 3.0, (n, 1))
    elif name == "operator":
        # By either long side of the table (its top spans |y| <= 0.4), facing it, on the
        # arm's half; from straight out, give or take 20 degrees.
        side = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
        half = np.sign(base[0])
        ends = np.stack([half * rng.uniform(0.0, 0.6, n), side * rng.uniform(0.62, 0.72, n)], 1)
        away = rng.uniform(-math.pi / 9, math.pi / 9, n)
        out = np.stack([np.sin(away), side * np.cos(away)], 1)
        starts = ends + out * rng.uniform(2.0, 3.5, (n, 1))
    elif name == "in_the_way":
        ends = goal + _directions(rng, n) * rng.uniform(0.3, 0.7, (n, 1))
        starts = ends + _directions(rng, n) * rng.uniform(1.2, 2.2, (n, 1))
    else:
        meets = goal + _directions(rng, n) * rng.uniform(0.4, 0.9, (n, 1))
        # Past the goal, not at it: along the circle about it, give or take 20 degrees.
        out = (meets - goal) / np.linalg.norm(meets - goal, axis=1, keepdims=True)
        turn = rng.uniform(-math.pi / 9, math.pi / 9, n) + np.where(
            rng.uniform(size=n) < 0.5, math.pi / 2, -math.pi / 2
        )
        c, s = np.cos(turn), np.sin(turn)
        d = np.stack([c * out[:, 0] - s * out[:, 1], s * out[:, 0] + c * out[:, 1]], axis=1)
        starts, ends = meets - d * CROSSING_HALF, meets + d * CROSSING_HALF
    keep = _free(footprints, starts, ends)
    if not keep.any():
        raise ValueError(f"no {name} lane for {agent} clears the cell's footprints")
    starts, ends = starts[keep], ends[keep]
    # The body where the path is measured: at the spot, or half way along a crossing.
    at = ends if name != "crossing" else (starts + ends) / 2
    heading = np.arctan2(*(ends - starts)[:, ::-1].T)
    bodies = np.zeros((len(at), 4, 4))
    bodies[:, 0, 0] = bodies[:, 1, 1] = np.cos(heading)
    bodies[:, 1, 0] = np.sin(heading)
    bodies[:, 0, 1] = -bodies[:, 1, 0]
    bodies[:, 2, 2] = bodies[:, 3, 3] = 1.0
    bodies[:, :2, 3] = at
    return starts, ends, bodies


def _free(footprints: FloatArray, starts: FloatArray, ends: FloatArray) -> npt.NDArray[np.bool_]:
    """(M,) whether a body walking each lane from ``starts`` to ``ends`` ((M, 2) each; equal
    for a spot) keeps clear of every footprint: the lane's distance to each rectangle
    (zero where it crosses one; otherwise the least of its ends' distances to the
    rectangle and the rectangle's corners' distances to it) beyond the body's reach."""
    lo, hi = footprints[:, :2], footprints[:, 2:]  # (F, 2)
    a, ab = starts[:, None], (ends - starts)[:, None]  # (M, 1, 2)

    def to_boxes(p: FloatArray) -> FloatArray:
        o = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        out: FloatArray = np.hypot(o[..., 0], o[..., 1])
        return out

    corners = np.stack(
        [lo, np.stack([lo[:, 0], hi[:, 1]], 1), hi, np.stack([hi[:, 0], lo[:, 1]], 1)], 1
    )
    c = corners[None] - a[:, :, None]  # (M, F, 4, 2)
    length2 = np.maximum((ab * ab).sum(-1), 1e-12)[:, :, None]
    t = np.clip((c * ab[:, :, None]).sum(-1) / length2, 0.0, 1.0)
    to_lane = np.linalg.norm(c - t[..., None] * ab[:, :, None], axis=-1).min(-1)
    gap = np.minimum(np.minimum(to_boxes(a), to_boxes(a + ab)), to_lane)
    # Crossing a rectangle (the slab test): gap 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - a) / ab, (hi - a) / ab
    along = np.abs(ab) < 1e-12
    inside = (lo <= a) & (a <= hi)
    t_in = np.where(along, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(-1)
    t_out = np.where(along, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(-1)
    crosses = np.maximum(t_in, 0.0) <= np.minimum(t_out, 1.0)
    clear = np.where(crosses, 0.0, gap) > FOOT_RADIUS + CLEARANCE
    return np.asarray(clear.all(axis=-1), dtype=bool)


def _directions(rng: np.random.Generator, m: int) -> FloatArray:
    a = rng.uniform(0.0, 2 * math.pi, m)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def _first(ok: npt.NDArray[np.bool_]) -> int:
    """The first draw that fits, else the first."""
    return int(np.argmax(ok)) if ok.any() else 0


def _lane(start: FloatArray, end: FloatArray) -> Lane:
    return Lane((float(start[0]), float(start[1])), (float(end[0]), float(end[1])))
