"""``SharedWorkspaceVectorEnv``: N copies of ``mldenv/SharedWorkspace-v0`` as one
Gymnasium ``VectorEnv``, every cell stepped in one Rust call (the kinematic mode).

Each copy is the one-arm env of :mod:`mldenv.envs.shared_workspace` with the kinematic
dynamics and the privileged obstacle source: one learning arm, its mate under
``mate_policy``, the people on their walks; an episode ends when the arm reaches its box
(``terminated``) or after ``max_episode_steps`` (``truncated``, the registered id's 40),
and the whole cell restarts. Copy ``i`` matches a
``SharedWorkspaceEnv(dynamics="kinematic")`` reset with seed ``seed + i`` step for step
(observations, rewards, ends and infos equal; the tests check it against Gymnasium's
``SyncVectorEnv``), at a fraction of the cost: one batched step of all cells and one
batched obstacle state instead of N.

Autoreset is Gymnasium's ``SAME_STEP`` (SB3's convention too): a copy whose episode ended
returns the first observation of its next episode; the last one is in
``infos["final_obs"]`` and its info in ``infos["final_info"]`` (masks ``_final_obs``,
``_final_info``). Infos are Gymnasium's vector dicts: per key an array over the copies and
a ``_key`` mask; per-obstacle distances, whose length varies, are object arrays.

``gymnasium.make_vec("mldenv/SharedWorkspace-v0", num_envs=8,
vectorization_mode="vector_entry_point")`` builds one; :class:`mldenv.learning.vecenv.
SB3VecEnv` hands it to Stable-Baselines3 as a ``VecEnv``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from mldenv.envs.shared_workspace import MATE_POLICIES
from mldenv.sim.cell import AGENTS
from mldenv.world.batch import BatchStep, CellBatch
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import scripted_action

__all__ = ["SharedWorkspaceVectorEnv"]

#: A mate policy over every copy at once: the mate's batched observation to (N, 6) actions.
BatchMatePolicy = Callable[[Any], npt.ArrayLike]


class SharedWorkspaceVectorEnv(gym.vector.VectorEnv[Any, Any, Any]):
    """``num_envs`` copies of the one-arm env in one batch (see the module docstring).

    Args:
        num_envs: N, the copies (cells).
        agent: the learning arm, ``"robot_1"`` or ``"robot_2"``.
        mate_policy: the other arm: ``"idle"``, ``"random"`` (uniform actions from each
            copy's generator), ``"scripted"``, or a callable from the mate's batched
            observation (N, ...) to its (N, 6) actions.
        max_episode_steps: steps after which an episode is truncated.
        dynamics: ``"kinematic"``, the only mode that steps cells together.
        obstacle_source: ``"privileged"``, the only source that serves cells together.
        render_mode: ``"rgb_array"`` (copy 0's image) or None.
        world: the cell's further options, as
            :class:`~mldenv.envs.shared_workspace.SharedWorkspaceEnv` takes them (``human``,
            ``people``, ``fixed_path``, ``max_obstacles``, the reward's parameters,
            ``goal_tolerance``, ``control_period``, ``physics_hz``, ``action_scale``,
            ``speed_range``, ``lanes``, ``flat_observation``); a name it does not know
            raises ``TypeError``.
    """

    metadata = {  # noqa: RUF012 (Gymnasium declares it on the instance type)
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def __init__(
        self,
        num_envs: int = 8,
        agent: str = "robot_1",
        mate_policy: str | BatchMatePolicy = "idle",
        max_episode_steps: int = 40,
        dynamics: str = "kinematic",
        obstacle_source: str = "privileged",
        render_mode: str | None = None,
        **world: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if agent not in AGENTS:
            raise ValueError(f"agent must be 'robot_1' or 'robot_2', got {agent!r}")
        if not callable(mate_policy) and mate_policy not in MATE_POLICIES:
            raise ValueError(f"mate_policy must be one of {MATE_POLICIES} or a callable")
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int):
            raise ValueError(f"max_episode_steps must be an int, got {max_episode_steps!r}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        if dynamics != "kinematic":
            raise ValueError(
                f"the vector env needs dynamics='kinematic', got {dynamics!r}: the physics "
                "mode steps one cell per PyBullet simulation (use gymnasium.vector."
                "SyncVectorEnv or AsyncVectorEnv over SharedWorkspaceEnv for it)"
            )
        if obstacle_source != "privileged":
            raise ValueError(
                f"the vector env needs obstacle_source='privileged', got {obstacle_source!r}: "
                "a camera renders one cell's bodies (use gymnasium.vector.SyncVectorEnv or "
                "AsyncVectorEnv over SharedWorkspaceEnv for the camera sources)"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        config = WorkspaceConfig(dynamics=dynamics, obstacle_source=obstacle_source, **world)
        self.batch = CellBatch(config, num_envs)
        self.world = self.batch.world
        self.num_envs = num_envs
        self.agent = agent
        self.mate_agent = "robot_2" if agent == "robot_1" else "robot_1"
        self.mate_policy = mate_policy
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = self.batch.observation_space
        self.single_action_space = self.batch.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator] = []
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._mate_obs: Any = None

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Restarts every copy; copy ``i`` is seeded with ``seed + i`` (or ``seed[i]``)."""
        seeds = _seeds(seed, self.num_envs)
        if self._rngs and seed is None:
            rngs = self._rngs
        else:
            rngs = [seeding.np_random(s)[0] for s in seeds]
        self._rngs = rngs
        for c, rng in enumerate(rngs):
            self.world.reset(rng, c)
        self._steps[:] = 0
        mine = self._observe()
        return mine.obs, _vector_info(mine.columns)

    def _observe(self) -> BatchStep:
        """The learning arm's batch now, and the mate's observations where its policy
        reads them."""
        if callable(self.mate_policy):
            seen = self.batch.observe(agents=(self.agent, self.mate_agent))
            self._mate_obs = seen[self.mate_agent].obs
            return seen[self.agent]
        return self.batch.observe(agents=(self.agent,))[self.agent]

    def step(self, actions: npt.ArrayLike) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        if not self._rngs:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 6):
            raise ValueError(f"actions must have shape ({self.num_envs}, 6), got {a.shape}")
        self.batch.step({self.agent: a, self.mate_agent: self._mate_actions()})
        mine = self._observe()
        self._steps += 1
        terminated = mine.success.copy()
        truncated = (self._steps >= self.max_episode_steps) & ~terminated
        ended = terminated | truncated
        if not ended.any():
            return mine.obs, mine.reward, terminated, truncated, _vector_info(mine.columns)
        final_obs = np.full(self.num_envs, None, dtype=object)
        for c in np.flatnonzero(ended):
            final_obs[c] = _row(mine.obs, int(c))
            self.world.reset(self._rngs[c], int(c))
            self._steps[c] = 0
        # A copy's restart moves its arms and people: its observation is taken again, and
        # its info is its new episode's (the others keep this step's contacts).
        again = self._observe()
        infos = _vector_info(_where(ended, again.columns, mine.columns))
        infos.update(
            final_obs=final_obs,
            _final_obs=ended,
            final_info=_vector_info(mine.columns, ended),
            _final_info=ended,
        )
        return again.obs, mine.reward, terminated, truncated, infos

    def _mate_actions(self) -> npt.NDArray[np.float64]:
        n = self.num_envs
        if callable(self.mate_policy):
            out = np.asarray(self.mate_policy(self._mate_obs), dtype=np.float64)
            if out.shape != (n, 6):
                raise ValueError(f"mate_policy must return shape ({n}, 6), got {out.shape}")
            return out
        if self.mate_policy == "random":
            return np.stack([rng.uniform(-1.0, 1.0, 6) for rng in self._rngs])
        if self.mate_policy == "scripted":
            return np.stack([scripted_action(self.world, self.mate_agent, c) for c in range(n)])
        return np.zeros((n, 6))

    # Gymnasium 1.2 (which RLlib pins) types render() with an unbound RenderFrame; 1.4 not.
    def render(  # type: ignore[override,unused-ignore]
        self,
    ) -> tuple[npt.NDArray[np.uint8], ...] | None:
        """Copy 0's image (``rgb_array``): PyBullet shows one cell's bodies."""
        if self.render_mode != "rgb_array":
            return None
        return (self.world.render(),)

    def close_extras(self, **kwargs: Any) -> None:
        # Gymnasium 1.2's VectorEnv.__del__ closes an env whose __init__ refused its
        # arguments before the batch existed.
        if hasattr(self, "batch"):
            self.batch.close()


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)  # type: ignore[arg-type]
    if len(seeds) != n:
        raise ValueError(f"seed must be an int or {n} seeds, got {len(seeds)}")
    return seeds


def _row(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


def _vector_info(
    columns: dict[str, Any], mask: npt.NDArray[np.bool_] | None = None
) -> dict[str, Any]:
    """Gymnasium's vector infos from a batch's info columns: per key the array over the
    copies and a ``_key`` mask (``mask``: the copies that have it; default all), nested
    dicts alike. The copies outside ``mask`` hold zeros (None for names), as Gymnasium's
    own vector envs leave them."""
    out: dict[str, Any] = {}
    for key, column in columns.items():
        if isinstance(column, dict):
            out[key] = _vector_info(column, mask)
            n = len(next(iter(column.values())))
        else:
            n = len(column)
            if mask is None:
                out[key] = column
            else:
                blank = (
                    np.full_like(column, None) if column.dtype == object else np.zeros_like(column)
                )
                out[key] = np.where(mask.reshape(-1, *[1] * (column.ndim - 1)), column, blank)
        out[f"_{key}"] = np.ones(n, dtype=bool) if mask is None else mask.copy()
    return out


def _where(mask: npt.NDArray[np.bool_], yes: dict[str, Any], no: dict[str, Any]) -> dict[str, Any]:
    """Info columns taken from ``yes`` for the copies in ``mask``, from ``no`` elsewhere."""
    out: dict[str, Any] = {}
    for key, column in yes.items():
        if isinstance(column, dict):
            out[key] = _where(mask, column, no[key])
        else:
            out[key] = np.where(mask.reshape(-1, *[1] * (column.ndim - 1)), column, no[key])
    return out
