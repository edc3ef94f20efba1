"""The cell both learners share, stepped in lock-step, and each learner's view of it.

- One :class:`SharedWorld` (one PyBullet cell, the people) is stepped in lock-step: at
  every control step each arm's controller picks its action from its own observation, then
  the world advances once with both.
- Each arm has its own episodes (the original's one MDP per robot): when an arm reaches its
  box or its 40 steps are up, only that arm restarts
  (:meth:`~mldenv.world.workspace.Workspace.reset_arm`) while the other and the people
  carry on; people whose walk is over get a new one. So both arms act at every world
  step, and both PPOs fill their rollout buffers at the same step.
- :class:`AgentVecEnv` is one arm's view of the shared world as a one-env SB3 ``VecEnv``,
  so that each learner is SB3's own ``PPO`` with its own ``VecNormalize``.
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
from mldenv.world.config import WorkspaceConfig
from mldenv.world.observation import Obs
from mldenv.world.workspace import Workspace

__all__ = ["AgentVecEnv", "SharedWorld", "Step", "batch_of_one"]


@dataclass
class Step:
    """One arm's outcome of a world step."""

    obs: Obs
    """The observation to act from next (after the arm's restart when its episode ended)."""
    reward: float
    terminated: bool
    truncated: bool
    info: dict[str, Any]


class SharedWorld:
    """The cell both learners share, with per-arm episodes (see the module docstring)."""

    #: Training renders nothing (SB3's VecEnv asks).
    render_mode: str | None = None

    def __init__(self, config: WorkspaceConfig, episode_steps: int, seed: int) -> None:
        self.world = Workspace(config)
        self.episode_steps = episode_steps
        self.rng = np.random.default_rng(seed)
        self.steps = dict.fromkeys(AGENTS, 0)
        self.obs: dict[str, Obs] = {}

    @property
    def observation_space(self) -> spaces.Space[Any]:
        return self.world.observation_space

    @property
    def action_space(self) -> spaces.Box:
        return self.world.action_space

    def reset(self) -> dict[str, Obs]:
        self.world.reset(self.rng)
        self.steps = dict.fromkeys(AGENTS, 0)
        self.obs = {a: self.world.observation(a, self.world.state(a)) for a in AGENTS}
        return self.obs

    def step(self, actions: dict[str, npt.ArrayLike]) -> dict[str, Step]:
        w = self.world
        collisions = w.advance({a: w.velocities(a, actions[a]) for a in AGENTS})
        w.renew_walks(self.rng)
        out = {}
        for a in AGENTS:
            s = w.state(a, collisions[a])
            obs = w.observation(a, s)
            reward, info = w.task.reward_and_info(a, s)
            self.steps[a] += 1
            terminated = bool(info["is_success"])
            truncated = self.steps[a] >= self.episode_steps and not terminated
            out[a] = Step(obs, reward, terminated, truncated, info)
        ended = [a for a in AGENTS if out[a].terminated or out[a].truncated]
        for a in ended:
            out[a].info["terminal_observation"] = out[a].obs
            w.reset_arm(a, self.rng)
            self.steps[a] = 0
        if ended:
            # An arm's restart moves an obstacle of the other: everyone looks again.
            for a in AGENTS:
                out[a].obs = w.observation(a, w.state(a))
        self.obs = {a: out[a].obs for a in AGENTS}
        return out

    def close(self) -> None:
        self.world.close()


def batch_of_one(obs: Obs) -> Any:
    """``obs`` as a batch of one (a leading axis of 1), as SB3 takes observations."""
    if isinstance(obs, dict):
        return {k: v[None] for k, v in obs.items()}
    return obs[None]


class AgentVecEnv(VecEnv):
    """One arm's view of a :class:`SharedWorld` as a one-env SB3 ``VecEnv``.

    It does not step the world itself: the :class:`Trainer` steps the world with every
    arm's action, then each view hands its arm's outcome to SB3 (and to ``VecNormalize``)
    in SB3's conventions: episode ends reported with the next episode's first observation,
    the last one in ``info["terminal_observation"]``, ``info["TimeLimit.truncated"]`` and
    Monitor's ``info["episode"]``.
    """

    def __init__(self, world: SharedWorld, agent: str) -> None:
        self.shared = world
        super().__init__(1, world.observation_space, world.action_space)
        self.agent = agent
        self.action: npt.NDArray[np.float32] = np.zeros(6, np.float32)
        self.outcome: Step | None = None
        self._return, self._length, self._t0 = 0.0, 0, time.time()

    def reset(self) -> Any:
        self._return, self._length = 0.0, 0
        return batch_of_one(self.shared.obs[self.agent])

    def step_async(self, actions: np.ndarray) -> None:
        self.action = np.asarray(actions, np.float32).reshape(6)

    def step_wait(self) -> VecEnvStepReturn:
        s = self.outcome
        if s is None:
            raise RuntimeError("the shared world has not stepped since this view's last step")
        self.outcome = None
        self._return += s.reward
        self._length += 1
        info = dict(s.info)
        done = s.terminated or s.truncated
        if done:
            info["TimeLimit.truncated"] = s.truncated
            info["episode"] = {
                "r": self._return,
                "l": self._length,
                "t": round(time.time() - self._t0, 6),
            }
            self._return, self._length = 0.0, 0
        return batch_of_one(s.obs), np.array([s.reward], np.float32), np.array([done]), [info]

    def close(self) -> None:
        """The trainer owns the world and closes it."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.shared, attr_name)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.shared, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        return [getattr(self.shared, method_name)(*method_args, **kwargs)]

    def env_is_wrapped(self, wrapper_class: type[Any], indices: VecEnvIndices = None) -> list[bool]:
        return [False]
