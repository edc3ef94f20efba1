"""N cells of the shared workspace at once (the kinematic mode, the privileged source):
one Rust call steps every cell, one Rust call builds every arm's obstacle state, and the
observations, rewards and successes come as arrays with a leading axis of cells.

What one cell's :class:`~mldenv.world.workspace.Workspace` computes per arm and step, this
computes for all cells and both arms together (the same kernels: the features of
:func:`mldenv.geometry.obstacle_features_batch`, the reward of
:func:`mldenv.world.rewards.step_rewards`); the episodes (resets, walks) stay the
workspace's, cell by cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.geometry import CONTACT_KINDS, RewardCase
from mldenv.sim.cell import AGENTS
from mldenv.world.config import WorkspaceConfig
from mldenv.world.kinematic import KinematicDynamics
from mldenv.world.observation import DISTANCE_BOUND, POINT_BOUND, SensorStatus
from mldenv.world.obstacles import PrivilegedObstacles
from mldenv.world.rewards import step_rewards
from mldenv.world.truth import contact_speed, frame_speeds, in_spheres, moving
from mldenv.world.workspace import Workspace

__all__ = ["BatchStep", "CellBatch", "OneCell", "cells_of"]

#: The privileged source's camera keys of a step's info: no camera.
NO_CAMERA = SensorStatus().info()

FloatArray = npt.NDArray[np.float64]
#: The reward cases' names, indexed by their codes.
_CASE_NAMES = np.array([c.name.lower() for c in sorted(RewardCase, key=int)], dtype=object)


@dataclass
class BatchStep:
    """One arm's outcome of a step in every cell."""

    obs: Any
    """The observations: a dict of (N, ...) float32 arrays, or (N, 90) flat."""
    reward: FloatArray
    """(N,)."""
    success: npt.NDArray[np.bool_]
    """(N,) the tool within the goal tolerance."""
    columns: dict[str, Any]
    """The step's info as arrays over the cells: ``distance_to_goal`` (N,),
    ``person_distances`` and ``mate_distances`` (N, 4), ``collisions`` (per kind, (N,)
    ints), ``reward_case`` (N,) names, ``is_success`` (N,), and the truth
    (:mod:`~mldenv.world.task`): ``true_person_distance``, ``arm_speed`` (N,),
    ``true_person_gaps`` (N, P), ``true_in_spheres`` (N,), ``person_contact_speed`` (N,),
    ``person_contacts_moving`` and ``person_contacts_resting`` (N,) ints; the shield's
    ``shield_scale`` (N,), ``shield_stop`` and ``shield_intervened`` (N,) bools."""
    _infos: list[dict[str, Any]] | None = field(default=None, repr=False)

    @classmethod
    def of_one(cls, obs: Any, reward: float, info: dict[str, Any]) -> BatchStep:
        """A batch of one cell from its observation (batched), reward and info."""
        columns = {
            k: (
                {kind: np.array([v]) for kind, v in value.items()}
                if isinstance(value, dict)
                else np.array([value], dtype=object if isinstance(value, str) else None)
            )
            for k, value in info.items()
        }
        success = np.array([info["is_success"]])
        return cls(obs, np.array([reward]), success, columns, [info])

    @property
    def infos(self) -> list[dict[str, Any]]:
        """Per cell, the step's info as the one-cell env has it (built on first use)."""
        if self._infos is None:
            cols, n = self.columns, len(self.reward)
            collisions = cols["collisions"]
            self._infos = [
                {
                    "distance_to_goal": float(cols["distance_to_goal"][c]),
                    "person_distances": cols["person_distances"][c],
                    "mate_distances": cols["mate_distances"][c],
                    "collisions": {k: int(v[c]) for k, v in collisions.items()},
                    "reward_case": str(cols["reward_case"][c]),
                    "is_success": bool(cols["is_success"][c]),
                    "true_person_distance": float(cols["true_person_distance"][c]),
                    "true_person_gaps": cols["true_person_gaps"][c],
                    "true_in_spheres": bool(cols["true_in_spheres"][c]),
                    "arm_speed": float(cols["arm_speed"][c]),
                    "person_contact_speed": float(cols["person_contact_speed"][c]),
                    "person_contacts_moving": int(cols["person_contacts_moving"][c]),
                    "person_contacts_resting": int(cols["person_contacts_resting"][c]),
                    "shield_scale": float(cols["shield_scale"][c]),
                    "shield_stop": bool(cols["shield_stop"][c]),
                    "shield_intervened": bool(cols["shield_intervened"][c]),
                    **NO_CAMERA,
                }
                for c in range(n)
            ]
        return self._infos


class CellBatch:
    """``cells`` copies of the cell of ``config`` (the kinematic mode, the privileged
    source), stepped together.

    Args:
        config: the world's options (``dynamics="kinematic"`` is required).
        cells: N.
    """

    def __init__(self, config: WorkspaceConfig, cells: int) -> None:
        if config.dynamics != "kinematic":
            raise ValueError(
                "a batch of cells needs dynamics='kinematic': the physics mode steps one cell "
                "per PyBullet simulation"
            )
        self.world = Workspace(config, cells=cells)
        assert isinstance(self.world.dynamics, KinematicDynamics)
        self.kernel = self.world.dynamics.kernel
        self.config = config
        self.n = cells
        arms = [self.world.cell.robots[a] for a in AGENTS]
        self._max_velocity = np.stack([arm.max_velocity for arm in arms])
        self._base = np.stack(
            [geometry.pose_to_matrix(arm.base_position, arm.base_orientation) for arm in arms]
        )
        self._goals = np.stack([self.world.task.goal(a) for a in AGENTS])
        self._links = np.array(arms[0].distance_links, dtype=np.int64)
        self.observation_space = self.world.observation_space
        self.action_space = self.world.action_space
        self._contacts: npt.NDArray[np.int64] | None = None

    def velocities(self, actions: dict[str, npt.ArrayLike]) -> FloatArray:
        """(N, 2, 6) joint velocities from each arm's (N, 6) actions in [-1, 1] (clipped);
        an arm not named stands still. Raises on a wrong shape or a non-finite value."""
        qdot = np.zeros((self.n, 2, 6))
        for agent, action in actions.items():
            a = np.asarray(action, dtype=np.float64)
            if a.shape != (self.n, 6):
                raise ValueError(f"actions[{agent!r}] must have shape ({self.n}, 6), got {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"actions[{agent!r}] must be finite")
            i = AGENTS.index(agent)
            qdot[:, i] = np.clip(a, -1.0, 1.0) * self._max_velocity[i] * self.config.action_scale
        return qdot

    def advance(self, qdot: FloatArray) -> npt.NDArray[np.int64]:
        """Every cell on by one control period; (N, 2, 4) ticks in contact per kind."""
        return self.world.advance_all(qdot)

    def step(self, actions: dict[str, npt.ArrayLike]) -> None:
        """Every cell on by one control period at each arm's (N, 6) actions (an arm not
        named stands still); :meth:`observe` reports the period's contacts."""
        self._contacts = self.advance(self.velocities(actions))

    def people_clouds(self) -> tuple[FloatArray, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Every cell's people's surface points, one after the other: the (M, 3) points,
        their (M,) labels (one cluster id per present person, numbered per cell) and the
        (N + 1,) offsets of each cell's points."""
        source = self.world.obstacles
        if not isinstance(source, PrivilegedObstacles):
            # A camera source serves one cell (the workspace refuses more).
            cloud, labels = self.world.person_cloud(0)
            return cloud, labels, np.array([0, len(labels)], dtype=np.int64)
        poses, present = self.kernel.people_poses()
        here = [[p for p, h in zip(poses[c], present[c], strict=True) if h] for c in range(self.n)]
        # One call for every cell's people: the same points as each cell's own cloud.
        cloud, _ = source.person_cloud([p for cell in here for p in cell])
        per_person = source.points_per_person
        labels = np.concatenate(
            [np.repeat(np.arange(len(cell), dtype=np.int64), per_person) for cell in here]
        )
        sizes = [len(cell) * per_person for cell in here]
        return cloud, labels, np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    def observe(
        self,
        contacts: npt.NDArray[np.int64] | None = None,
        agents: Sequence[str] = AGENTS,
    ) -> dict[str, BatchStep]:
        """The observation, reward, success and info of each of ``agents`` (both arms by
        default) in every cell now (``contacts``: the last step's for the infos; by default
        those of the last :meth:`step`, once)."""
        if contacts is None:
            contacts, self._contacts = self._contacts, None
        w, n, cfg = self.world, self.n, self.config
        kernel = self.kernel
        arms = [AGENTS.index(a) for a in agents]
        frames = np.stack([kernel.link_positions(a, self._links) for a in range(2)])  # (2, N, 4, 3)
        cell_cloud, cell_labels, cell_offsets = self.people_clouds()
        # The asked arms of every cell in one batch: b = i * N + cell for arms[i].
        m = len(arms)
        cloud = np.vstack([cell_cloud] * m)
        labels = np.concatenate([cell_labels] * m)
        offsets = np.concatenate(
            [cell_offsets[:-1] + i * cell_offsets[-1] for i in range(m)] + [[m * cell_offsets[-1]]]
        ).astype(np.int64)
        mates = frames[[1 - a for a in arms]]
        starts = np.stack([mates[:, :, 0], mates[:, :, 1]], axis=2).reshape(-1, 3)
        ends = np.stack([mates[:, :, 1], mates[:, :, 2]], axis=2).reshape(-1, 3)
        mate_links = geometry.sample_links(starts, ends, w.obstacles.samples_per_link).reshape(
            m * n, 2, -1, 3
        )
        base = np.repeat(self._base[arms], n, axis=0)
        pad = POINT_BOUND if cfg.flat_observation else 0.0
        feats = geometry.obstacle_features_batch(
            frames[arms].reshape(m * n, 4, 3),
            base,
            cloud,
            labels,
            offsets,
            mate_links,
            cfg.k_max,
            cfg.weights,
            pad,
        )
        tools = frames[arms, :, 3]
        d_goal = np.linalg.norm(tools - self._goals[arms][:, None], axis=2).reshape(-1)
        angles = kernel.angles()
        gaps = kernel.person_gaps()
        poses, present = kernel.people_poses()
        before = w.frames_before if w.frames_before is not None else frames.transpose(1, 0, 2, 3)
        shield = w.shield
        out = {}
        for i, a in enumerate(arms):
            agent = AGENTS[a]
            rows = slice(i * n, (i + 1) * n)
            q = angles[:, a].astype(np.float32)
            points = np.clip(feats.points[rows], -POINT_BOUND, POINT_BOUND).astype(np.float32)
            obs: Any
            if cfg.flat_observation:
                obs = np.concatenate([q, points.reshape(n, -1)], axis=1)
            else:
                obs = {
                    "joint_positions": q,
                    "obstacle_points": points,
                    "obstacle_distances": np.clip(
                        feats.distances[rows], 0.0, DISTANCE_BOUND
                    ).astype(np.float32),
                    "obstacle_mask": feats.mask[rows].astype(np.float32),
                }
            success = d_goal[rows] <= cfg.tolerance
            touched = (
                np.zeros((n, len(CONTACT_KINDS)), np.int64) if contacts is None else contacts[:, a]
            )
            speed = frame_speeds(frames[a], before[:, a], cfg.control_period)
            person = touched[:, CONTACT_KINDS.index("arm_person")]
            at_contact = np.zeros(n)
            if w.links_before is not None and person.any():
                links = kernel.link_poses(a)
                for c in np.flatnonzero(person):
                    people = list(poses[c][present[c]])
                    at_contact[c] = contact_speed(
                        w.links_before[c, a], links[c], people, cfg.control_period
                    )
            arm_moving = moving(w.driven[:, a], at_contact)
            rewards, cases = step_rewards(
                cfg.reward,
                cfg.wait_terms,
                d_goal[rows],
                feats.joint_min_distances[rows],
                feats.person_min_distances[rows],
                speed,
                np.stack(
                    [
                        np.where(arm_moving, person, 0),
                        touched[:, CONTACT_KINDS.index("arm_arm")],
                        touched[:, CONTACT_KINDS.index("arm_table")],
                        touched[:, CONTACT_KINDS.index("arm_fixture")],
                    ],
                    axis=1,
                ),
                cfg.weights,
                cfg.safety_radius,
                cfg.l1,
                cfg.l2,
            )
            columns = {
                "distance_to_goal": d_goal[rows],
                "person_distances": feats.person_min_distances[rows],
                "mate_distances": feats.mate_min_distances[rows],
                "collisions": {k: touched[:, j] for j, k in enumerate(CONTACT_KINDS)},
                "reward_case": _CASE_NAMES[cases.astype(np.int64)],
                "is_success": success,
                "true_person_distance": gaps[:, a].min(axis=1, initial=np.inf),
                "true_person_gaps": gaps[:, a],
                "true_in_spheres": in_spheres(frames[a], poses, present, cfg.safety_radius),
                "arm_speed": speed,
                "person_contact_speed": at_contact,
                "person_contacts_moving": np.where(arm_moving, person, 0),
                "person_contacts_resting": np.where(arm_moving, 0, person),
                "shield_scale": np.ones(n) if shield is None else shield.scale[:, a].copy(),
                "shield_stop": np.zeros(n, bool) if shield is None else shield.stop[:, a].copy(),
                "shield_intervened": (
                    np.zeros(n, bool) if shield is None else shield.intervened[:, a].copy()
                ),
                **{
                    k: np.full(n, v, dtype=object if isinstance(v, str) else None)
                    for k, v in NO_CAMERA.items()
                },
            }
            out[agent] = BatchStep(obs, rewards, success, columns)
        return out

    def close(self) -> None:
        self.world.close()


class OneCell:
    """One cell of any dynamics behind :class:`CellBatch`'s face (cells of one), for code
    that steps batches: the physics mode's training and the kinematic mode's alike.

    Args:
        config: the world's options.
    """

    def __init__(self, config: WorkspaceConfig) -> None:
        self.world = Workspace(config)
        self.config = config
        self.n = 1
        self.observation_space = self.world.observation_space
        self.action_space = self.world.action_space
        self._collisions: dict[str, dict[str, int]] | None = None

    def step(self, actions: dict[str, npt.ArrayLike]) -> None:
        """One control period at each arm's (1, 6) actions (an arm not named stands
        still)."""
        w = self.world
        qdots = {}
        for agent in AGENTS:
            a = np.asarray(actions.get(agent, np.zeros((1, 6))), dtype=np.float64)
            if a.shape != (1, 6):
                raise ValueError(f"actions[{agent!r}] must have shape (1, 6), got {a.shape}")
            qdots[agent] = w.velocities(agent, a[0])
        self._collisions = w.advance(qdots)

    def observe(self) -> dict[str, BatchStep]:
        """Both arms' observation, reward, success and info now, as batches of one."""
        w = self.world
        out = {}
        for agent in AGENTS:
            s = w.state(agent, None if self._collisions is None else self._collisions[agent])
            obs = w.observation(agent, s)
            reward, info = w.task.reward_and_info(agent, s)
            batched: Any = (
                {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]
            )
            out[agent] = BatchStep.of_one(batched, reward, info)
        self._collisions = None
        return out

    def close(self) -> None:
        self.world.close()


def cells_of(config: WorkspaceConfig, cells: int) -> CellBatch | OneCell:
    """``cells`` copies of the cell of ``config``, stepped as one batch: in Rust for the
    kinematic mode, one PyBullet simulation (and one cell) for the physics mode."""
    if config.dynamics == "kinematic":
        return CellBatch(config, cells)
    if cells != 1:
        raise ValueError(
            f"cells must be 1 with dynamics='physics' (PyBullet steps one cell per "
            f"simulation), got {cells}"
        )
    return OneCell(config)
