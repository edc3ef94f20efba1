"""Geometry of the MLDEnv obstacle pipeline, computed by mldenv's Rust core.

This module is the only importer of :mod:`mldenv._core`. Every function accepts any real
array-like of the right shape (float32 or float64, C- or Fortran-ordered, views, lists);
a wrong shape, a NaN or inf, or an out-of-range parameter raises :class:`ValueError`
naming the argument. Heavy work runs with the GIL released. Distances are in metres.

Why this module is long: it is the whole typed face of the native core, one documented
wrapper per kernel, kept in one place so that nothing else imports :mod:`mldenv._core`.

Layer 0: imports only :mod:`mldenv._core`.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from mldenv import _core

__all__ = [
    "CONTACT_KINDS",
    "DEFAULT_LINK_SAMPLES",
    "DEFAULT_REWARD_WEIGHTS",
    "STOP_GAP",
    "ArmModel",
    "CellField",
    "KinematicCells",
    "ObstacleFeatures",
    "PinholeCamera",
    "PrimitiveKind",
    "RayScene",
    "RewardCase",
    "SeparationMonitor",
    "Solid",
    "Verdicts",
    "axis_frame",
    "body_distances",
    "dbscan",
    "deproject",
    "invert_transform",
    "matrix_to_pose",
    "nearest_points",
    "nearest_points_per_cluster",
    "obstacle_features",
    "obstacle_features_batch",
    "piecewise_reward",
    "piecewise_reward_batch",
    "piecewise_reward_case",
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

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Samples per mate link in the paper.
DEFAULT_LINK_SAMPLES = 100
#: The original code's weights of the 4 joint distances in ``D_min``.
DEFAULT_REWARD_WEIGHTS: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)


def axis_frame(axis: ArrayLike) -> FloatArray:
    """(3, 3) orthonormal rows ``u, v, w``: ``u`` along ``axis`` (3,), ``v`` and ``w``
    spanning the plane across it (a capsule's cross-section).

    Raises:
        ValueError: ``axis`` not 3 finite values of non-zero length.
    """
    try:
        a = np.asarray(axis, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"axis must be 3 real numbers: {e}") from None
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if not (np.isfinite(norm) and norm > 0.0):
        raise ValueError(f"axis must be 3 finite values of non-zero length, got {axis!r}")
    u = a / norm
    # Crossing with the coordinate axis least aligned with u keeps v well conditioned.
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(u, helper)
    v /= np.linalg.norm(v)
    return np.stack([u, v, np.cross(u, v)])


class RewardCase(enum.IntEnum):
    """Which branch of the paper's Eq. 1 produced a reward."""

    GOAL = 0
    """The tool is within ``l2`` of its goal: reward 2."""
    UNSAFE = 1
    """An obstacle lies strictly inside a joint's safety sphere: ``2 D_min - l1 - d/2``."""
    FREE = 2
    """Neither: ``-d/2``."""


def dbscan(points: ArrayLike, eps: float, min_samples: int) -> IntArray:
    """DBSCAN with exactly scikit-learn's semantics, on a parallel spatial grid.

    Args:
        points: (N, 3) coordinates, metres.
        eps: neighbourhood radius, > 0; ``|p - q| <= eps`` makes neighbours.
        min_samples: neighbours (the point itself included) that make a core point, >= 1.

    Returns:
        (N,) int64 labels: -1 for noise, ``0..K-1`` for clusters, numbered and assigned as
        ``sklearn.cluster.DBSCAN(eps=eps, min_samples=min_samples).fit_predict`` does, with
        distances summed coordinate by coordinate as its KD-tree sums them. (For inputs of
        11 points or fewer scikit-learn's default search switches to the expanded formula
        ``|x|^2 - 2 x.y + |y|^2``, which can round a pair at exactly ``eps`` the other way.)

    Raises:
        ValueError: points not (N, 3), not finite or beyond 1e150 m; ``eps`` not finite
            and > 0, or so small against the cloud's extent that the grid would need more
            than 2^50 cells per axis; ``min_samples < 1``.
    """
    return _core.dbscan(points, eps, min_samples)


def deproject(
    depth: ArrayLike,
    intrinsics: ArrayLike,
    camera_to_world: ArrayLike,
    max_depth: float,
    lower: ArrayLike,
    upper: ArrayLike,
    pixel_offset: ArrayLike = (0.5, 0.5),
) -> tuple[IntArray, FloatArray, FloatArray]:
    """A depth image as a cropped point cloud, in one pass.

    Args:
        depth: (H, W) metres along the optical axis; values that are not finite, not
            positive or not below ``max_depth`` are pixels without a return.
        intrinsics: (fx, fy, cx, cy) in pixels.
        camera_to_world: (4, 4) pose of the camera frame (x right, y down, z forward).
        lower, upper: (3,) corners of the kept world box (inclusive).
        pixel_offset: (2,) where in its pixel the camera sampled: pixel (row, col) is
            de-projected at image coordinates ``(col + ox, row + oy)``; ``(0.5, 0.5)`` the
            centre, ``(0, 1)`` the bottom-left corner (TinyRenderer's and the Rust
            camera's default, :data:`mldenv.camera.TINYRENDERER_PIXEL_OFFSET`).

    Returns:
        Flat pixel indices ``row * W + col`` (N,), camera-frame points (N, 3) and world
        points (N, 3), in pixel order.
    """
    return _core.deproject(
        depth, intrinsics, camera_to_world, max_depth, lower, upper, pixel_offset
    )


class PrimitiveKind(enum.IntEnum):
    """The solids :func:`render_depth` draws, each in its own frame, with its row of
    ``params``. Capsules and cylinders run along the local z axis (PyBullet's convention)."""

    PLANE = 0
    """The plane ``z = 0``, seen from both sides; ``params`` unused."""
    BOX = 1
    """``params`` = half extents ``(hx, hy, hz)``."""
    SPHERE = 2
    """``params`` = ``(radius, -, -)``."""
    CAPSULE = 3
    """``params`` = ``(radius, half_height, -)``: hemispheres of ``radius`` capping a
    cylinder from ``z = -half_height`` to ``+half_height`` (PyBullet's ``height`` is the
    cylinder part alone, ``2 * half_height``)."""
    CYLINDER = 4
    """``params`` = ``(radius, half_height, -)``, flat caps at ``z = +-half_height``."""


class PinholeCamera:
    """A pinhole camera for :func:`render_depth` and :meth:`RayScene.render`, checked once
    when it is made.

    Args:
        width, height: image size, pixels, >= 1.
        intrinsics: (fx, fy, cx, cy) in pixels, fx and fy > 0.
        camera_to_world: (4, 4) pose of the camera frame (x right, y down, z forward).
        near, far: clip planes, metres along the optical axis, ``0 < near < far``.
        pixel_offset: (2,) where in its pixel each ray passes: pixel (row, col) looks
            through image point ``(col + ox, row + oy)``; (0.5, 0.5) is the pixel's centre,
            as :func:`deproject` assumes.

    Raises:
        ValueError: a wrong shape, a NaN or inf, a size < 1, intrinsics or clip planes out
            of range, or a pose that is not rigid, naming the argument.
    """

    __slots__ = ("_camera",)

    def __init__(
        self,
        width: int,
        height: int,
        intrinsics: ArrayLike,
        camera_to_world: ArrayLike,
        near: float,
        far: float,
        pixel_offset: ArrayLike = (0.5, 0.5),
    ) -> None:
        self._camera = _core.PinholeCamera(
            width, height, intrinsics, camera_to_world, near, far, pixel_offset
        )

    @property
    def width(self) -> int:
        return self._camera.width

    @property
    def height(self) -> int:
        return self._camera.height

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy), pixels."""
        return self._camera.intrinsics

    @property
    def camera_to_world(self) -> FloatArray:
        """(4, 4) pose of the camera frame in the world."""
        return self._camera.camera_to_world

    @property
    def near(self) -> float:
        return self._camera.near

    @property
    def far(self) -> float:
        return self._camera.far

    @property
    def pixel_offset(self) -> tuple[float, float]:
        return self._camera.pixel_offset

    def with_pixel_offset(self, pixel_offset: ArrayLike) -> PinholeCamera:
        """The same camera with its rays through another point of each pixel."""
        out = object.__new__(PinholeCamera)
        out._camera = self._camera.with_pixel_offset(pixel_offset)
        return out


def _native_camera(camera: PinholeCamera) -> _core.PinholeCamera:
    if not isinstance(camera, PinholeCamera):
        raise TypeError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    return camera._camera


class RayScene:
    """P primitives fixed to F moving frames (bodies and links), checked once; each
    :meth:`render` then reads only the frames' poses, as a camera does once per frame.

    Args:
        kinds, params, seg_ids: as for :func:`render_depth`.
        local_poses: (P, 4, 4) rigid pose of each primitive in its frame.
        frame_of: (P,) integer index of each primitive's frame, in ``[0, frames)``.
        frames: F, the number of frames.

    Raises:
        ValueError: as :func:`render_depth` for the primitives, or a ``frame_of`` entry
            outside ``[0, frames)``, naming the argument.
    """

    __slots__ = ("_scene",)

    def __init__(
        self,
        kinds: ArrayLike,
        params: ArrayLike,
        local_poses: ArrayLike,
        frame_of: ArrayLike,
        seg_ids: ArrayLike,
        frames: int,
    ) -> None:
        self._scene = _core.RayScene(kinds, params, local_poses, frame_of, seg_ids, frames)

    def __len__(self) -> int:
        """P, the number of primitives."""
        return len(self._scene)

    @property
    def frames(self) -> int:
        """F, the number of frames :meth:`render` takes a pose for."""
        return self._scene.frames

    def render(
        self, camera: PinholeCamera, poses: Sequence[tuple[Sequence[float], Sequence[float]]]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
        """:func:`render_depth` of the primitives, frame ``f`` at ``poses[f]``.

        Args:
            camera: the camera.
            poses: F PyBullet poses ``(position (3,), quaternion [x, y, z, w] (4,))``, as
                ``getBasePositionAndOrientation`` returns them (quaternions normalised
                here). Tuples are read item by item, faster than any array conversion.

        Raises:
            ValueError: not F poses, a NaN or inf, or a zero quaternion, naming the
                argument.
            TypeError: ``camera`` is not a :class:`PinholeCamera`.
        """
        return self._scene.render(_native_camera(camera), poses)


#: The kinds of obstacle :class:`KinematicCells` counts contacts with, in its order.
CONTACT_KINDS = ("arm_table", "arm_fixture", "arm_arm", "arm_person")
#: Gap, metres, at which a kinematic arm's own motion stops it, and within which two solids
#: count as touching.
STOP_GAP = 1e-3


class Solid(NamedTuple):
    """A collision solid in its own frame: ``"capsule"`` (params: radius, half height of
    the cylinder along local z, -), ``"box"`` (half extents; ``margin`` rounds its edges
    and corners inside them), ``"ball"`` (radius, -, -) or ``"convex"`` (the hull of
    ``vertices`` (V, 3) grown by ``margin``; params unused). PyBullet keeps a box's
    collision margin inside its extents and grows a hull by its margin."""

    kind: str
    params: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vertices: FloatArray | None = None
    margin: float = 0.0


class ArmModel(NamedTuple):
    """A fixed-base arm in PyBullet's link order: link ``j`` is the child of joint ``j``.

    Attributes:
        base: (4, 4) the base's URDF frame in the world.
        parents: (J,) each link's parent link, -1 for the base.
        origins: (J, 4, 4) each joint's frame in its parent link's frame (URDF origins).
        axes: (J, 3) each joint's axis in its frame; zero for a fixed joint.
        actuated: (D,) the joint each joint angle turns.
        lower, upper: (D,) joint limits, rad.
        parts: ``(link, local (4, 4), solid)`` per collision solid, ``link`` -1 for the
            base, ``local`` the solid's frame in the link's URDF frame.
    """

    base: FloatArray
    parents: IntArray
    origins: FloatArray
    axes: FloatArray
    actuated: IntArray
    lower: FloatArray
    upper: FloatArray
    parts: Sequence[tuple[int, FloatArray, Solid]]


def _solid_args(
    s: Solid,
) -> tuple[str, tuple[float, float, float], FloatArray | None, float]:
    return s.kind, s.params, s.vertices, s.margin


def _arm_args(a: ArmModel) -> tuple[object, ...]:
    parts = [(link, local, *_solid_args(solid)) for link, local, solid in a.parts]
    return (a.base, a.parents, a.origins, a.axes, a.actuated, a.lower, a.upper, parts)


class KinematicCells:
    """N cells of one model stepped without a physics engine, in Rust: two arms following
    their commanded joint velocities exactly (held at their limits), people following
    their walks, every contact found by conservative advancement, and an arm's protective
    stop at :data:`STOP_GAP` from whatever its own motion would touch.

    Args:
        arms: the two arms (:class:`ArmModel`), with as many joint angles each.
        fixtures: ``(table, pose (4, 4), solid)`` per solid fixed to the world; contacts
            with ``table`` ones count as ``arm_table``, with the others as ``arm_fixture``.
        body: ``(local (4, 4), solid)`` per solid of a person's body in its frame.
        cells: N.
        people: person slots per cell (:meth:`set_walk`).

    Raises:
        ValueError: a wrong shape, a NaN or inf, a non-positive dimension, a parent that
            is not an earlier link, limits out of order, naming the argument and where.
    """

    __slots__ = ("_cells",)

    def __init__(
        self,
        arms: Sequence[ArmModel],
        fixtures: Sequence[tuple[bool, ArrayLike, Solid]],
        body: Sequence[tuple[ArrayLike, Solid]],
        cells: int = 1,
        people: int = 0,
    ) -> None:
        arm_args = [_arm_args(a) for a in arms]
        fixture_args = [(table, pose, *_solid_args(solid)) for table, pose, solid in fixtures]
        body_args = [(local, *_solid_args(solid)) for local, solid in body]
        self._cells = _core.KinematicCells(arm_args, fixture_args, body_args, cells, people)

    def __len__(self) -> int:
        """N, the number of cells."""
        return len(self._cells)

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._cells.dof

    @property
    def people(self) -> int:
        """Person slots per cell."""
        return self._cells.people

    def set_angles(self, cell: int, arm: int, q: ArrayLike) -> None:
        """Puts arm ``arm`` (0 or 1) of cell ``cell`` at angles ``q`` (D,), within its
        limits."""
        self._cells.set_angles(cell, arm, q)

    def set_time(self, cell: int, t: float) -> None:
        """Sets cell ``cell``'s world clock, seconds."""
        self._cells.set_time(cell, t)

    def set_walk(
        self,
        cell: int,
        slot: int,
        walk: tuple[tuple[float, float], tuple[float, float], float, float, float, float] | None,
    ) -> None:
        """Gives person ``slot`` of cell ``cell`` a walk ``(start, end, speed, pause,
        delay, begins)`` on the world clock (as :class:`mldenv.sim.people.Walk` has it,
        begun at world time ``begins``), or None for no one."""
        self._cells.set_walk(cell, slot, walk)

    def angles(self) -> FloatArray:
        """(N, 2, D) joint angles."""
        return self._cells.angles()

    def times(self) -> FloatArray:
        """(N,) world clocks."""
        return self._cells.times()

    def link_poses(self, arm: int) -> FloatArray:
        """(N, J, 4, 4) world frames of arm ``arm``'s links (URDF frames)."""
        return self._cells.link_poses(arm)

    def link_positions(self, arm: int, links: ArrayLike) -> FloatArray:
        """(N, L, 3) world positions of arm ``arm``'s links ``links`` (L,)."""
        return self._cells.link_positions(arm, links)

    def people_poses(self) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """(N, P, 4, 4) each person's body frame now and (N, P) whether they are in."""
        return self._cells.people_poses()

    def gaps(self) -> FloatArray:
        """(N, 2, 4) gaps from each arm to each kind of :data:`CONTACT_KINDS` (infinite
        where there is none), metres; negative where solids overlap."""
        return self._cells.gaps()

    def person_gaps(self) -> FloatArray:
        """(N, 2, P) gaps from each arm to each person slot (infinite where nobody is in
        the scene), metres: the true separations, measured on the bodies' solids."""
        return self._cells.person_gaps()

    def advance(
        self, qdot: ArrayLike, duration: float, ticks: int
    ) -> tuple[IntArray, FloatArray, IntArray]:
        """Every cell on by ``duration`` seconds at joint velocities ``qdot`` (N, 2, D),
        rad/s, on rayon's threads with the GIL released.

        Returns:
            ``(contacts (N, 2, 4), stop_time (N, 2), stop_kind (N, 2))``: ticks of the
            ``ticks``-step grid each arm spent touching each kind of
            :data:`CONTACT_KINDS`; when its protective stop engaged (seconds into the
            period, NaN if it did not) and the kind that stopped it (-1 if none).
        """
        return self._cells.advance(qdot, duration, ticks)


class Verdicts(NamedTuple):
    """A :class:`SeparationMonitor`'s verdicts on N commands of each of its A arms."""

    scale: FloatArray
    """(N, A) the largest scale in [0, 1] of each command that keeps every person element
    beyond the protective separation distance."""
    stop: npt.NDArray[np.bool_]
    """(N, A) a protective stop of a moving command: no scale keeps the distance
    (``scale`` is 0)."""
    intervened: npt.NDArray[np.bool_]
    """(N, A) a moving command slowed or stopped (``scale`` under 1)."""
    separation: FloatArray
    """(N, A) the smallest gap from a solid the command moves to a person element, metres
    (infinite when none)."""
    protective: FloatArray
    """(N, A) the protective separation distance S_p of the pair that sets the verdict (at
    the granted scale), metres; 0 where no pair counts."""


class CellField:
    """How far points lie from a cell's known bodies, in Rust: each point's signed distance
    to each of A arms' surfaces at given joint angles (the capsules that hold the arm's
    solids: exact for capsule links, the tight capsule about a hull), then to each of G
    groups of solids fixed in the cell (boxes exactly, other solids by their holding
    capsule). What a segmenter that knows the cell reads: camera points on an arm or a
    fixture lie on its surface (through a renderer's polygons, just inside), a person
    beside it outside.

    Args:
        arms: the arms (:class:`ArmModel`), with as many joint angles each.
        fixtures: ``(group, pose (4, 4), solid)`` per fixed solid, the groups numbered
            ``0 .. G-1`` without gaps.

    Raises:
        ValueError: a bad model or solid (as :class:`KinematicCells`), no arm, arms with
            different numbers of joint angles, or a group without a solid.
    """

    __slots__ = ("_field",)

    def __init__(
        self, arms: Sequence[ArmModel], fixtures: Sequence[tuple[int, ArrayLike, Solid]] = ()
    ) -> None:
        self._field = _core.CellField(
            [_arm_args(a) for a in arms],
            [(group, pose, *_solid_args(solid)) for group, pose, solid in fixtures],
        )

    @property
    def arms(self) -> int:
        """A, the number of arms."""
        return self._field.arms

    @property
    def groups(self) -> int:
        """G, the number of groups of fixed solids."""
        return self._field.groups

    @property
    def channels(self) -> int:
        """A + G: the distances per point."""
        return self._field.arms + self._field.groups

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._field.dof

    def distances(self, q: ArrayLike, points: ArrayLike) -> FloatArray:
        """Signed distances, metres, negative inside (the GIL released; on rayon's threads
        from 8,192 points on).

        Args:
            q: (A, D) the arms' joint angles, rad (outside the limits too: a distance is
                defined in every pose); or (B, A, D), one set per cloud.
            points: (N, 3) world points; or (B, N, 3), B clouds.

        Returns:
            (N, A + G), or (B, N, A + G): each point's distance to each arm's surface,
            then to each group's.
        """
        return self._field.distances(q, points)


class SeparationMonitor:
    """Speed and separation monitoring (ISO/TS 15066) of A arms, in Rust: for a command
    (joint angles and velocities) and the people about (capsules or points, each with the
    speed it may approach at), the largest scale of the command that keeps
    ``S_p = v_h (T_r + T_s) + S_r + S_s + C + Z_d + Z_r`` between every solid the command
    moves and every person element, or a protective stop.

    The arm's travel is bounded per solid (the capsule that holds it) in every direction,
    over the held command (``reaction_time``) and a brake to rest at constant deceleration
    (``stopping_time``); the bound holds over the whole motion, not only at its start (a
    property test runs scaled commands against people walking at the arm and finds no
    gap under ``C + Z_d + Z_r``).

    Args:
        arms: the arms (:class:`ArmModel`), with as many joint angles each.
        reaction_time: T_r, seconds (> 0): how long a command holds.
        stopping_time: T_s, seconds: braking to rest from full speed.
        intrusion: C, metres. person_uncertainty: Z_d. robot_uncertainty: Z_r.

    Raises:
        ValueError: a bad model (as :class:`KinematicCells`), a non-positive reaction time,
            a negative or non-finite margin, naming it.
    """

    __slots__ = ("_monitor",)

    def __init__(
        self,
        arms: Sequence[ArmModel],
        reaction_time: float,
        stopping_time: float,
        intrusion: float,
        person_uncertainty: float = 0.0,
        robot_uncertainty: float = 0.0,
    ) -> None:
        self._monitor = _core.SeparationMonitor(
            [_arm_args(a) for a in arms],
            reaction_time,
            stopping_time,
            intrusion,
            person_uncertainty,
            robot_uncertainty,
        )

    def __len__(self) -> int:
        """A, the number of arms."""
        return len(self._monitor)

    @property
    def dof(self) -> int:
        """Joint angles per arm."""
        return self._monitor.dof

    def capsules(self, arm: int, q: ArrayLike) -> FloatArray:
        """(P, 7) the capsule holding each of arm ``arm``'s solids at joint angles ``q``
        (D,): rows ``[ax, ay, az, bx, by, bz, radius]`` in the world."""
        return self._monitor.capsules(arm, q)

    def verdicts(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        people: ArrayLike,
        speeds: ArrayLike,
        counts: ArrayLike,
        current: ArrayLike | None = None,
        still: float = 0.0,
        body: ArrayLike | None = None,
    ) -> Verdicts:
        """Verdicts on N commands of every arm at once (on rayon's threads, the GIL
        released, from 8 commands on).

        Args:
            q, qdot: (N, A, D) joint angles (rad) and commanded velocities (rad/s).
            people: (M, 7) person elements ``[ax, ay, az, bx, by, bz, radius]`` in the
                world: capsules, or points where ``a == b`` and the radius is 0.
            speeds: (M,) how fast each element may approach, m/s.
            counts: (N,) how many consecutive rows of ``people`` are about command ``i``
                (of every arm).
            current: (N, A, D) the arms' joint velocities now, rad/s (None: at rest): a
                motion still being braked adds its travel over ``stopping_time``.
            still: a command with no joint faster than this (rad/s) is at rest: never
                stopped or slowed (its scale is reported all the same).
            body: (C, 7) a person's capsules in their own frame: then ``people`` are the
                people's (P, 4, 4) frames, ``speeds`` one per person and ``counts`` the
                people about each command (the capsules placed in Rust).
        """
        return Verdicts(
            *self._monitor.verdicts(q, qdot, people, speeds, counts, current, still, body)
        )


def render_depth(
    camera: PinholeCamera,
    kinds: ArrayLike,
    params: ArrayLike,
    poses: ArrayLike,
    seg_ids: ArrayLike,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
    """Depth and segmentation images of P primitives by ray casting (on rayon's threads
    from 32768 pixels on, e.g. 320 x 240).

    Args:
        camera: the camera.
        kinds: (P,) :class:`PrimitiveKind` codes.
        params: (P, 3) dimensions per kind, metres, > 0 where used.
        poses: (P, 4, 4) rigid pose of each primitive's frame in the world.
        seg_ids: (P,) int32 value each primitive writes to ``seg``.

    Returns:
        ``(depth (H, W) float32, seg (H, W) int32)``: per pixel the nearest surface at or
        beyond ``near`` (where the near plane cuts a solid, its inside shows), depth along
        the optical axis; ``far`` and -1 where nothing is seen up to ``far``, as PyBullet
        writes them. Equal depths go to the lower primitive index.

    Raises:
        ValueError: a wrong shape, a NaN or inf, an unknown kind, a dimension <= 0 or a
            pose that is not rigid, naming the argument.
        TypeError: ``camera`` is not a :class:`PinholeCamera`.
    """
    return _core.render_depth(_native_camera(camera), kinds, params, poses, seg_ids)


def sample_link(start: ArrayLike, end: ArrayLike, n: int = DEFAULT_LINK_SAMPLES) -> FloatArray:
    """``n`` points uniformly spaced on the segment from ``start`` to ``end``.

    Args:
        start: (3,) first joint position.
        end: (3,) second joint position.
        n: number of samples, >= 2; both endpoints are included.

    Returns:
        (n, 3) float64 points, ``start`` first and ``end`` last.
    """
    return _core.sample_link(start, end, n)


def sample_links(starts: ArrayLike, ends: ArrayLike, n: int = DEFAULT_LINK_SAMPLES) -> FloatArray:
    """:func:`sample_link` for L links at once: (L, 3) starts and ends to (L, n, 3)."""
    return _core.sample_links(starts, ends, n)


def nearest_points(cloud: ArrayLike, queries: ArrayLike) -> tuple[FloatArray, FloatArray, IntArray]:
    """The nearest cloud point to each query, in one fused pass over the cloud.

    Args:
        cloud: (N, 3) points, N >= 1.
        queries: (Q, 3) query points (the arm's joints).

    Returns:
        ``(points (Q, 3), distances (Q,), indices (Q,))``; the lowest index wins a tie.
    """
    return _core.nearest_points(cloud, queries)


def nearest_points_per_cluster(
    cloud: ArrayLike, labels: ArrayLike, queries: ArrayLike
) -> tuple[FloatArray, FloatArray, IntArray]:
    """:func:`nearest_points` within each cluster of DBSCAN ``labels``.

    Args:
        cloud: (N, 3) points.
        labels: (N,) integer labels, -1 for noise (skipped), clusters numbered ``0..K-1``
            without gaps.
        queries: (Q, 3) query points.

    Returns:
        ``(points (K, Q, 3), distances (K, Q), indices (K, Q))``.
    """
    return _core.nearest_points_per_cluster(cloud, labels, queries)


def point_segment_distance(points: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Distance of each of (N, 3) points to the segment ``a``-``b`` (parry3d, single
    precision: about 1e-6 m at cell scale). Returns (N,)."""
    return _core.point_segment_distance(points, a, b)


def point_capsule_distance(
    points: ArrayLike, a: ArrayLike, b: ArrayLike, radius: float
) -> FloatArray:
    """Signed distance of each of (N, 3) points to the capsule of ``radius`` around the
    segment ``a``-``b``: negative inside, zero on the surface. Returns (N,)."""
    return _core.point_capsule_distance(points, a, b, radius)


def body_distances(poses: ArrayLike, points: ArrayLike, capsules: ArrayLike) -> FloatArray:
    """Signed distance (P, N) from points to a body made of capsules, at each of its P
    rigid (4, 4) ``poses``: the least over the capsules of the distance to the capsule's
    surface, negative inside. ``points``: (N, 3) world points shared by every pose, or
    (P, N, 3), one set per pose; ``capsules``: (C, 7) rows of start (3), end (3) and
    radius in the body's frame. Double precision."""
    return _core.body_distances(poses, points, capsules)


def transform_points(transform: ArrayLike, points: ArrayLike) -> FloatArray:
    """Applies a rigid (4, 4) homogeneous transform to (N, 3) points.

    The transform must be rigid (orthonormal rotation with det +1, last row
    ``[0, 0, 0, 1]``): a scale or shear would silently change distances.
    """
    return _core.transform_points(transform, points)


def pose_to_matrix(position: ArrayLike, quaternion: ArrayLike) -> FloatArray:
    """The (4, 4) matrix of a PyBullet pose: ``position`` (3,) and ``quaternion`` (4,)
    in PyBullet's ``[x, y, z, w]`` order (normalised here)."""
    return _core.pose_to_matrix(position, quaternion)


def poses_to_matrices(positions: ArrayLike, quaternions: ArrayLike) -> FloatArray:
    """:func:`pose_to_matrix` for N poses at once: ``positions`` (N, 3) and ``quaternions``
    (N, 4), ``[x, y, z, w]``, to (N, 4, 4)."""
    return _core.poses_to_matrices(positions, quaternions)


def matrix_to_pose(transform: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The PyBullet pose ``(position (3,), quaternion [x, y, z, w] (4,))`` of a rigid
    (4, 4) matrix."""
    return _core.matrix_to_pose(transform)


def invert_transform(transform: ArrayLike) -> FloatArray:
    """The inverse of a rigid (4, 4) transform."""
    return _core.invert_transform(transform)


def world_to_base(
    points: ArrayLike, base_position: ArrayLike, base_orientation: ArrayLike
) -> FloatArray:
    """World-frame (N, 3) points in the frame of a robot base at PyBullet pose
    ``(base_position (3,), base_orientation [x, y, z, w] (4,))``."""
    return _core.world_to_base(points, base_position, base_orientation)


def piecewise_reward_case(
    d_goal: float,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> tuple[float, RewardCase]:
    """The paper's Eq. 1 and the branch that fired.

    ``2`` if ``d_goal <= l2``; else ``2 * D_min - l1 - d_goal / 2`` if some joint distance
    is strictly below ``safety_radius``; else ``-d_goal / 2``; ``D_min = sum(w_i * d_i)``.

    Args:
        d_goal: distance of the tool to its goal, >= 0, metres.
        joint_distances: (4,) distance of each of the 4 joints to its nearest obstacle
            point, >= 0; ``inf`` where there is no obstacle.
        weights: (4,) weights of ``D_min``, >= 0.
        safety_radius: radius of the sphere around each joint, > 0, metres.
        l1: penalty while an obstacle is inside a sphere.
        l2: goal tolerance, >= 0, metres.
    """
    reward, case = _core.piecewise_reward(d_goal, joint_distances, weights, safety_radius, l1, l2)
    return reward, RewardCase(case)


def piecewise_reward(
    d_goal: float,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> float:
    """The paper's Eq. 1; see :func:`piecewise_reward_case` for the arguments."""
    return piecewise_reward_case(d_goal, joint_distances, weights, safety_radius, l1, l2)[0]


def piecewise_reward_batch(
    d_goal: ArrayLike,
    joint_distances: ArrayLike,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    safety_radius: float = 0.4,
    l1: float = 5.0,
    l2: float = 0.15,
) -> tuple[FloatArray, npt.NDArray[np.uint8]]:
    """Eq. 1 over B environments: ``d_goal`` (B,) and ``joint_distances`` (B, 4) to
    ``(rewards (B,), cases (B,))``, cases valued as :class:`RewardCase`."""
    return _core.piecewise_reward_batch(d_goal, joint_distances, weights, safety_radius, l1, l2)


class ObstacleFeatures(NamedTuple):
    """The obstacle state of one step (leading batch axis B for the batched call).

    Slots hold obstacles ordered by ``D_min`` descending, the closest last (the order the
    paper's LSTM reads them in), then padding; ``mask`` tells which slots are real.
    """

    points: FloatArray
    """(K_max, 4, 3): per slot, the point nearest to each joint, in the base frame."""
    distances: FloatArray
    """(K_max, 4): the distances of those points to the joints."""
    d_min: FloatArray
    """(K_max,): weighted distance ``D_min`` per slot."""
    mask: npt.NDArray[np.bool_]
    """(K_max,): whether the slot holds an obstacle."""
    sources: IntArray
    """(K_max,): cluster ``c`` as ``c``, mate link ``l`` as ``n_clusters + l``, -1 empty."""
    joint_min_distances: FloatArray
    """(4,): per joint, the distance to the nearest obstacle point of *all* obstacles
    (``inf`` if none), the reward's ``d_i``."""
    person_min_distances: FloatArray
    """(4,): the same over the person's clusters only."""
    mate_min_distances: FloatArray
    """(4,): the same over the mate's links only."""
    n_obstacles: IntArray
    """(): obstacles before truncation to K_max."""


def obstacle_features(
    joints: ArrayLike,
    base_transform: ArrayLike,
    cloud: ArrayLike,
    labels: ArrayLike,
    mate_links: ArrayLike,
    k_max: int = 8,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    pad_value: float = 0.0,
) -> ObstacleFeatures:
    """The per-step obstacle pipeline of the paper, in one call.

    Args:
        joints: (4, 3) world positions of the master's 4 joints (upper arm, forearm,
            wrist 1, tool).
        base_transform: (4, 4) pose of the master's base in the world.
        cloud: (N, 3) world points of the person (N may be 0).
        labels: (N,) DBSCAN labels of ``cloud``; -1 (noise) is ignored, each cluster is an
            obstacle.
        mate_links: (L, M, 3) the mate arm's sampled links (L may be 0); each link is an
            obstacle.
        k_max: slots in the output, >= 1; the closest ``k_max`` obstacles are kept.
        weights: (4,) weights of ``D_min``.
        pad_value: value of the points and distances in empty slots.
    """
    out = _core.obstacle_features(
        joints, base_transform, cloud, labels, mate_links, k_max, weights, pad_value
    )
    return ObstacleFeatures(**out)


def obstacle_features_batch(
    joints: ArrayLike,
    base_transforms: ArrayLike,
    cloud: ArrayLike,
    labels: ArrayLike,
    offsets: ArrayLike,
    mate_links: ArrayLike,
    k_max: int = 8,
    weights: Sequence[float] = DEFAULT_REWARD_WEIGHTS,
    pad_value: float = 0.0,
) -> ObstacleFeatures:
    """:func:`obstacle_features` for B environments at once, in parallel.

    Args:
        joints: (B, 4, 3).
        base_transforms: (B, 4, 4).
        cloud: (N, 3) the clouds of all environments stacked.
        labels: (N,) their labels, numbered per environment.
        offsets: (B + 1,) environment ``b`` owns rows ``offsets[b]:offsets[b + 1]``.
        mate_links: (B, L, M, 3).
        k_max, weights, pad_value: as in :func:`obstacle_features`.

    Returns:
        :class:`ObstacleFeatures` with a leading axis B on every field.
    """
    out = _core.obstacle_features_batch(
        joints, base_transforms, cloud, labels, offsets, mate_links, k_max, weights, pad_value
    )
    return ObstacleFeatures(**out)
