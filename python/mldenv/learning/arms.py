"""Trained arms: loading a saved model with its observation normaliser
(:class:`ArmPolicy`), the world options it was trained under (:func:`trained_world`), any
controller by name (:func:`controller`), and the pair that ships inside the package
(:func:`shipped_arm`; ``TRAINED.md`` beside it gives the command that reproduces it).
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable, Iterable
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from mldenv.learning.config import WORLD_KEYS, TrainConfig
from mldenv.learning.lockstep import batch_of_one
from mldenv.sim.cell import AGENTS
from mldenv.world.controllers import (
    FIXED_CONTROLLERS,
    Controller,
    fixed_controller,
    scripted_action,
)
from mldenv.world.observation import Obs
from mldenv.world.workspace import Workspace

__all__ = [
    "ALGORITHMS",
    "ArmPolicy",
    "arms_world",
    "batch_controller",
    "controller",
    "load_model",
    "shipped_arm",
    "trained_world",
]


#: The algorithm a saved arm was trained with, by the name in its ``arm.json``.
ALGORITHMS: dict[str, type[PPO] | type[RecurrentPPO]] = {
    "PPO": PPO,
    "RecurrentPPO": RecurrentPPO,
}


def load_model(path: Path, **kwargs: Any) -> PPO | RecurrentPPO:
    """A saved arm's model (``model.zip``), with the class its ``arm.json`` names."""
    meta = path.parent / "arm.json"
    name = json.loads(meta.read_text())["algorithm"] if meta.is_file() else "PPO"
    if name not in ALGORITHMS:
        raise ValueError(f"{meta}: unknown algorithm {name!r}")
    return ALGORITHMS[name].load(path, **kwargs)


class ArmPolicy:
    """A trained arm: the policy with its observation normaliser, acting on one raw
    observation of the env (deterministic by default). Call :meth:`reset` at every
    episode start (a recurrent policy forgets its memory there)."""

    def __init__(self, model: PPO | RecurrentPPO, normalizer: VecNormalize | None) -> None:
        self.model = model
        self.normalizer = normalizer
        self.reset()

    @classmethod
    def load(cls, directory: str | Path, device: str = "cpu") -> ArmPolicy:
        d = Path(directory)
        if not (d / "model.zip").is_file():
            raise FileNotFoundError(f"no trained arm in {d} (model.zip missing)")
        model = load_model(d / "model.zip", device=device)
        normalizer = None
        if (d / "vecnormalize.pkl").is_file():
            with open(d / "vecnormalize.pkl", "rb") as f:
                normalizer = pickle.load(f)
            normalizer.training = False
        return cls(model, normalizer)

    @property
    def flat(self) -> bool:
        return not isinstance(self.model.observation_space, spaces.Dict)

    def reset(self) -> None:
        self._state: Any = None
        self._start = np.ones(1, dtype=bool)

    def __call__(self, obs: Obs, deterministic: bool = True) -> npt.NDArray[np.float32]:
        return self.act_batch(batch_of_one(obs), deterministic).reshape(6)

    def act_batch(self, batch: Any, deterministic: bool = True) -> npt.NDArray[np.float32]:
        """(B, 6) actions from a batch of B observations (a recurrent policy keeps one
        memory per row, from the last :meth:`reset` on)."""
        if self.normalizer is not None:
            batch = self.normalizer.normalize_obs(batch)
        rows = len(next(iter(batch.values())) if isinstance(batch, dict) else batch)
        if len(self._start) != rows:
            self._state, self._start = None, np.ones(rows, dtype=bool)
        action, self._state = self.model.predict(
            batch, self._state, self._start, deterministic=deterministic
        )
        self._start = np.zeros(rows, dtype=bool)
        return np.asarray(action, np.float32).reshape(rows, 6)


def trained_world(*arms: str) -> dict[str, Any]:
    """The world options a trained arm expects (action scale, physics rate, joint limits,
    obstacle source), from the
    ``config.json`` of the run that trained the first of ``arms`` that has one; the
    training defaults otherwise."""
    for spec in arms:
        cfg = Path(spec).parent / "config.json"
        if cfg.is_file():
            d = json.loads(cfg.read_text())
            return {k: d[k] for k in WORLD_KEYS if k in d}
    defaults = TrainConfig.__dataclass_fields__
    return {k: defaults[k].default for k in WORLD_KEYS}


def arms_world(*arms: str, given: Iterable[str] = ()) -> dict[str, Any]:
    """The world options the trained arms among ``arms`` were trained under (from their
    runs' ``config.json``; nothing for fixed controllers), so that they are evaluated in
    the cell they learned in. ValueError naming the option where two arms were trained
    under different values of it and the caller has not chosen one (``given``)."""
    chosen = set(given)
    found: dict[str, tuple[str, Any]] = {}
    for spec in arms:
        cfg = Path(spec).parent / "config.json"
        if not Path(spec, "model.zip").is_file() or not cfg.is_file():
            continue
        d = json.loads(cfg.read_text())
        for k in WORLD_KEYS:
            if k not in d or k in chosen:
                continue
            if k in found and found[k][1] != d[k]:
                raise ValueError(
                    f"{found[k][0]} was trained with {k}={found[k][1]!r} and {spec} with "
                    f"{k}={d[k]!r}: pass {k} to choose the cell they are evaluated in"
                )
            found.setdefault(k, (spec, d[k]))
    return {k: v for k, (_, v) in found.items()}


def controller(name: str, world: Workspace, seed: int) -> Controller:
    """The controller called ``name``: a fixed one (``idle``, ``scripted``, ``random``;
    :func:`~mldenv.world.controllers.fixed_controller`) or a trained arm's directory."""
    if name in FIXED_CONTROLLERS:
        return fixed_controller(name, world, seed)
    policy = ArmPolicy.load(name)
    return lambda agent, obs: policy(obs)


#: A controller for every cell at once: (cells, 6) actions from an arm's name and its
#: cells' observations.
BatchController = Callable[[str, Any], npt.ArrayLike]


def batch_controller(name: str, world: Workspace, cells: int, seed: int) -> BatchController:
    """:func:`controller` for ``cells`` cells of ``world`` at once."""
    if name == "idle":
        return lambda agent, obs: np.zeros((cells, 6))
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda agent, obs: rng.uniform(-1.0, 1.0, (cells, 6))
    if name == "scripted":
        return lambda agent, obs: np.stack([scripted_action(world, agent, c) for c in range(cells)])
    if name in FIXED_CONTROLLERS:
        raise ValueError(f"no batched form of the {name!r} controller")
    policy = ArmPolicy.load(name)
    return lambda agent, obs: policy.act_batch(obs)


def shipped_arm(agent: str) -> Path:
    """The directory of the shipped trained ``agent`` (``model.zip``, ``vecnormalize.pkl``)."""
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {AGENTS}, got {agent!r}")
    path = Path(str(files("mldenv") / "assets" / "policies" / agent))
    if not (path / "model.zip").is_file():
        raise FileNotFoundError(f"this install ships no trained {agent} ({path})")
    return path
