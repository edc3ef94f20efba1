"""A floor-level safety laser scanner: planar fans of beams at calf height around the cell,
ray cast in Rust (:meth:`mldenv.geometry.RayScene.scan`) against the bodies' collision
shapes, and the conservative person elements the monitor reads from its returns.

What it sees: the legs of whoever stands in the scan plane, and the cell's own contour
(the table's and the stands' legs, the boxes), which it learns once with nobody in the
cell (a real scanner's reference contour). A return nearer than that contour by more than
:attr:`ScannerConfig.tolerance` is someone, unless it lies on an arm (the monitor knows
where its arms are).

What it cannot see: anything above its plane. A leg's return says where a person stands,
not where their body is: each return becomes a vertical capsule from the floor to a
person's height, as wide as a person can extend from a leg (:func:`body_reach`: the
simulated body's widest part about either leg, or ISO 13855's reach-over supplement
``C = 1200 - 0.4 H`` mm for a real cell), plus the scanner's measurement tolerance; the
monitor grows it by how far a person walks in the scanner's response time. A place the
scanner cannot see now (behind a leg, a stand, a box) keeps what was seen there, as the
camera's memory does (:meth:`LaserScanner.sees`).

The defaults are the published figures of the kind of scanner a cell like this one is
guarded with: a 275 degree fan, 0.39 degrees between beams, 5.5 m of protective range, a
95 ms response time, the scan plane 0.3 m over the floor (the height at which a 70 mm
resolution detects a leg); two of them at opposite corners of the cell, each fan facing
into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.raycam import BodyScene
from mldenv.sim.people import BODY
from mldenv.sim.simulation import Simulation

__all__ = ["LaserScanner", "ScannerConfig", "body_reach", "person_height"]

FloatArray = npt.NDArray[np.float64]


def body_reach() -> float:
    """How far (m) the simulated person's body extends horizontally from a point on
    either leg's surface: the farthest point of any body part from the leg's axis, plus
    the leg's radius."""
    legs = [(a, r) for name, a, _, r in BODY if name.endswith("_leg")]
    out = 0.0
    for (lx, ly, _), leg_r in legs:
        for _, a, b, r in BODY:
            for x, y, _ in (a, b):
                out = max(out, math.hypot(x - lx, y - ly) + r + leg_r)
    return out


def person_height() -> float:
    """The top of the simulated person's head over the floor, m."""
    return max(max(a[2], b[2]) + r for _, a, b, r in BODY)


@dataclass(frozen=True)
class ScannerConfig:
    """Where the scanners stand and what they can do (see the module docstring)."""

    mounts: tuple[tuple[float, float, float], ...] = ((-2.4, -2.4, 45.0), (2.4, 2.4, -135.0))
    """Each scanner's floor position (x, y), m, and the heading (degrees, about z from +x)
    its fan is centred on."""
    height: float = 0.3
    """The scan plane over the floor, m."""
    fov_deg: float = 275.0
    resolution_deg: float = 0.39
    min_range: float = 0.05
    max_range: float = 5.5
    response_time: float = 0.095
    """Seconds from a person's step to the scanner's report of it (``T_r``'s share)."""
    tolerance: float = 0.1
    """How much nearer than the reference contour (m) a return must be to be someone."""
    uncertainty: float = 0.05
    """Added to each element's radius, m: the scanner's measurement tolerance
    (``Z_d``)."""
    reach: float | None = None
    """How far (m) a person extends from a leg's return; None: :func:`body_reach` (the
    simulated body, whose arms hang by its sides). ISO 13855 asks a real cell for
    ``1.2 - 0.4 * height`` m (reaching over the field)."""

    def __post_init__(self) -> None:
        mounts = tuple(tuple(float(v) for v in m) for m in self.mounts)
        if not mounts or any(len(m) != 3 or not all(map(math.isfinite, m)) for m in mounts):
            raise ValueError(
                f"scanner.mounts must be one or more finite (x, y, heading_deg) triples, "
                f"got {self.mounts!r}"
            )
        object.__setattr__(self, "mounts", mounts)
        checks = {
            "height": self.height > 0,
            "fov_deg": 0 < self.fov_deg <= 360,
            "resolution_deg": 0 < self.resolution_deg <= self.fov_deg,
            "min_range": self.min_range >= 0,
            "max_range": self.max_range > self.min_range,
            "response_time": self.response_time >= 0,
            "tolerance": self.tolerance > 0,
            "uncertainty": self.uncertainty >= 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and ok):
                raise ValueError(f"scanner.{name} is out of range, got {value!r}")
        if self.reach is not None and not (math.isfinite(self.reach) and self.reach >= 0):
            raise ValueError(f"scanner.reach must be None or finite and >= 0, got {self.reach}")

    @property
    def radius(self) -> float:
        """Each element's radius before the monitor grows it, m."""
        reach = body_reach() if self.reach is None else self.reach
        return reach + self.uncertainty


class LaserScanner:
    """The cell's floor scanners over a :class:`Simulation` (see the module docstring).

    Args:
        sim: the cell, with every body loaded and nobody in it (the reference contour is
            read now).
        config: the scanners.
    """

    def __init__(self, sim: Simulation, config: ScannerConfig | None = None) -> None:
        self.config = cfg = config or ScannerConfig()
        self.bodies = BodyScene(sim, "collision")
        step = math.radians(cfg.resolution_deg)
        # A fan's both edges carry a beam; a full turn's last would be its first again.
        beams = math.floor(cfg.fov_deg / cfg.resolution_deg + 1e-9) + (cfg.fov_deg < 360)
        self.scanners = []
        for x, y, heading in cfg.mounts:
            h = math.radians(heading)
            pose = geometry.pose_to_matrix(
                (x, y, cfg.height), (0.0, 0.0, math.sin(h / 2), math.cos(h / 2))
            )
            start = -math.radians(cfg.fov_deg) / 2
            self.scanners.append(
                geometry.PlanarScanner(pose, start, step, beams, cfg.min_range, cfg.max_range)
            )
        self._angles = [s.angles() for s in self.scanners]
        #: Per scanner, (B,) the ranges of the empty cell.
        self.reference = [r for r, _ in self._scan()]
        #: Per scanner, (B,) the ranges of the last :meth:`returns`.
        self.last = [r.copy() for r in self.reference]

    def _scan(self) -> list[tuple[FloatArray, npt.NDArray[np.int32]]]:
        poses = self.bodies.poses()
        return [self.bodies.scene.scan(s, poses) for s in self.scanners]

    def returns(self) -> FloatArray:
        """Scans now: the (N, 3) world points (in the scan plane) of the returns nearer
        than the reference contour by the tolerance, every scanner's."""
        out = []
        tol = self.config.tolerance
        self.last = []
        for s, angles, ref, (ranges, _) in zip(
            self.scanners, self._angles, self.reference, self._scan(), strict=True
        ):
            self.last.append(ranges)
            near = ranges < ref - tol
            if near.any():
                local = np.zeros((int(near.sum()), 3))
                local[:, 0] = ranges[near] * np.cos(angles[near])
                local[:, 1] = ranges[near] * np.sin(angles[near])
                out.append(geometry.transform_points(s.scanner_to_world, local))
        return np.concatenate(out) if out else np.zeros((0, 3))

    def elements(self, points: FloatArray) -> FloatArray:
        """(N, 7) the person elements of returns ``points`` (N, 3): vertical capsules from
        the floor to a person's height, of :attr:`ScannerConfig.radius`."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty((len(p), 7))
        out[:, 0:2], out[:, 2] = p[:, :2], 0.0
        out[:, 3:5], out[:, 5] = p[:, :2], person_height()
        out[:, 6] = self.config.radius
        return out

    def sees(self, points: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(N,) whether the last scan saw each of the (N, 3) world ``points``' places (in
        the scan plane): some scanner's beam towards it passed it, or stopped within the
        tolerance short of it. False for a place behind something or out of every fan."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(p), dtype=bool)
        cfg = self.config
        for s, ranges in zip(self.scanners, self.last, strict=True):
            local = geometry.transform_points(geometry.invert_transform(s.scanner_to_world), p)
            r = np.hypot(local[:, 0], local[:, 1])
            beam = np.round((np.arctan2(local[:, 1], local[:, 0]) - s.start) / s.step)
            inside = (beam >= 0) & (beam < s.beams) & (r <= cfg.max_range)
            b = np.clip(beam, 0, s.beams - 1).astype(np.int64)
            out |= inside & (ranges[b] >= r - cfg.tolerance)
        return out
