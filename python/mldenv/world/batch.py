"""N cells of the shared workspace at once (the kinematic mode, the privileged source):
one Rust call steps every cell, one Rust call builds every arm's obstacle state, and the
observations, rewards and successes come as arrays with a leading axis of cells.

What one cell's :class:`~mldenv.world.workspace.Workspace` computes per arm and step, this
computes for all cells and both arms together (the same kernels: the features of
:func:`mldenv.geometry.obstacle_features_batch`, the reward of
:func:`mldenv.geometry.piecewise_reward_batch`); the episodes (resets, walks) stay the
workspace's, cell by cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.geometry import CONTACT_KINDS, RewardCase
from mldenv.sim.cell import AGENTS
from mldenv.world.config import WorkspaceConfig
from mldenv.world.kinematic import KinematicDynamics
from mldenv.world.observation import DISTANCE_BOUND, POINT_BOUND
from mldenv.world.physics import NO_CONTACTS
from mldenv.world.workspace import Workspace

__all__ = ["BatchStep", "CellBatch", "OneCell", "cells_of"]

FloatArray = npt.NDArray[np.float64]
_CASES = {int(c): c.name.lower() for c in RewardCase}


@dataclass
class BatchStep:
    """One arm's outcome of a step in every cell."""

    obs: Any
    """The observations: a dict of (N, ...) float32 arrays, or (N, 90) flat."""
    reward: FloatArray
    """(N,)."""
    success: npt.NDArray[np.bool_]
    """(N,) the tool within the goal tolerance."""
    infos: list[dict[str, Any]]
    """Per cell, the step's info as the one-cell env has it."""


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

    def observe(self, contacts: npt.NDArray[np.int64] | None = None) -> dict[str, BatchStep]:
        """Both arms' observation, reward, success and info in every cell now (``contacts``:
        the last step's for the infos; by default those of the last :meth:`step`, once)."""
        if contacts is None:
            contacts, self._contacts = self._contacts, None
        w, n, cfg = self.world, self.n, self.config
        kernel = self.kernel
        frames = np.stack([kernel.link_positions(a, self._links) for a in range(2)])  # (2, N, 4, 3)
        clouds = [w.person_cloud(c) for c in range(n)]
        # Both arms of every cell in one batch: b = arm * N + cell.
        cloud = np.vstack([clouds[c][0] for c in range(n)] * 2)
        labels = np.concatenate([clouds[c][1] for c in range(n)] * 2)
        sizes = [len(clouds[c][1]) for c in range(n)] * 2
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        mates = frames[::-1]
        starts = np.stack([mates[:, :, 0], mates[:, :, 1]], axis=2).reshape(-1, 3)
        ends = np.stack([mates[:, :, 1], mates[:, :, 2]], axis=2).reshape(-1, 3)
        mate_links = geometry.sample_links(starts, ends, w.obstacles.samples_per_link).reshape(
            2 * n, 2, -1, 3
        )
        base = np.repeat(self._base, n, axis=0)
        pad = POINT_BOUND if cfg.flat_observation else 0.0
        feats = geometry.obstacle_features_batch(
            frames.reshape(2 * n, 4, 3),
            base,
            cloud,
            labels,
            offsets,
            mate_links,
            cfg.k_max,
            cfg.weights,
            pad,
        )
        tools = frames[:, :, 3]
        d_goal = np.linalg.norm(tools - self._goals[:, None], axis=2).reshape(-1)
        rewards, cases = geometry.piecewise_reward_batch(
            d_goal,
            feats.joint_min_distances,
            cfg.weights,
            cfg.safety_radius,
            cfg.l1,
            cfg.l2,
        )
        angles = kernel.angles()
        out = {}
        for a, agent in enumerate(AGENTS):
            rows = slice(a * n, (a + 1) * n)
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
            infos = [
                {
                    "distance_to_goal": float(d_goal[a * n + c]),
                    "person_distances": feats.person_min_distances[a * n + c],
                    "mate_distances": feats.mate_min_distances[a * n + c],
                    "collisions": _counts(None if contacts is None else contacts[c, a]),
                    "reward_case": _CASES[int(cases[a * n + c])],
                    "is_success": bool(success[c]),
                }
                for c in range(n)
            ]
            out[agent] = BatchStep(obs, rewards[rows].copy(), success, infos)
        return out

    def close(self) -> None:
        self.world.close()


def _counts(contacts: npt.NDArray[np.int64] | None) -> dict[str, int]:
    counts = dict(NO_CONTACTS)
    if contacts is not None:
        counts.update({k: int(v) for k, v in zip(CONTACT_KINDS, contacts, strict=True)})
    return counts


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
            out[agent] = BatchStep(
                batched, np.array([reward]), np.array([info["is_success"]]), [info]
            )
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
