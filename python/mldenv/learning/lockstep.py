"""The cell both learners share, stepped in lock-step, and each learner's view of it.

- One :class:`SharedWorld` (one cell, or in the kinematic mode N independent cells
  stepped in one Rust call) is stepped in lock-step: at every control step each arm's
  controller picks its actions from its own observations (one batched forward over the
  cells), then the world advances once with both.
- Each arm has its own episodes (the original's one MDP per robot): when an arm reaches its
  box or its 40 steps are up, only that arm restarts
  (:meth:`~mldenv.world.workspace.Workspace.reset_arm`) while the other and the people
  carry on; people whose walk is over get a new one. So both arms act at every world
  step, and both PPOs fill their rollout buffers at the same step.
- :class:`AgentVecEnv` is one arm's view of the shared world as an SB3 ``VecEnv`` with
  one env per cell, so that each learner is SB3's own ``PPO`` with its own
  ``VecNormalize``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from mldenv.sim.cell import AGENTS
from mldenv.world.batch import cells_of
from mldenv.world.config import WorkspaceConfig
from mldenv.world.observation import Obs

__all__ = ["AgentVecEnv", "SharedWorld", "Step", "batch_of_one", "row"]


@dataclass
class Step:
    """One arm's outcome of a world step, in every cell."""

    obs: Any
    """The observations to act from next, (cells, ...) (after the arm's restart where its
    episode ended)."""
    reward: npt.NDArray[np.float64]
    terminated: npt.NDArray[np.bool_]
    truncated: npt.NDArray[np.bool_]
    infos: list[dict[str, Any]]


def row(obs: Any, i: int | npt.NDArray[np.int64]) -> Any:
    """Cell ``i``'s observation out of a batch (or the cells of an index array ``i``: a
    smaller batch)."""
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


class SharedWorld:
    """The cells both learners share, with per-arm episodes (see the module docstring).

    Args:
        config: the world's options.
        episode_steps: steps after which an arm's episode is truncated.
        seed: seeds cell 0's generator (resets and walks); cell ``c`` draws from
            ``[seed, c]``.
        cells: copies of the cell, stepped together (the kinematic mode; 1 for physics).
    """

    #: Training renders nothing (SB3's VecEnv asks).
    render_mode: str | None = None

    def __init__(
        self, config: WorkspaceConfig, episode_steps: int, seed: int, cells: int = 1
    ) -> None:
        self.batch = cells_of(config, cells)
        self.world = self.batch.world
        self.cells = cells
        self.episode_steps = episode_steps
        self.rngs = [np.random.default_rng(seed if c == 0 else [seed, c]) for c in range(cells)]
        self.steps = np.zeros((cells, len(AGENTS)), dtype=np.int64)
        self.obs: dict[str, Any] = {}

    @property
    def observation_space(self) -> spaces.Space[Any]:
        return self.world.observation_space

    @property
    def action_space(self) -> spaces.Box:
        return self.world.action_space

    def reset(self) -> dict[str, Any]:
        """Starts every cell; cell ``c``'s first episodes are ``c / cells`` of the way
        through their ``episode_steps`` already (they end sooner, by truncation), so that
        the cells' episodes do not end in step: in step, a rollout shorter than an episode
        held the cells' first steps only, the next one their last (measured, 16 cells:
        robot-1 near the person at 10 to 52% held-out success against 80 to 88% for one
        cell, 2 seeds)."""
        for c, rng in enumerate(self.rngs):
            self.world.reset(rng, c)
        self.steps[:] = (np.arange(self.cells) * self.episode_steps // self.cells)[:, None]
        self.obs = {a: s.obs for a, s in self.batch.observe().items()}
        return self.obs

    def step(self, actions: dict[str, npt.ArrayLike]) -> dict[str, Step]:
        """Every cell on by one period at each arm's (cells, 6) actions; arms whose episode
        ended restart where they are (the others and the people carry on)."""
        self.batch.step(actions)
        for c, rng in enumerate(self.rngs):
            self.world.renew_walks(rng, c)
        seen = self.batch.observe()
        self.steps += 1
        out = {}
        for i, a in enumerate(AGENTS):
            s = seen[a]
            terminated = s.success.copy()
            truncated = (self.steps[:, i] >= self.episode_steps) & ~terminated
            out[a] = Step(s.obs, s.reward, terminated, truncated, s.infos)
        ended = False
        for c, rng in enumerate(self.rngs):
            for i, a in enumerate(AGENTS):
                if out[a].terminated[c] or out[a].truncated[c]:
                    out[a].infos[c]["terminal_observation"] = row(out[a].obs, c)
                    self.world.reset_arm(a, rng, c)
                    self.steps[c, i] = 0
                    ended = True
        if ended:
            # An arm's restart moves an obstacle of the other: everyone looks again.
            again = self.batch.observe()
            for a in AGENTS:
                out[a].obs = again[a].obs
        self.obs = {a: out[a].obs for a in AGENTS}
        return out

    def close(self) -> None:
        self.batch.close()


def batch_of_one(obs: Obs) -> Any:
    """``obs`` as a batch of one (a leading axis of 1), as SB3 takes observations."""
    if isinstance(obs, dict):
        return {k: v[None] for k, v in obs.items()}
    return obs[None]


class AgentVecEnv(VecEnv):
    """One arm's view of a :class:`SharedWorld` as an SB3 ``VecEnv`` of its cells.

    It does not step the world itself: the :class:`Trainer` steps the world with every
    arm's action, then each view hands its arm's outcome to SB3 (and to ``VecNormalize``)
    in SB3's conventions: episode ends reported with the next episode's first observation,
    the last one in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` and
    Monitor's ``info["episode"]``.
    """

    def __init__(self, world: SharedWorld, agent: str) -> None:
        self.shared = world
        super().__init__(world.cells, world.observation_space, world.action_space)
        self.agent = agent
        self.actions: npt.NDArray[np.float32] = np.zeros((world.cells, 6), np.float32)
        self.outcome: Step | None = None
        self._returns = np.zeros(world.cells)
        self._lengths = np.zeros(world.cells, dtype=np.int64)
        self._t0 = time.time()

    def reset(self) -> Any:
        self._returns[:], self._lengths[:] = 0.0, 0
        return self.shared.obs[self.agent]

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, np.float32).reshape(self.num_envs, 6)

    def step_wait(self) -> VecEnvStepReturn:
        s = self.outcome
        if s is None:
            raise RuntimeError("the shared world has not stepped since this view's last step")
        self.outcome = None
        self._returns += s.reward
        self._lengths += 1
        dones = s.terminated | s.truncated
        infos = [dict(info) for info in s.infos]
        for c in np.flatnonzero(dones):
            infos[c]["TimeLimit.truncated"] = bool(s.truncated[c])
            infos[c]["episode"] = {
                "r": float(self._returns[c]),
                "l": int(self._lengths[c]),
                "t": round(time.time() - self._t0, 6),
            }
            self._returns[c], self._lengths[c] = 0.0, 0
        return s.obs, s.reward.astype(np.float32), dones, infos

    def close(self) -> None:
        """The trainer owns the world and closes it."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.shared, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.shared, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        return [getattr(self.shared, method_name)(*method_args, **kwargs)]

    def env_is_wrapped(self, wrapper_class: type[Any], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))
