"""A Gymnasium ``VectorEnv`` (same-step autoreset) as a Stable-Baselines3 ``VecEnv``.

SB3's conventions match Gymnasium's ``SAME_STEP`` autoreset: an ended copy returns its
next episode's first observation, the last one goes in ``info["terminal_observation"]``
and a time limit's end sets ``info["TimeLimit.truncated"]``. This adapter turns the vector
infos (per key an array and a ``_key`` mask) into SB3's list of per-copy dicts, and seeds
the next reset as SB3's ``seed()`` asks. Wrap it in SB3's ``VecMonitor`` for episode
statistics and ``VecNormalize`` as usual::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from mldenv.envs.vector import SharedWorkspaceVectorEnv
    from mldenv.learning.vecenv import SB3VecEnv

    venv = VecMonitor(SB3VecEnv(SharedWorkspaceVectorEnv(num_envs=8)))
    model = PPO("MultiInputPolicy", venv, n_steps=64)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

__all__ = ["SB3VecEnv", "copy_infos"]


class SB3VecEnv(VecEnv):
    """``venv`` (a Gymnasium ``VectorEnv`` with ``SAME_STEP`` autoreset) as an SB3
    ``VecEnv``."""

    def __init__(self, venv: gym.vector.VectorEnv[Any, Any, Any]) -> None:
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"venv must autoreset in the same step (AutoresetMode.SAME_STEP, SB3's "
                f"convention), got {mode}"
            )
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> Any:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        # Gymnasium's vector envs take a seed per copy; its stub names a single int.
        obs, infos = self.venv.reset(seed=seeds)  # type: ignore[arg-type]
        self.reset_infos = copy_infos(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = np.asarray(terminated) | np.asarray(truncated)
        out = copy_infos(infos, self.num_envs)
        for c in np.flatnonzero(dones):
            out[c]["terminal_observation"] = infos["final_obs"][c]
            out[c]["TimeLimit.truncated"] = bool(truncated[c] and not terminated[c])
        return obs, np.asarray(rewards, dtype=np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        frames: tuple[Any, ...] | None = self.venv.render()
        return None if frames is None else np.asarray(frames[0])

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The vector env's attribute, once per copy asked for (they share it)."""
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type[Any], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices: VecEnvIndices) -> Sequence[int]:
        return list(super()._get_indices(indices))


def copy_infos(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Gymnasium's vector infos (per key an array and a ``_key`` mask) as one dict per
    copy; the final observations and infos of an autoreset are left out."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, values in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        mask = infos.get(f"_{key}", np.ones(n, dtype=bool))
        if isinstance(values, dict):
            for c, sub in enumerate(copy_infos(values, n)):
                if mask[c]:
                    out[c][key] = sub
            continue
        for i in np.flatnonzero(mask):
            v = values[i]
            out[int(i)][key] = v.item() if isinstance(v, np.generic) else v
    return out
