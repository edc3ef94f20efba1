"""Both arms learning at once: the shared workspace as a PettingZoo ``ParallelEnv``.

Agents ``robot_1`` and ``robot_2`` act at the same time in the same scene; each sees the
other as an obstacle (its two long links) and the person, and gets its own reward (the
paper's Eq. 1) and info, exactly as in ``mldenv/SharedWorkspace-v0``. An arm whose episode
ended (its tool reached its box) leaves ``agents`` and stands still while the other goes
on; all agents are truncated after ``max_episode_steps`` steps.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from mldenv.sim.cell import AGENTS
from mldenv.world.config import WorkspaceConfig
from mldenv.world.observation import Obs
from mldenv.world.workspace import Workspace

__all__ = ["SharedWorkspaceParallelEnv", "parallel_env"]


class SharedWorkspaceParallelEnv(ParallelEnv):  # type: ignore[misc]  # untyped base
    """The two-arm cell (see the module docstring).

    Args:
        max_episode_steps: steps after which every agent is truncated.
        render_mode: ``"rgb_array"`` or ``"human"``.
        **world: the world's options, named and meaning as in
            :class:`~mldenv.envs.shared_workspace.SharedWorkspaceEnv` (``dynamics``,
            ``human``, ``people``, ``fixed_path``, ``max_obstacles``, the reward
            parameters, ``control_period``, ``physics_hz``, ``action_scale``,
            ``speed_range``, ``lanes``, ``flat_observation``, ...).
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (PettingZoo's idiom)
        "name": "mldenv_shared_workspace_v0",
        "render_modes": ["rgb_array", "human"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self, max_episode_steps: int = 40, render_mode: str | None = None, **world: Any
    ) -> None:
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        # The world's options, as the one-arm env's keyword arguments (TypeError on others).
        config = WorkspaceConfig(**world)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.world = Workspace(config, gui=render_mode == "human")
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self._rng, _ = seeding.np_random()
        self._steps = 0

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self.world.observation_space

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.world.action_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Obs], dict[str, dict[str, Any]]]:
        if seed is not None:
            self._rng, _ = seeding.np_random(seed)
        self.world.reset(self._rng)
        self.agents = list(self.possible_agents)
        self._steps = 0
        obs, infos = {}, {}
        for agent in self.agents:
            s = self.world.state(agent)
            obs[agent] = self.world.observation(agent, s)
            infos[agent] = self.world.task.reward_and_info(agent, s)[1]
        return obs, infos

    def step(
        self, actions: Mapping[str, npt.ArrayLike]
    ) -> tuple[
        dict[str, Obs],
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
        qdots = {a: self.world.velocities(a, actions[a]) for a in self.agents}
        collisions = self.world.advance(qdots)
        self._steps += 1
        obs, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in self.agents:
            s = self.world.state(agent, collisions[agent])
            obs[agent] = self.world.observation(agent, s)
            rewards[agent], infos[agent] = self.world.task.reward_and_info(agent, s)
            terminations[agent] = bool(infos[agent]["is_success"])
            truncations[agent] = self._steps >= self.max_episode_steps
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos

    def render(self) -> npt.NDArray[np.uint8] | None:
        return self.world.render() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()


def parallel_env(**kwargs: Any) -> SharedWorkspaceParallelEnv:
    """The two-arm PettingZoo environment; see :class:`SharedWorkspaceParallelEnv`."""
    return SharedWorkspaceParallelEnv(**kwargs)
