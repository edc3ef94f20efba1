"""The walking person: paths, speeds, the body, and that its lanes matter but do not hit."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sim.cell import Cell
from mldenv.sim.people import BODY, DEFAULT_LANES, Lane, Person, Walk, body_distances
from mldenv.sim.simulation import Simulation


@pytest.fixture
def cell() -> Iterator[Cell]:
    sim = Simulation()
    yield Cell(sim)
    sim.close()


def test_walk_goes_in_pauses_and_comes_back() -> None:
    walk = Walk(Lane((0.0, -3.0), (0.0, -1.0)), speed=0.5, pause=2.0, delay=1.0)
    assert walk.duration == pytest.approx(1.0 + 8.0 + 2.0)
    xy, _, present = walk.position(0.5)
    assert not present
    xy, heading, present = walk.position(1.0 + 2.0)  # halfway in
    assert present
    np.testing.assert_allclose(xy, [0.0, -2.0])
    assert heading == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(walk.position(1.0 + 4.5)[0], [0.0, -1.0])  # pausing
    xy, heading, _ = walk.position(1.0 + 4.0 + 2.0 + 2.0)  # halfway back
    np.testing.assert_allclose(xy, [0.0, -2.0])
    assert heading == pytest.approx(math.pi / 2 + math.pi)
    assert not walk.position(walk.duration + 0.1)[2]


def test_walking_speed_is_the_drawn_one() -> None:
    walk = Walk(Lane((0.0, 0.0), (3.0, 4.0)), speed=1.25, pause=0.0)
    a, _, _ = walk.position(1.0)
    b, _, _ = walk.position(2.0)
    assert math.dist(a, b) == pytest.approx(1.25)


def test_draws_are_seeded_and_in_range() -> None:
    draws = [Person.draw_walk(np.random.default_rng(s)) for s in range(200)]
    again = [Person.draw_walk(np.random.default_rng(s)) for s in range(200)]
    assert draws == again
    speeds = np.array([w.speed for w in draws])
    assert speeds.min() >= 0.3 and speeds.max() <= 1.5
    assert speeds.std() > 0.2
    assert {w.lane for w in draws} == set(DEFAULT_LANES)


def test_body_follows_the_walk(cell: Cell) -> None:
    person = Person(cell.sim)
    walk = Walk(DEFAULT_LANES[0], speed=1.0, pause=1.0)
    person.follow(walk, 1.0)
    caps = person.capsules()
    assert caps.shape == (len(BODY), 2, 3)
    xy, _, _ = walk.position(1.0)
    torso = caps[[n for n, *_ in BODY].index("torso")]
    np.testing.assert_allclose(torso[:, :2], [xy, xy], atol=1e-9)
    assert caps[:, :, 2].max() + 0.10 == pytest.approx(1.75)
    person.place((0.0, 0.0), 0.0, present=False)
    assert person.capsules()[:, :, 2].max() < -8


def closest_to_robot_1(cell: Cell, person: Person) -> float:
    """Distance from robot-1's 4 distance frames to the person's capsule surfaces."""
    frames = cell.robots["robot_1"].distance_frame_positions()
    return min(
        float(geometry.point_capsule_distance(frames, a, b, r).min())
        for (_, *_, r), (a, b) in zip(BODY, person.capsules(), strict=True)
    )


@pytest.mark.parametrize("lane", DEFAULT_LANES)
def test_lanes_come_close_but_do_not_touch_a_still_arm(cell: Cell, lane: Lane) -> None:
    person = Person(cell.sim)
    walk = Walk(lane, speed=1.0, pause=0.5)
    closest = math.inf
    c = cell.sim.client
    # Everything but the floor the person walks on.
    solid = [
        *(a.body for a in cell.robots.values()),
        cell.table,
        *cell.stands,
        *cell.boxes.values(),
    ]
    for t in np.arange(0.0, walk.duration, 1 / 30):
        person.follow(walk, float(t))
        c.performCollisionDetection()
        for body in solid:
            contacts = [p for p in c.getContactPoints(person.body, body) if p[8] <= 0.0]
            assert not contacts, (t, body, contacts[:1])
        closest = min(closest, closest_to_robot_1(cell, person))
    # Close enough to matter: inside the reward's 0.40 m spheres... of an arm reaching out,
    # so within about an arm's length (1.3 m) of its frames even when it stands still.
    assert 0.3 < closest < 1.3, closest


def test_bad_walks_are_rejected() -> None:
    with pytest.raises(ValueError, match="distinct"):
        Lane((1.0, 1.0), (1.0, 1.0))
    with pytest.raises(ValueError, match="speed > 0"):
        Walk(DEFAULT_LANES[0], speed=0.0, pause=1.0)
    with pytest.raises(ValueError, match="speed_range"):
        Person.draw_walk(np.random.default_rng(0), speed_range=(1.0, 0.5))
    with pytest.raises(ValueError, match="at least one lane"):
        Person.draw_walk(np.random.default_rng(0), lanes=())


def test_body_distances_agree_with_the_placed_body() -> None:
    from mldenv.sim.simulation import Simulation

    sim = Simulation()
    try:
        person = Person(sim)
        rng = np.random.default_rng(0)
        points = rng.uniform([-1, -1, 0], [2, 3, 2], (40, 3))
        for xy, heading in [((1.0, 2.0), 0.0), ((-0.5, 0.3), 2.1)]:
            person.place(xy, heading)
            got = body_distances([person.pose_matrix()], points)[0]
            np.testing.assert_allclose(got, person.surface_distance(points), atol=1e-5)
        assert body_distances([], points).shape == (0, 40)
    finally:
        sim.close()


def test_surface_distance_is_the_nearest_capsules() -> None:
    from mldenv.sim.simulation import Simulation

    sim = Simulation()
    try:
        person = Person(sim)
        person.place((1.0, 2.0), 0.0)
        # Above the head (top at 1.75 m), on the torso's axis, 3 m in front of it.
        d = person.surface_distance([[1.0, 2.0, 2.0], [1.0, 2.0, 1.2], [4.0, 2.0, 1.2]])
        np.testing.assert_allclose(d, [0.25, -0.17, 3.0 - 0.17], atol=1e-5)
    finally:
        sim.close()
