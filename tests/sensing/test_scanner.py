"""The floor scanners: their beams' ranges against PyBullet's own ray casts in the cell,
nothing but the cell's contour with nobody in it, a person's every part inside the
elements made of their legs' returns wherever they stand in view, what a scan does and
does not see, and bad options named."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from mldenv import geometry
from mldenv.sensing.scanner import LaserScanner, ScannerConfig, body_reach, person_height
from mldenv.sim.people import BODY
from mldenv.world.config import WorkspaceConfig
from mldenv.world.workspace import Workspace


@pytest.fixture(scope="module")
def world() -> Iterator[Workspace]:
    w = Workspace(WorkspaceConfig(dynamics="physics"))
    w.reset(np.random.default_rng(0))
    w.people[0].place((0.0, 0.0), 0.0, present=False)
    yield w
    w.close()


@pytest.fixture(scope="module")
def scanner(world: Workspace) -> LaserScanner:
    return LaserScanner(world.sim)


def test_ranges_are_pybullets_ray_casts(world: Workspace, scanner: LaserScanner) -> None:
    rng = np.random.default_rng(1)
    c = world.sim.client
    checked = 0
    for _ in range(4):
        world.people[0].place(rng.uniform([-1.8, -2.0], [1.5, 1.0]), rng.uniform(-np.pi, np.pi))
        scanner.returns()
        for s, ranges in zip(scanner.scanners, scanner.last, strict=True):
            pose = s.scanner_to_world
            a = s.angles()
            dirs = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)]) @ pose[:3, :3].T
            start = pose[:3, 3] + dirs * s.min_range
            end = pose[:3, 3] + dirs * s.max_range
            hits = c.rayTestBatch(start.tolist(), end.tolist())
            theirs = np.array(
                [
                    s.min_range + h[2] * (s.max_range - s.min_range) if h[0] >= 0 else s.max_range
                    for h in hits
                ]
            )
            # PyBullet's shapes carry a 1 mm margin and its cylinders are prisms.
            close = np.abs(ranges - theirs) < 0.01
            assert close.mean() > 0.99
            checked += len(a)
    assert checked > 4 * 2 * 700


def test_the_empty_cell_gives_no_returns(world: Workspace, scanner: LaserScanner) -> None:
    world.people[0].place((0.0, 0.0), 0.0, present=False)
    assert len(scanner.returns()) == 0
    # An arm that dips into the scan plane is no one: the monitor knows where it is.
    w = Workspace(
        WorkspaceConfig(obstacle_source="camera_labels", shield="ssm", scanner=True, human=False)
    )
    try:
        w.reset(np.random.default_rng(2))
        rng = np.random.default_rng(2)
        dipped = 0
        for _ in range(30):
            for arm in w.cell.robots.values():
                arm.reset(rng.uniform(arm.lower, arm.upper))
            assert w.scanner is not None
            dipped += len(w.scanner.returns()) > 0
            assert len(w.scanner_returns()) == 0
        assert dipped > 0
    finally:
        w.close()


def test_every_part_of_a_person_in_view_is_inside_their_legs_elements(
    world: Workspace, scanner: LaserScanner
) -> None:
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(40):
        xy = rng.uniform([-2.2, -2.2], [2.2, 2.2])
        world.people[0].place(xy, rng.uniform(-np.pi, np.pi))
        points = scanner.returns()
        if not len(points):
            continue
        seen += 1
        elements = scanner.elements(points)
        assert (elements[:, 5] >= person_height()).all()
        # Every surface point of the body, sampled densely: within some element.
        body = world.people[0].pose_matrix()
        surface = []
        for _, a, b, r in BODY:
            t = np.linspace(0, 1, 12)[:, None]
            axis = np.asarray(a) + t * (np.subtract(b, a))
            for ang in np.linspace(0, 2 * np.pi, 12, endpoint=False):
                surface.append(axis + r * np.array([np.cos(ang), np.sin(ang), 0.0]))
        pts = geometry.transform_points(body, np.concatenate(surface))
        inside = np.zeros(len(pts), dtype=bool)
        for e in elements:
            inside |= geometry.point_capsule_distance(pts, e[:3], e[3:6], e[6]) <= 1e-9
        assert inside.all()
    assert seen >= 20
    # The reach: both legs 0.2 m apart, the arms 0.24 m out, and the leg's radius.
    assert body_reach() == pytest.approx(0.34 + 0.05 + 0.07)


def test_what_a_scan_sees(world: Workspace) -> None:
    one = LaserScanner(world.sim, ScannerConfig(mounts=((-2.4, -2.4, 45.0),)))
    world.people[0].place((-1.0, -1.2), 0.0)
    points = one.returns()
    assert len(points)
    origin = one.scanners[0].scanner_to_world[:3, 3]
    leg = points[np.argmin(np.linalg.norm(points - origin, axis=1))]
    behind = leg + 0.3 * (leg - origin) / np.linalg.norm(leg - origin)
    # The open floor is seen, and the leg's own place; what stands behind it is not, nor
    # what lies beyond the fan's range.
    seen = one.sees(np.array([[0.0, -2.0, 0.3], leg, behind, [4.0, 3.0, 0.3]]))
    np.testing.assert_array_equal(seen, [True, True, False, False])
    world.people[0].place((0.0, 0.0), 0.0, present=False)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"mounts": ()}, "scanner.mounts"),
        ({"mounts": ((0.0, 0.0),)}, "scanner.mounts"),
        ({"height": 0.0}, "scanner.height"),
        ({"fov_deg": 400.0}, "scanner.fov_deg"),
        ({"resolution_deg": float("nan")}, "scanner.resolution_deg"),
        ({"max_range": 0.01}, "scanner.max_range"),
        ({"reach": -1.0}, "scanner.reach"),
    ],
)
def test_bad_scanners_are_named(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ScannerConfig(**options)
    with pytest.raises(ValueError, match="beams"):
        geometry.PlanarScanner(np.eye(4), 0.0, 0.01, 0, 0.0, 1.0)
    with pytest.raises(TypeError, match="PlanarScanner"):
        geometry.RayScene(
            np.zeros(0, np.int64),
            np.zeros((0, 3)),
            np.zeros((0, 4, 4)),
            np.zeros(0, np.int64),
            np.zeros(0, np.int32),
            0,
        ).scan("scanner", [])  # type: ignore[arg-type]
