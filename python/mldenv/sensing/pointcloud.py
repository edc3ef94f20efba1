"""Point clouds from the overhead depth camera, labelled with the paper's five classes.

A frame is rendered by a camera backend (:mod:`mldenv.sensing.camera`), optionally made noisy
like a real depth sensor, de-projected through the camera's own intrinsics (at the image
points the camera sampled, its ``pixel_offset``: both backends' pixel corners by default) into
the camera frame and the world, cropped (nothing hit, the floor, outside the workspace box)
and optionally downsampled to a fixed number of points. The segmentation mask gives every
kept point its ground-truth class (:mod:`mldenv.sensing.labels`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.camera import Camera
from mldenv.sensing.labels import FLOOR_CROP, NUM_CLASSES

__all__ = [
    "BodyClasses",
    "CloudConfig",
    "PointCloud",
    "PointCloudSensor",
    "SensorNoise",
    "depth_edges",
    "downsample",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_BODY_MASK = (1 << 24) - 1


@dataclass(frozen=True)
class SensorNoise:
    """Seeded depth-sensor artefacts, applied to the metric depth image before
    de-projection. All zero (the default) is an ideal sensor."""

    depth_sigma: float = 0.0
    """Standard deviation of Gaussian depth noise at 1 m, metres; it grows with z^2 as a
    structured-light sensor's does (Kinect v1: about 0.0012 to 0.003)."""
    dropout: float = 0.0
    """Fraction of pixels that return nothing, drawn independently per pixel and frame."""
    quantisation: float = 0.0
    """Depth step, metres (0: continuous)."""
    edge_dropout: float = 0.0
    """Fraction of the pixels at a depth edge that return nothing: structured-light and
    time-of-flight sensors lose returns along silhouettes (mixed pixels, shadows), where
    the person meets what stands behind them."""
    edge_threshold: float = 0.05
    """Depth jump to a 4-neighbour, metres, that makes a pixel an edge pixel."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.depth_sigma) and self.depth_sigma >= 0):
            raise ValueError(f"depth_sigma must be finite and >= 0, got {self.depth_sigma}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        if not (np.isfinite(self.quantisation) and self.quantisation >= 0):
            raise ValueError(f"quantisation must be finite and >= 0, got {self.quantisation}")
        if not 0 <= self.edge_dropout <= 1:
            raise ValueError(f"edge_dropout must be in [0, 1], got {self.edge_dropout}")
        if not (np.isfinite(self.edge_threshold) and self.edge_threshold > 0):
            raise ValueError(f"edge_threshold must be finite and > 0, got {self.edge_threshold}")

    @property
    def active(self) -> bool:
        return (
            self.depth_sigma > 0
            or self.dropout > 0
            or self.quantisation > 0
            or self.edge_dropout > 0
        )


def depth_edges(depth: FloatArray, threshold: float) -> npt.NDArray[np.bool_]:
    """(H, W) pixels whose depth differs from a 4-neighbour's by more than
    ``threshold`` metres: both sides of every silhouette."""
    edge = np.zeros(depth.shape, dtype=bool)
    rows = np.abs(np.diff(depth, axis=0)) > threshold
    cols = np.abs(np.diff(depth, axis=1)) > threshold
    edge[:-1] |= rows
    edge[1:] |= rows
    edge[:, :-1] |= cols
    edge[:, 1:] |= cols
    return edge


@dataclass(frozen=True)
class CloudConfig:
    """What a frame's cloud keeps."""

    num_points: int | None = None
    """Points per cloud after uniform downsampling (the original used 18,000); None keeps
    every valid pixel. A frame with fewer valid points repeats some (drawn uniformly), so
    every cloud has exactly ``num_points``: PointNet's max-pool is blind to repeats."""
    lower: tuple[float, float, float] = (-3.0, -3.0, FLOOR_CROP)
    """Lower corner of the kept workspace box, world metres; its z crops the floor."""
    upper: tuple[float, float, float] = (3.0, 3.0, 2.5)
    noise: SensorNoise = SensorNoise()

    def __post_init__(self) -> None:
        if self.num_points is not None and self.num_points < 1:
            raise ValueError(f"num_points must be >= 1 or None, got {self.num_points}")
        if len(self.lower) != 3 or len(self.upper) != 3:
            raise ValueError("lower and upper must be (x, y, z) corners")
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"need lower < upper per axis, got {self.lower}, {self.upper}")


@dataclass
class PointCloud:
    """One labelled frame."""

    points: FloatArray
    """(N, 3) world coordinates, metres."""
    camera_points: FloatArray
    """(N, 3) camera-frame coordinates: x right, y down, z along the optical axis."""
    labels: IntArray
    """(N,) ground-truth class (:data:`mldenv.sensing.labels.CLASSES`) from the segmentation mask;
    -1 for a point on no classed body (the floor lifted above the crop by noise)."""
    pixels: IntArray
    """(N,) flat index (row * width + column) of the pixel each point came from."""


def downsample(count: int, n: int, rng: np.random.Generator) -> IntArray:
    """Indices of ``n`` of ``count`` points drawn uniformly without replacement; when
    ``count < n``, every point once and ``n - count`` of them again."""
    if count < 1 or n < 1:
        raise ValueError(f"need count >= 1 and n >= 1, got {count} and {n}")
    if count >= n:
        return rng.choice(count, size=n, replace=False)
    return np.concatenate([np.arange(count), rng.integers(count, size=n - count)])


class BodyClasses:
    """Maps PyBullet's segmentation values (``body + ((link + 1) << 24)``) to classes.

    Args:
        bodies: (body id, class) pairs; a body not named has no class (-1).
        links: (body id, link index, class) triples overriding the body's class for one
            link (the items the arms hold are links of the arms).
    """

    def __init__(
        self, bodies: Iterable[tuple[int, int]], links: Iterable[tuple[int, int, int]] = ()
    ) -> None:
        bodies, self._links = list(bodies), list(links)
        for _, cls in bodies + [(b, c) for b, _, c in self._links]:
            if not 0 <= cls < NUM_CLASSES:
                raise ValueError(f"class must be in [0, {NUM_CLASSES}), got {cls}")
        size = 1 + max([b for b, _ in bodies] + [b for b, _, _ in self._links] + [0])
        self._table = np.full(size, -1, dtype=np.int64)
        for body, cls in bodies:
            self._table[body] = cls

    def __call__(self, seg: npt.ArrayLike) -> IntArray:
        """Class per mask value (any shape); -1 where nothing or an unclassed body was hit."""
        s = np.asarray(seg, dtype=np.int64)
        body, link = s & _BODY_MASK, (s >> 24) - 1
        hit = (s >= 0) & (body < len(self._table))
        out = np.full(s.shape, -1, dtype=np.int64)
        out[hit] = self._table[body[hit]]
        for b, lk, cls in self._links:
            out[hit & (body == b) & (link == lk)] = cls
        return out


class PointCloudSensor:
    """Turns the camera's frames into labelled clouds (see the module docstring).

    Args:
        camera: the cell's camera.
        classes: the body-to-class map of the cell.
        config: cropping, downsampling and noise.
        seed: seeds the noise and the downsampling (:meth:`seed` reseeds).
    """

    def __init__(
        self,
        camera: Camera,
        classes: BodyClasses,
        config: CloudConfig | None = None,
        seed: int | None = None,
    ) -> None:
        self.camera = camera
        self.classes = classes
        self.config = config or CloudConfig()
        self.rng = np.random.default_rng(seed)
        self._far = camera.config.far * (1.0 - 1e-5)
        #: (H, W) the depth of the last frame made into a cloud, as the sensor returned it
        #: (inf: no return); None before the first.
        self.last_depth: FloatArray | None = None

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def _noisy(self, depth: FloatArray) -> FloatArray:
        noise = self.config.noise
        z = depth
        if noise.depth_sigma > 0:
            z = z + noise.depth_sigma * z * z * self.rng.standard_normal(z.shape)
        if noise.quantisation > 0:
            z = np.round(z / noise.quantisation) * noise.quantisation
        if noise.dropout > 0:
            z = np.where(self.rng.random(z.shape) < noise.dropout, np.inf, z)
        if noise.edge_dropout > 0:
            # Edges of the scene itself, not of the noise added above.
            lost = depth_edges(depth, noise.edge_threshold)
            lost &= self.rng.random(z.shape) < noise.edge_dropout
            z = np.where(lost, np.inf, z)
        return z

    def capture(self) -> PointCloud:
        """Renders a frame and returns its cloud."""
        depth, seg = self.camera.capture()
        return self.cloud(depth, seg)

    def cloud(self, depth: npt.ArrayLike, seg: npt.ArrayLike) -> PointCloud:
        """The cloud of a rendered frame: ``depth`` (H, W) metres along the optical axis
        and ``seg`` (H, W) PyBullet's mask."""
        cfg = self.camera.config
        d = np.asarray(depth, dtype=np.float64)
        s = np.asarray(seg)
        if d.shape != (cfg.height, cfg.width) or s.shape != d.shape:
            raise ValueError(
                f"depth and seg must have shape {(cfg.height, cfg.width)}, "
                f"got {d.shape} and {s.shape}"
            )
        # Pixels at the far plane saw nothing; the mask is not consulted, as a real sensor
        # has none. The camera's pixel offset is read per frame: it may change between
        # captures.
        self.last_depth = self._noisy(d) if self.config.noise.active else d
        pix, cam, world = geometry.deproject(
            self.last_depth,
            cfg.intrinsics,
            self.camera.camera_to_world,
            self._far,
            self.config.lower,
            self.config.upper,
            self.camera.pixel_offset,
        )
        n = self.config.num_points
        if n is not None and len(pix) > 0:
            idx = downsample(len(pix), n, self.rng)
            pix, cam, world = pix[idx], cam[idx], world[idx]
        labels = self.classes(s.reshape(-1)[pix])
        return PointCloud(world, cam, labels, pix.astype(np.int64))

    def sees(self, points: npt.ArrayLike, tolerance: float = 0.05) -> npt.NDArray[np.bool_]:
        """(N,) whether the last frame saw each of the (N, 3) world ``points``' places:
        the point is in view and its pixel returned a depth no nearer than the point's
        own less ``tolerance`` metres (its place was seen, or seen through). False for a
        point behind something (occluded), out of view, or whose pixel returned nothing."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.last_depth is None:
            return np.zeros(len(p), dtype=bool)
        cfg = self.camera.config
        cam = geometry.transform_points(geometry.invert_transform(self.camera.camera_to_world), p)
        z = cam[:, 2]
        fx, fy, cx, cy = cfg.intrinsics
        ox, oy = self.camera.pixel_offset
        with np.errstate(divide="ignore", invalid="ignore"):
            col = np.floor(fx * cam[:, 0] / z + cx - ox + 0.5)
            row = np.floor(fy * cam[:, 1] / z + cy - oy + 0.5)
        inside = (z > cfg.near) & (col >= 0) & (col < cfg.width) & (row >= 0) & (row < cfg.height)
        out = np.zeros(len(p), dtype=bool)
        r, c = row[inside].astype(np.int64), col[inside].astype(np.int64)
        seen = self.last_depth[r, c]
        out[inside] = (seen < self._far) & (seen >= z[inside] - tolerance)
        return out
