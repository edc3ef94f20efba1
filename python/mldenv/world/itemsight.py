"""What the arms know of the heap: the items on the table, where, and of which kind.

Two sights, by the shift's obstacle source:

- :class:`TrueSight` (``privileged``): the heap's own items on the table, each under its
  index;
- :class:`CameraSight` (``camera_labels``, ``pointnet``): a depth camera over the table
  (:data:`TABLE_CAMERA`, 320 x 240 from 1.25 m over its top: 4 to 5 mm a pixel there)
  whose cloud, cropped to the table's top, is labelled by the segmentation mask
  (``camera_labels``) or by the table's segmenter (``pointnet``:
  :func:`~mldenv.sensing.segmenter.shipped_table_segmenter`); the points labelled item
  are clustered by DBSCAN (:data:`ITEM_EPS`), and each cluster lying on the table is an
  item: at its points' centre, its top their highest, its kind from its shape (the
  second stage: a cluster whose points spread along a line longer than
  :data:`BOLT_LENGTH` is a bolt, an 8 cm shaft, else a nut, 3.6 cm across). Items are
  followed from frame to frame by their nearest detection (within :data:`TRACK_RADIUS`),
  so that an arm's claim keeps its key.

A camera can see wrong: two items touching make one cluster, a knocked item moves, a
cluster's shape can fool the second stage. The gripper is the world's (it closes on the
real item nearest the tool, if one is within its tolerance), and an item carried to the
box of a wrongly seen kind lands there: :class:`~mldenv.world.shift.ShiftMetrics` counts
it as in the wrong box.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sensing.camera import CameraConfig
from mldenv.sensing.labels import ITEM
from mldenv.sensing.pointcloud import CloudConfig, PointCloudSensor, SensorNoise
from mldenv.sim.cell import TABLE_HALF, TABLE_TOP
from mldenv.sim.items import ITEM_KINDS
from mldenv.world.heap import TABLE, TOOL_CLEARANCE, Heap

__all__ = [
    "BOLT_LENGTH",
    "ITEM_EPS",
    "TABLE_CAMERA",
    "TABLE_CROP",
    "CameraSight",
    "Sight",
    "TrueSight",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The camera over the table: looking straight down at its centre from 1.25 m over its top.
TABLE_CAMERA = CameraConfig(
    width=320,
    height=240,
    fov_y_deg=45.0,
    near=0.1,
    far=3.0,
    position=(0.0, 0.0, TABLE_TOP + 1.25),
    target=(0.0, 0.0, TABLE_TOP),
    up=(0.0, 1.0, 0.0),
)
#: What of its cloud is kept: over the table's top, up to where the arms reach into it
#: (their wrists, the items they hold, an operator's hands: what a segmenter must tell
#: from the items).
TABLE_CROP = (
    (-TABLE_HALF[0], -TABLE_HALF[1], TABLE_TOP + 0.004),
    (TABLE_HALF[0], TABLE_HALF[1], TABLE_TOP + 0.35),
)
#: An item cluster whose top is higher than this over the table is not lying on it.
ON_TABLE = 0.07
#: DBSCAN's radius (m) and least neighbours for an item's points (a pixel spans 4-5 mm).
ITEM_EPS = 0.012
ITEM_MIN_SAMPLES = 4
#: A cluster whose points spread along a line longer than this (m) is a bolt.
BOLT_LENGTH = 0.06
#: How far (m) an item may have moved between two frames and keep its key.
TRACK_RADIUS = 0.03
#: Detections within this (m, horizontally) of a tool that holds an item are that item.
HELD_RADIUS = 0.06
#: Frames an item not seen keeps its last estimate.
MEMORY = 10
#: A detection with fewer points than this share of the most its item was seen with is
#: that item in part.
WHOLE = 0.8


class Sight(ABC):
    """The items seen on the table now: their keys (K,), grip centres (K, 3), tops (K,)
    and kinds."""

    def __init__(self) -> None:
        self.keys: IntArray = np.zeros(0, np.int64)
        self.centres: FloatArray = np.zeros((0, 3))
        self.tops: FloatArray = np.zeros(0)
        self.kinds: list[str] = []

    def reset(self) -> None:
        """A new shift: nothing seen yet."""
        self.keys, self.centres = np.zeros(0, np.int64), np.zeros((0, 3))
        self.tops, self.kinds = np.zeros(0), []

    def forget(self, key: int) -> None:
        """``key`` is no longer on the table (an arm took it)."""
        keep = self.keys != key
        self.keys, self.centres, self.tops = self.keys[keep], self.centres[keep], self.tops[keep]
        self.kinds = [k for k, f in zip(self.kinds, keep, strict=True) if f]

    def index(self, key: int) -> int:
        """Where ``key`` stands in the arrays, -1 if it is not seen now."""
        hit = np.flatnonzero(self.keys == key)
        return int(hit[0]) if len(hit) else -1

    def nearest(self, xy: FloatArray, radius: float) -> int:
        """The key of the item seen nearest the point ``xy`` (2,) on the table, -1 if none
        lies within ``radius`` (m) of it."""
        if not len(self.keys):
            return -1
        d = np.linalg.norm(self.centres[:, :2] - np.asarray(xy)[:2], axis=1)
        i = int(np.argmin(d))
        return int(self.keys[i]) if d[i] <= radius else -1

    def _row(self, key: int) -> int:
        i = self.index(key)
        if i < 0:
            raise KeyError(f"key must be an item seen now, got {key} (seen: {self.keys.tolist()})")
        return i

    def grip_point(self, key: int) -> FloatArray:
        """(3,) where the tool's frame closes on ``key``: over its top by
        :data:`~mldenv.world.heap.TOOL_CLEARANCE`."""
        i = self._row(key)
        c = self.centres[i]
        out: FloatArray = np.array([c[0], c[1], self.tops[i] + TOOL_CLEARANCE])
        return out

    def centre(self, key: int) -> FloatArray:
        """(3,) the grip centre of ``key``."""
        out: FloatArray = self.centres[self._row(key)]
        return out

    def kind(self, key: int) -> str:
        return self.kinds[self._row(key)]

    @abstractmethod
    def update(self) -> None:
        """Looks again (once per control period)."""

    @abstractmethod
    def kind_held(self, item: int, key: int) -> str | None:
        """The kind the arm believes it holds, having closed on heap item ``item`` going
        for ``key``; None where it cannot tell (``key`` not seen now)."""


class TrueSight(Sight):
    """The heap's items on the table, as they are (``privileged``)."""

    def __init__(self, heap: Heap) -> None:
        super().__init__()
        self.heap = heap

    def update(self) -> None:
        heap = self.heap
        on = np.flatnonzero(heap.place == TABLE)
        self.keys = on.astype(np.int64)
        self.centres = heap.centres()[on]
        self.kinds = [heap.kinds[i] for i in on]
        self.tops = np.array([heap.grip_point(int(i))[2] - TOOL_CLEARANCE for i in on])

    def kind_held(self, item: int, key: int) -> str | None:
        return self.heap.kinds[item]


class CameraSight(Sight):
    """The items as the camera over the table sees them (see the module docstring).

    Args:
        sensor: the camera over the table as a point-cloud sensor (its crop
            :data:`TABLE_CROP`).
        labeller: each point's class from its (N, 3) world points; None: the
            segmentation mask's (``camera_labels``).
        holding: (H, 2) where the tools of the arms that hold an item are (x, y): what
            they hold is not on the table, even low over it.
    """

    def __init__(
        self,
        sensor: PointCloudSensor,
        labeller: Callable[[FloatArray], IntArray] | None,
        holding: Callable[[], FloatArray],
    ) -> None:
        super().__init__()
        self.sensor, self.labeller, self.holding = sensor, labeller, holding
        #: The last frame's (N, 3) world points and their (N,) classes, the mask's or the
        #: segmenter's: the cloud the items were found in.
        self.points: FloatArray = np.zeros((0, 3))
        self.labels: IntArray = np.zeros(0, np.int64)
        self._next = 0
        self._unseen = np.zeros(0, np.int64)
        self._best = np.zeros(0, np.int64)

    @staticmethod
    def cloud_config(noise: SensorNoise) -> CloudConfig:
        """The cloud the camera over the table keeps: every valid pixel in the crop."""
        return CloudConfig(num_points=None, lower=TABLE_CROP[0], upper=TABLE_CROP[1], noise=noise)

    def reset(self) -> None:
        super().reset()
        self.points, self.labels = np.zeros((0, 3)), np.zeros(0, np.int64)
        self._next = 0
        self._unseen = np.zeros(0, np.int64)
        self._best = np.zeros(0, np.int64)

    def forget(self, key: int) -> None:
        keep = self.keys != key
        self._unseen, self._best = self._unseen[keep], self._best[keep]
        super().forget(key)

    def update(self) -> None:
        cloud = self.sensor.capture()
        if self.labeller is None or not len(cloud.points):
            labels = cloud.labels
        else:
            labels = self.labeller(cloud.points)
        self.points, self.labels = cloud.points, labels
        centres, tops, kinds, counts = detect_items(cloud.points[labels == ITEM])
        lying = tops <= TABLE_TOP + ON_TABLE
        held = self.holding()
        if len(centres) and len(held):
            # What an arm holds hangs from its tool: not on the table.
            gap = np.linalg.norm(centres[:, None, :2] - held[None], axis=-1).min(axis=1)
            lying &= gap > HELD_RADIUS
        kinds = [k for k, f in zip(kinds, lying, strict=True) if f]
        self._track(centres[lying], tops[lying], kinds, counts[lying])

    def _track(
        self, centres: FloatArray, tops: FloatArray, kinds: list[str], counts: IntArray
    ) -> None:
        """Gives each detection the key of the item seen last nearest to it (within
        :data:`TRACK_RADIUS`, each key once), or a new one. An item seen in part (an arm
        over it hides some of it: fewer points than :data:`WHOLE` of the most it was
        seen with) keeps its estimate; one not seen keeps it for :data:`MEMORY`
        frames."""
        keys = np.full(len(centres), -1, dtype=np.int64)
        matched = np.zeros(len(self.keys), dtype=bool)
        if len(self.keys) and len(centres):
            d = np.linalg.norm(centres[:, None, :2] - self.centres[None, :, :2], axis=-1)
            for flat in np.argsort(d, axis=None):
                i, j = np.unravel_index(int(flat), d.shape)
                if d[i, j] > TRACK_RADIUS:
                    break
                if keys[i] < 0 and not matched[j]:
                    keys[i], matched[j] = self.keys[j], True
        for fresh in np.flatnonzero(keys < 0):
            keys[fresh] = self._next
            self._next += 1
        centres, tops, kinds = centres.reshape(-1, 3).copy(), tops.copy(), list(kinds)
        best = counts.copy()
        before = {int(k): m for m, k in enumerate(self.keys)}
        for n, key in enumerate(keys.tolist()):
            m = before.get(key)
            if m is None:
                continue
            best[n] = max(int(counts[n]), int(self._best[m]))
            if counts[n] < WHOLE * self._best[m]:
                centres[n], tops[n], kinds[n] = self.centres[m], self.tops[m], self.kinds[m]
        kept = np.flatnonzero(~matched & (self._unseen < MEMORY))
        self.keys = np.concatenate([keys, self.keys[kept]])
        self.centres = np.concatenate([centres, self.centres[kept]])
        self.tops = np.concatenate([tops, self.tops[kept]])
        self.kinds = [*kinds, *(self.kinds[j] for j in kept)]
        self._unseen = np.concatenate([np.zeros(len(keys), np.int64), self._unseen[kept] + 1])
        self._best = np.concatenate([best, self._best[kept]])

    def kind_held(self, item: int, key: int) -> str | None:
        i = self.index(key)
        return self.kinds[i] if i >= 0 else None


def detect_items(points: FloatArray) -> tuple[FloatArray, FloatArray, list[str], IntArray]:
    """The items in (N, 3) item-labelled points over the table: per DBSCAN cluster its
    centre (3,), top, kind (see the module docstring) and how many points it has."""
    if len(points) < ITEM_MIN_SAMPLES:
        return np.zeros((0, 3)), np.zeros(0), [], np.zeros(0, np.int64)
    labels = geometry.dbscan(points, ITEM_EPS, ITEM_MIN_SAMPLES)
    centres, tops, kinds, counts = [], [], [], []
    for c in range(int(labels.max()) + 1):
        p = points[labels == c]
        xy = p[:, :2] - p[:, :2].mean(axis=0)
        # The spread along the cluster's main axis: a bolt's 8 cm shaft, a nut's 3.6 cm.
        _, _, vt = np.linalg.svd(xy, full_matrices=False)
        along = xy @ vt[0]
        length = float(along.max() - along.min())
        kind = "bolt" if length > BOLT_LENGTH else "nut"
        top = float(p[:, 2].max())
        # The grip centre: mid-way along the main axis, at the kind's centre height.
        mid = p[:, :2].mean(axis=0) + vt[0] * (along.max() + along.min()) / 2
        shape = ITEM_KINDS[kind]
        centre = np.array([mid[0], mid[1], top - shape.top + shape.centre_height])
        centres.append(centre)
        tops.append(top)
        kinds.append(kind)
        counts.append(len(p))
    return np.array(centres).reshape(-1, 3), np.array(tops), kinds, np.array(counts, np.int64)
