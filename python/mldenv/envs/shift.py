"""The shift as environments: ``mldenv/Shift-v0`` (one arm learning to sort, its mate
scripted or still) and :func:`shift_parallel_env` (PettingZoo, both arms at once).

An episode is one shift (:class:`~mldenv.world.shift.ShiftWorld`): the heap, the
gripper, the operator's batches, both dynamics, ``shield="ssm"`` as in every env. The arm
moves (joint velocities, as in ``mldenv/SharedWorkspace-v0``); the gripper is the cell's
(it closes on the arm's item when the tool is there and slow, opens over a box), and the
world gives each arm the item it goes for next (:class:`~mldenv.world.shift.ShiftTask`).

Observation (``Dict`` of float32): the paper's state (``joint_positions``,
``obstacle_points``, ``obstacle_distances``, ``obstacle_mask``: the people and the mate's
long links, as the place task has it) and ``goal`` (3,), the point its tool goes for in
its base frame (its item's grip point, or its item's box's drop point while it holds one,
or its home with nothing to do), ``goal_is_box`` (1,) and ``holding`` (1,).

Reward, per step: the place task's reward (:mod:`mldenv.world.rewards`, ``"wait"`` by
default) about the current goal, plus :class:`ShiftTerms` for what the gripper did (an
item grasped, one landed in its box or in the other), an item knocked, and a knock or a
drop off the table. ``terminated`` once the arms at work have nothing left to do and the
operator brings no more; ``truncated`` when the shift's time is up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mldenv import geometry
from mldenv.sim.cell import AGENTS
from mldenv.world.heap import DROPPED
from mldenv.world.observation import POINT_BOUND, observation
from mldenv.world.physics import ITEM_CONTACT
from mldenv.world.shift import ShiftConfig, ShiftWorld
from mldenv.world.sorting import SortingCell
from mldenv.world.task import state_reward

__all__ = ["MATE_POLICIES", "ShiftEnv", "ShiftParallelEnv", "ShiftTerms", "shift_parallel_env"]

FloatArray = npt.NDArray[np.float64]
#: What the learning arm's mate does: the scripted cell's cycle (blind to the learner),
#: or nothing.
MATE_POLICIES = ("scripted", "idle")


@dataclass(frozen=True)
class ShiftTerms:
    """What the gripper's events and the knocks are worth, beside the step's reward."""

    grasped: float = 1.0
    sorted: float = 5.0
    wrong_box: float = 5.0
    knock: float = 0.5
    dropped: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"ShiftTerms.{f.name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"ShiftTerms.{f.name} must be finite and >= 0, got {value}")


def _space(world: ShiftWorld) -> spaces.Dict:
    base = world.workspace.observation_space
    if not isinstance(base, spaces.Dict):
        raise ValueError("the shift's envs read the paper's state as a Dict (no flat_observation)")
    return spaces.Dict(
        {
            **base.spaces,
            "goal": spaces.Box(-POINT_BOUND, POINT_BOUND, (3,), np.float32),
            "goal_is_box": spaces.Box(0.0, 1.0, (1,), np.float32),
            "holding": spaces.Box(0.0, 1.0, (1,), np.float32),
        }
    )


def _config(shift: Mapping[str, Any] | ShiftConfig | None, world: Mapping[str, Any]) -> ShiftConfig:
    if isinstance(shift, ShiftConfig):
        if world:
            raise ValueError("give the cell's options in the ShiftConfig's world, or as keywords")
        return shift
    shift = dict(shift or {})
    inner = dict(shift.get("world") or {})
    clash = sorted(set(inner) & set(world))
    if clash:
        raise ValueError(
            f"the cell's options {clash} are given both in shift['world'] and as keywords"
        )
    return ShiftConfig.from_dict({**shift, "world": {**inner, **world}})


class _Arms:
    """What both envs share: the world, each arm's observation, reward and info."""

    def __init__(self, world: ShiftWorld, terms: ShiftTerms) -> None:
        self.world, self.terms = world, terms
        self.space = _space(world)
        self._dropped = np.zeros(len(AGENTS), dtype=np.int64)

    def reset(self, seed: int) -> None:
        self.world.reset(seed)
        self._dropped[:] = 0

    def observe(self, agent: str) -> dict[str, npt.NDArray[np.float32]]:
        w = self.world.workspace
        a = AGENTS.index(agent)
        obs = observation(w.config, w.joint_positions(agent), self.world.states[agent])
        assert isinstance(obs, dict)
        goal, is_box = self.world.task.goal(a)
        arm = w.cell.robots[agent]
        base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
        local = geometry.transform_points(geometry.invert_transform(base), goal[None])[0]
        obs["goal"] = np.clip(local, -POINT_BOUND, POINT_BOUND).astype(np.float32)
        obs["goal_is_box"] = np.array([float(is_box)], np.float32)
        obs["holding"] = np.array([float(self.world.heap.held_by(a) >= 0)], np.float32)
        return obs

    def reward(self, agent: str, info: dict[str, Any]) -> float:
        """The step's reward of ``agent`` from its info (see the module docstring)."""
        state = self.world.states[agent]
        c = info["collisions"]
        base, _ = state_reward(self.world.workspace.config, state, info["distance_to_goal"])
        t, events = self.terms, info["events"]
        a = AGENTS.index(agent)
        heap = self.world.heap
        dropped = int(((heap.place == DROPPED) & (heap.last_arm == a)).sum())
        new_drops, self._dropped[a] = dropped - int(self._dropped[a]), dropped
        return float(
            base
            + t.grasped * events.count("grasped")
            + t.sorted * events.count("sorted")
            - t.wrong_box * events.count("wrong_box")
            - t.knock * int(c.get(ITEM_CONTACT, 0) > 0)
            - t.dropped * new_drops
        )

    def info(self, agent: str, step_info: dict[str, Any]) -> dict[str, Any]:
        a = AGENTS.index(agent)
        m = self.world.metrics[a]
        return {
            **step_info,
            "items_sorted": m.items_sorted,
            "wrong_box": m.wrong_box,
            "grasp_failures": m.grasp_failures,
            "heap": self.world.heap.account(),
            "t": self.world.t,
        }

    def first_info(self, agent: str) -> dict[str, Any]:
        a = AGENTS.index(agent)
        goal, is_box = self.world.task.goal(a)
        return self.info(agent, {"events": [], "goal": goal, "goal_is_box": is_box})


class ShiftEnv(gym.Env[dict[str, npt.NDArray[np.float32]], npt.NDArray[np.float32]]):
    """One arm of a shift (see the module docstring).

    Args:
        agent: the learning arm, ``"robot_1"`` or ``"robot_2"``.
        mate_policy: ``"scripted"`` (the scripted cell's cycle, blind to the learner) or
            ``"idle"`` (its mate stands still: the learner sorts alone, both kinds where
            the layout lets it reach both boxes).
        shift: the shift's options (:class:`~mldenv.world.shift.ShiftConfig`, or a mapping
            of its fields: ``items``, ``duration``, ``scenario``, ``layout``, ...).
        terms: what the gripper's events are worth (:class:`ShiftTerms`).
        render_mode: ``"rgb_array"``.
        **world: the cell's options (``dynamics``, ``obstacle_source``, ``shield``,
            ``reward``, ...), as :class:`~mldenv.world.config.WorkspaceConfig` names them.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        agent: str = "robot_1",
        mate_policy: str = "scripted",
        shift: Mapping[str, Any] | ShiftConfig | None = None,
        terms: ShiftTerms | None = None,
        render_mode: str | None = None,
        **world: Any,
    ) -> None:
        if agent not in AGENTS:
            raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
        if mate_policy not in MATE_POLICIES:
            raise ValueError(f"mate_policy must be one of {MATE_POLICIES}, got {mate_policy!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.agent, self.mate_policy, self.render_mode = agent, mate_policy, render_mode
        mate = AGENTS[1 - AGENTS.index(agent)]
        active = AGENTS if mate_policy == "scripted" else (agent,)
        self.world = ShiftWorld(_config(shift, world), active=active)
        self._arms = _Arms(self.world, terms or ShiftTerms())
        self._mate = (
            SortingCell(self.world, "blind", arms=(mate,)) if mate_policy == "scripted" else None
        )
        self.observation_space = self._arms.space
        self.action_space = self.world.workspace.action_space
        self._ready = False

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, npt.NDArray[np.float32]], dict[str, Any]]:
        super().reset(seed=seed)
        self._arms.reset(int(self.np_random.integers(2**31)))
        if self._mate is not None:
            self._mate.reset()
        self._ready = True
        return self._arms.observe(self.agent), self._arms.first_info(self.agent)

    def step(
        self, action: npt.ArrayLike
    ) -> tuple[dict[str, npt.NDArray[np.float32]], float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        actions = {self.agent: action}
        if self._mate is not None:
            actions.update(self._mate.actions())
        infos = self.world.step(actions)
        info = self._arms.info(self.agent, infos[self.agent])
        reward = self._arms.reward(self.agent, infos[self.agent])
        terminated = self.world.cleared_at is not None
        truncated = self.world.done and not terminated
        if terminated or truncated:
            self._ready = False
        return self._arms.observe(self.agent), reward, terminated, truncated, info

    def render(self) -> npt.NDArray[np.uint8] | None:  # type: ignore[override,unused-ignore]
        return self.world.workspace.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.workspace.close()
        self._ready = False


class ShiftParallelEnv(ParallelEnv):  # type: ignore[misc]  # untyped base
    """Both arms of a shift at once (see the module docstring); the options as
    :class:`ShiftEnv`'s (no agent, no mate policy)."""

    metadata: dict[str, Any] = {  # noqa: RUF012  (PettingZoo's idiom)
        "name": "mldenv_shift_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        shift: Mapping[str, Any] | ShiftConfig | None = None,
        terms: ShiftTerms | None = None,
        render_mode: str | None = None,
        **world: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.world = ShiftWorld(_config(shift, world))
        self._arms = _Arms(self.world, terms or ShiftTerms())
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self._arms.space

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.world.workspace.action_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._arms.reset(int(self._rng.integers(2**31)))
        self.agents = list(self.possible_agents)
        obs = {a: self._arms.observe(a) for a in self.agents}
        return obs, {a: self._arms.first_info(a) for a in self.agents}

    def step(
        self, actions: Mapping[str, npt.ArrayLike]
    ) -> tuple[
        dict[str, Any],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError("call reset() before step(): no agent is active")
        missing = set(self.agents) - set(actions)
        if missing:
            raise ValueError(f"actions must hold one per active agent, missing {sorted(missing)}")
        infos = self.world.step({a: actions[a] for a in self.agents})
        terminated = self.world.cleared_at is not None
        truncated = self.world.done and not terminated
        out: tuple[
            dict[str, Any],
            dict[str, float],
            dict[str, bool],
            dict[str, bool],
            dict[str, dict[str, Any]],
        ] = ({}, {}, {}, {}, {})
        obs, rewards, terms, truncs, info = out
        for a in self.agents:
            obs[a] = self._arms.observe(a)
            rewards[a] = self._arms.reward(a, infos[a])
            info[a] = self._arms.info(a, infos[a])
            terms[a], truncs[a] = terminated, truncated
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terms, truncs, info

    def render(self) -> npt.NDArray[np.uint8] | None:
        return self.world.workspace.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.workspace.close()


def shift_parallel_env(**kwargs: Any) -> ShiftParallelEnv:
    """The two-arm shift as a PettingZoo environment; see :class:`ShiftParallelEnv`."""
    return ShiftParallelEnv(**kwargs)
