"""The person who walks into the cell and out again.

Kinematic, as in the paper's simulation: the body is placed at each physics step (no
dynamics to simulate, nothing the arms can push), made of capsules for the torso, head,
arms and legs, 1.75 m tall. A walk follows a lane: from its start to its end at a speed
drawn per episode, a pause at the end (replacing a box), and back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.simulation import Simulation

__all__ = ["CAPSULES", "DEFAULT_LANES", "ORIGINAL_WALK", "Lane", "Person", "Walk", "body_distances"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Lane:
    """A straight path on the floor, from where the person appears to where they stop."""

    start: tuple[float, float]
    end: tuple[float, float]

    def __post_init__(self) -> None:
        if math.dist(self.start, self.end) < 1e-6:
            raise ValueError(f"a lane needs distinct start and end, got {self.start}")


#: Lanes towards robot-1's side of the cell (robot-1 stands at x = -1, the grey box at
#: (-0.55, -0.75)): the person walks in from -y and stops by the grey box, 1.07 to 1.28 m
#: from robot-1's base axis. At the start pose the body then comes within 0.87 to 1.12 m
#: of robot-1's distance frames: no contact with an arm standing still (at 0.5 m from the
#: base axis a prototype's still arm was touched in 4 of 50 episodes), but well inside
#: reach, so an arm bringing its bolt to the grey box meets the person's safety spheres.
DEFAULT_LANES = (
    Lane(start=(-1.2, -3.5), end=(-1.2, -1.05)),
    Lane(start=(-0.3, -3.5), end=(-0.55, -1.2)),
    Lane(start=(-2.2, -3.0), end=(-1.55, -0.95)),
)

#: Body parts: (name, start, end, radius), metres, in the person's frame (x forward,
#: z up, origin on the floor between the feet).
BODY = (
    ("left_leg", (0.0, 0.1, 0.07), (0.0, 0.1, 0.85), 0.07),
    ("right_leg", (0.0, -0.1, 0.07), (0.0, -0.1, 0.85), 0.07),
    ("torso", (0.0, 0.0, 0.95), (0.0, 0.0, 1.40), 0.17),
    ("head", (0.0, 0.0, 1.60), (0.0, 0.0, 1.65), 0.10),
    ("left_arm", (0.0, 0.24, 0.85), (0.0, 0.24, 1.40), 0.05),
    ("right_arm", (0.0, -0.24, 0.85), (0.0, -0.24, 1.40), 0.05),
)


#: BODY's capsules as the geometry kernel takes them: (6, 7) rows of start, end, radius.
CAPSULES = np.array([[*a, *b, r] for _, a, b, r in BODY], dtype=np.float64)


def body_distances(
    poses: Sequence[npt.ArrayLike] | npt.ArrayLike, points: npt.ArrayLike
) -> FloatArray:
    """(P, N) signed distance from (N, 3) world points (or each body's own: (P, N, 3)) to
    each of P bodies at the (4, 4) ``poses``: the nearest of its capsules' surfaces,
    negative inside (:func:`mldenv.geometry.body_distances`)."""
    frames = np.asarray(poses, dtype=np.float64)
    if frames.size == 0:
        frames = frames.reshape(0, 4, 4)
    return geometry.body_distances(frames, points, CAPSULES)


@dataclass(frozen=True)
class Walk:
    """One episode's walk along a lane: in, pause, out, then gone (below the floor)."""

    lane: Lane
    speed: float
    pause: float
    delay: float = 0.0

    def __post_init__(self) -> None:
        if not (self.speed > 0 and self.pause >= 0 and self.delay >= 0):
            raise ValueError(f"need speed > 0, pause >= 0, delay >= 0, got {self}")

    @property
    def length(self) -> float:
        return math.dist(self.lane.start, self.lane.end)

    @property
    def duration(self) -> float:
        """Seconds from the first step in to the last step out."""
        return self.delay + 2 * self.length / self.speed + self.pause

    @cached_property
    def _legs(self) -> tuple[float, float, float, float, float, float]:
        """Start, end, heading in and seconds per leg: computed once, read every physics
        step."""
        (x0, y0), (x1, y1) = self.lane.start, self.lane.end
        return x0, y0, x1, y1, math.atan2(y1 - y0, x1 - x0), self.length / self.speed

    def position(self, t: float) -> tuple[tuple[float, float], float, bool]:
        """Floor position (x, y), heading (rad) and whether the person is in the scene at
        time ``t`` (seconds since the episode began). Plain floats: this runs every physics
        step."""
        x0, y0, x1, y1, heading, walk = self._legs
        s = t - self.delay
        if s < 0 or s > 2 * walk + self.pause:
            return (x0, y0), heading, False
        if s <= walk:
            f = s / walk
            return (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f), heading, True
        if s <= walk + self.pause:
            return (x1, y1), heading, True
        f = (s - walk - self.pause) / walk
        return (x1 + (x0 - x1) * f, y1 + (y0 - y1) * f), heading + math.pi, True


#: The original's walk: one actor on the same straight lane every episode (its 6 waypoints
#: lie on one line) at about 0.9 m/s, here the first default lane.
ORIGINAL_WALK = Walk(DEFAULT_LANES[0], speed=0.9, pause=2.0)


class Person:
    """The person's capsule body in a :class:`Simulation`, moved kinematically."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        c = sim.client
        radii, lengths, centres = [], [], []
        for _, a, b, r in BODY:
            a_, b_ = np.asarray(a), np.asarray(b)
            radii.append(r)
            lengths.append(float(np.linalg.norm(b_ - a_)))
            centres.append(((a_ + b_) / 2).tolist())
        capsules = [c.GEOM_CAPSULE] * len(BODY)
        # One massless base holding every part as a compound shape, no links: placing it
        # is one rigid transform (about 1.6 us a physics step where a base with a link per
        # part took about 9 us), and the physics sees one static collider.
        self.body = c.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=c.createCollisionShapeArray(
                shapeTypes=capsules, radii=radii, lengths=lengths, collisionFramePositions=centres
            ),
            baseVisualShapeIndex=c.createVisualShapeArray(
                shapeTypes=capsules, radii=radii, lengths=lengths, visualFramePositions=centres
            ),
            basePosition=[0.0, 0.0, -10.0],
        )
        c.changeVisualShape(self.body, -1, rgbaColor=[0.85, 0.55, 0.4, 1])
        self.present = False
        self._heading, self._turn = 0.0, (0.0, 0.0, 0.0, 1.0)
        # Bound once: BulletClient resolves every attribute through a Python wrapper.
        self._reset_pose = c.resetBasePositionAndOrientation

    def place(self, xy: Sequence[float], heading: float, present: bool = True) -> None:
        """Puts the person on the floor at ``xy`` facing ``heading``; an absent person is
        parked 10 m below the floor, out of every sensor's and arm's reach."""
        z = 0.0 if present else -10.0
        if heading != self._heading:
            # A walk turns twice (in, out): the sines are worked out when it does.
            self._heading = heading
            self._turn = (0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2))
        self._reset_pose(self.body, (xy[0], xy[1], z), self._turn)
        self.present = present

    def follow(self, walk: Walk, t: float) -> None:
        """Places the person where ``walk`` has them at time ``t``."""
        xy, heading, present = walk.position(t)
        if present or self.present:
            # A parked person stays parked: no reset while nobody is in the scene.
            self.place(xy, heading, present)

    def pose_matrix(self) -> FloatArray:
        """(4, 4) the body frame in the world (BODY's coordinates are in this frame)."""
        pos, orn = self.sim.client.getBasePositionAndOrientation(self.body)
        return geometry.pose_to_matrix(pos, orn)

    def capsules(self) -> FloatArray:
        """(6, 2, 3) world start and end of each body capsule (see :data:`BODY`)."""
        c = self.sim.client
        pos, orn = c.getBasePositionAndOrientation(self.body)
        rot = np.array(c.getMatrixFromQuaternion(orn)).reshape(3, 3)
        ends = np.array([[a, b] for _, a, b, _ in BODY])
        world: FloatArray = ends @ rot.T + np.asarray(pos)
        return world

    def surface_distance(self, points: npt.ArrayLike) -> FloatArray:
        """Signed distance (N,) of (N, 3) world points to the body: the nearest of its
        capsules' surfaces, negative inside."""
        radii = [r for *_, r in BODY]
        per_part = [
            geometry.point_capsule_distance(points, a, b, r)
            for (a, b), r in zip(self.capsules(), radii, strict=True)
        ]
        out: FloatArray = np.min(per_part, axis=0)
        return out

    @staticmethod
    def draw_walk(
        rng: np.random.Generator,
        lanes: Sequence[Lane] = DEFAULT_LANES,
        speed_range: tuple[float, float] = (0.3, 1.5),
        pause_range: tuple[float, float] = (1.0, 3.0),
    ) -> Walk:
        """A seeded walk: a lane and a speed (default 0.3 to 1.5 m/s) drawn uniformly."""
        if not lanes:
            raise ValueError("lanes must hold at least one lane")
        lo, hi = speed_range
        if not 0 < lo <= hi:
            raise ValueError(f"speed_range must satisfy 0 < low <= high, got {speed_range}")
        lane = lanes[int(rng.integers(len(lanes)))]
        return Walk(lane, float(rng.uniform(lo, hi)), float(rng.uniform(*pause_range)))
