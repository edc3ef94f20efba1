"""Type stubs of the native core; its only user is :mod:`mldenv.geometry`."""

from collections.abc import Sequence
from typing import Any, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "CellField",
    "KinematicCells",
    "PinholeCamera",
    "PlanarScanner",
    "RayScene",
    "SeparationMonitor",
    "__version__",
    "body_distances",
    "dbscan",
    "deproject",
    "invert_transform",
    "matrix_to_pose",
    "nearest_points",
    "obstacle_features",
    "piecewise_reward",
    "piecewise_reward_batch",
    "point_capsule_distance",
    "point_segment_distance",
    "pose_to_matrix",
    "poses_to_matrices",
    "render_depth",
    "sample_link",
    "sample_links",
    "transform_points",
    "world_to_base",
]

__version__: str

_F = npt.NDArray[np.float64]
_I = npt.NDArray[np.int64]

def dbscan(points: npt.ArrayLike, eps: float, min_samples: int) -> _I: ...
def deproject(
    depth: npt.ArrayLike,
    intrinsics: npt.ArrayLike,
    camera_to_world: npt.ArrayLike,
    max_depth: float,
    lower: npt.ArrayLike,
    upper: npt.ArrayLike,
    pixel_offset: npt.ArrayLike | None = None,
) -> tuple[_I, _F, _F]: ...

@final
class KinematicCells:
    def __new__(
        cls, arms: Any, fixtures: Any, body: Any, cells: int, people: int
    ) -> KinematicCells: ...
    def __len__(self) -> int: ...
    @property
    def dof(self) -> int: ...
    @property
    def people(self) -> int: ...
    def set_angles(self, cell: int, arm: int, q: npt.ArrayLike) -> None: ...
    def set_time(self, cell: int, t: float) -> None: ...
    def set_walk(self, cell: int, slot: int, walk: Any) -> None: ...
    def angles(self) -> _F: ...
    def times(self) -> _F: ...
    def link_poses(self, arm: int) -> _F: ...
    def link_positions(self, arm: int, links: npt.ArrayLike) -> _F: ...
    def people_poses(self) -> tuple[_F, npt.NDArray[np.bool_]]: ...
    def gaps(self) -> _F: ...
    def person_gaps(self) -> _F: ...
    def advance(
        self, qdot: npt.ArrayLike, duration: float, ticks: int
    ) -> tuple[npt.NDArray[np.int64], _F, npt.NDArray[np.int64]]: ...

@final
class CellField:
    def __new__(cls, arms: Any, fixtures: Any) -> CellField: ...
    @property
    def dof(self) -> int: ...
    @property
    def arms(self) -> int: ...
    @property
    def groups(self) -> int: ...
    def distances(self, q: npt.ArrayLike, points: npt.ArrayLike) -> npt.NDArray[np.float64]: ...

@final
class SeparationMonitor:
    def __new__(
        cls,
        arms: Any,
        reaction_time: float,
        stopping_time: float,
        intrusion: float,
        person_uncertainty: float,
        robot_uncertainty: float,
    ) -> SeparationMonitor: ...
    def __len__(self) -> int: ...
    @property
    def dof(self) -> int: ...
    def capsules(self, arm: int, q: npt.ArrayLike) -> _F: ...
    def verdicts(
        self,
        q: npt.ArrayLike,
        qdot: npt.ArrayLike,
        people: npt.ArrayLike,
        speeds: npt.ArrayLike,
        counts: npt.ArrayLike,
        current: npt.ArrayLike | None = None,
        still: float = 0.0,
        body: npt.ArrayLike | None = None,
    ) -> tuple[_F, npt.NDArray[np.bool_], npt.NDArray[np.bool_], _F, _F]: ...

@final
class PinholeCamera:
    def __new__(
        cls,
        width: int,
        height: int,
        intrinsics: npt.ArrayLike,
        camera_to_world: npt.ArrayLike,
        near: float,
        far: float,
        pixel_offset: npt.ArrayLike | None = None,
    ) -> PinholeCamera: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def intrinsics(self) -> tuple[float, float, float, float]: ...
    @property
    def camera_to_world(self) -> _F: ...
    @property
    def near(self) -> float: ...
    @property
    def far(self) -> float: ...
    @property
    def pixel_offset(self) -> tuple[float, float]: ...
    def with_pixel_offset(self, pixel_offset: npt.ArrayLike) -> PinholeCamera: ...

def render_depth(
    camera: PinholeCamera,
    kinds: npt.ArrayLike,
    params: npt.ArrayLike,
    poses: npt.ArrayLike,
    seg_ids: npt.ArrayLike,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]: ...

@final
class RayScene:
    def __new__(
        cls,
        kinds: npt.ArrayLike,
        params: npt.ArrayLike,
        local_poses: npt.ArrayLike,
        frame_of: npt.ArrayLike,
        seg_ids: npt.ArrayLike,
        frames: int,
    ) -> RayScene: ...
    def __len__(self) -> int: ...
    @property
    def frames(self) -> int: ...
    def render(
        self, camera: PinholeCamera, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]: ...
    def scan(
        self, scanner: PlanarScanner, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> tuple[_F, npt.NDArray[np.int32]]: ...

@final
class PlanarScanner:
    def __new__(
        cls,
        scanner_to_world: npt.ArrayLike,
        start: float,
        step: float,
        beams: int,
        min_range: float,
        max_range: float,
    ) -> PlanarScanner: ...
    @property
    def scanner_to_world(self) -> _F: ...
    @property
    def beams(self) -> int: ...
    @property
    def start(self) -> float: ...
    @property
    def step(self) -> float: ...
    @property
    def min_range(self) -> float: ...
    @property
    def max_range(self) -> float: ...

def sample_link(start: npt.ArrayLike, end: npt.ArrayLike, n: int = 100) -> _F: ...
def sample_links(starts: npt.ArrayLike, ends: npt.ArrayLike, n: int = 100) -> _F: ...
def nearest_points(
    cloud: npt.ArrayLike, queries: npt.ArrayLike, labels: npt.ArrayLike | None = None
) -> tuple[_F, _F, _I]: ...
def point_segment_distance(points: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike) -> _F: ...
def point_capsule_distance(
    points: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike, radius: float
) -> _F: ...
def body_distances(poses: npt.ArrayLike, points: npt.ArrayLike, capsules: npt.ArrayLike) -> _F: ...
def transform_points(transform: npt.ArrayLike, points: npt.ArrayLike) -> _F: ...
def pose_to_matrix(position: npt.ArrayLike, quaternion: npt.ArrayLike) -> _F: ...
def poses_to_matrices(positions: npt.ArrayLike, quaternions: npt.ArrayLike) -> _F: ...
def matrix_to_pose(transform: npt.ArrayLike) -> tuple[_F, _F]: ...
def invert_transform(transform: npt.ArrayLike) -> _F: ...
def world_to_base(
    points: npt.ArrayLike, base_position: npt.ArrayLike, base_orientation: npt.ArrayLike
) -> _F: ...
def piecewise_reward(
    d_goal: float,
    joint_distances: npt.ArrayLike,
    weights: Sequence[float],
    safety_radius: float,
    l1: float,
    l2: float,
) -> tuple[float, int]: ...
def piecewise_reward_batch(
    d_goal: npt.ArrayLike,
    joint_distances: npt.ArrayLike,
    weights: Sequence[float],
    safety_radius: float,
    l1: float,
    l2: float,
) -> tuple[_F, npt.NDArray[np.uint8]]: ...
def obstacle_features(
    joints: npt.ArrayLike,
    base_transforms: npt.ArrayLike,
    cloud: npt.ArrayLike,
    labels: npt.ArrayLike,
    offsets: npt.ArrayLike | None,
    mate_links: npt.ArrayLike,
    k_max: int,
    weights: Sequence[float],
    pad_value: float,
) -> dict[str, Any]: ...
