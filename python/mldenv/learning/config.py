"""The options of a training run (:class:`TrainConfig`): the world the arms learn in, who
controls each arm, and PPO's settings, with the values the experiment found to work and why.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mldenv.records import Options, json_ready
from mldenv.sim.cell import AGENTS
from mldenv.world.config import WorkspaceConfig
from mldenv.world.controllers import FIXED_CONTROLLERS
from mldenv.world.scenarios import PASSER, scenario_names

__all__ = [
    "CONTROLLERS",
    "LEGACY_OPTIONS",
    "POLICIES",
    "TRAINING_JOINT_LIMITS",
    "TRAINING_SCENARIOS",
    "WORLD_KEYS",
    "TrainConfig",
    "check_kept",
    "saved_options",
]

#: The cell's joint limits for training: the URDF's, with the shoulder lift kept in
#: [-pi, 0.5] (upper arm in front of the base; the start pose and both boxes lie inside).
TRAINING_JOINT_LIMITS = (
    (-2 * math.pi, 2 * math.pi),
    (-math.pi, 0.5),
    (-math.pi, math.pi),
    (-2 * math.pi, 2 * math.pi),
    (-2 * math.pi, 2 * math.pi),
    (-2 * math.pi, 2 * math.pi),
)
#: What a run saved before these options existed was trained with.
LEGACY_OPTIONS = {"reward": "paper", "warm_start": 0}
#: What the people do while the arms learn, by default (one drawn per walk).
TRAINING_SCENARIOS = ("default", "in_the_way", "crossing", "lingering")
#: Training options an arm's evaluation must share.
WORLD_KEYS = ("action_scale", "physics_hz", "joint_limits", "obstacle_source")
#: Controllers that do not learn (besides a path to a trained arm).
CONTROLLERS = ("learn", *FIXED_CONTROLLERS)
POLICIES = ("lstm", "mlp", "recurrent")
# (name, low, high, whether low itself is allowed) for PPO's float hyperparameters.
_PPO_RANGES = (
    ("learning_rate", 0.0, math.inf, False),
    ("gamma", 0.0, 1.0, False),
    ("gae_lambda", 0.0, 1.0, True),
    ("clip_range", 0.0, math.inf, False),
    ("ent_coef", 0.0, math.inf, True),
)


@dataclass
class TrainConfig(Options):
    """Everything a training run depends on (``mldenv train`` reads it from TOML + flags).

    The PPO settings start from what a prototype of this cell needed (VecNormalize on
    observations and rewards, actions at half the velocity limits, ``n_steps`` 512), with
    a shorter horizon (``gamma``, ``gae_lambda``) under which the arm near the person
    learned about twice as fast.
    """

    seed: int = 0
    timesteps: int = 56_000
    """Steps per learning arm (the paper: 56,000)."""
    robot_1: str = "learn"
    """``learn``, ``idle``, ``scripted``, ``random`` or the directory of a trained arm."""
    robot_2: str = "learn"
    policy: str = "lstm"
    """``lstm`` (the paper's obstacle encoder), or the baselines on the flat 90-vector:
    ``mlp`` (PPO) and ``recurrent`` (RecurrentPPO, an LSTM over time)."""
    dynamics: str = "kinematic"
    """How the cell steps while the arms learn: ``kinematic`` (in Rust, about 20 times
    faster; arms trained so transfer to the physics within a few points) or ``physics``
    (PyBullet, as the paper)."""
    cells: int | None = None
    """Independent copies of the cell the arms learn in at once, their actions one batched
    forward per step (the kinematic mode, the privileged source); None: 16 for the
    kinematic mode with the privileged source (each fills 32 steps of a 512-step
    rollout), 1 otherwise. Training steps per second per arm on 2 cores, one run
    (``/tmp``-style script, 2,048 steps): physics 125; kinematic with 8 cells 547, 16
    cells 632, 32 cells 665."""
    human: bool = True
    people: int = 1
    scenario: str | tuple[str, ...] | None = None
    """What the people do while the arms learn (:mod:`mldenv.world.scenarios`): a name, or
    several (a mix, one drawn per walk). None: :data:`TRAINING_SCENARIOS` (``"default"``
    with ``fixed_path``), the default walks mixed with people in an arm's way, crossing it
    and lingering in its reach: an arm that only ever meets the default walks never learns
    what to do when a person stops by its box."""
    reward: str = "wait"
    """What a step is worth (:mod:`mldenv.world.rewards`): ``"wait"`` (the default) or
    ``"paper"`` (Eq. 1 exactly)."""
    fixed_path: bool = False
    shield: str | None = None
    """``"ssm"``: the arms learn under speed and separation monitoring, which scales
    their commands (:mod:`mldenv.world.separation`); None: unshielded."""
    speed_range: tuple[float, float] = (0.3, 1.5)
    action_scale: float = 0.5
    physics_hz: float = 240.0
    """Physics steps per simulated second (the env's default)."""
    joint_limits: Sequence[tuple[float, float]] | None = TRAINING_JOINT_LIMITS
    """Six (lower, upper) joint limits for both arms, or None for the URDF's (+-2 pi, the
    elbow +-pi). The default narrows the shoulder lift to [-pi, 0.5], so the upper arm
    cannot swing over the back: with the URDF's limits robot-2 got trapped there, in a
    mirrored pose with its elbow at the limit, in one seed of three."""
    warm_start: int | None = None
    """World steps of scripted episodes each learning arm imitates before PPO
    (:mod:`~mldenv.learning.warmstart`; times ``cells`` demonstrations); 0: PPO from a
    random policy, as the paper; None: 512 for ``lstm`` and ``mlp``, 0 for ``recurrent``
    (its LSTM over time is not imitated)."""
    warm_epochs: int = 20
    """Passes of the warm start's fit over its demonstrations."""
    warm_std: float = 0.3
    """The noise (standard deviation, in actions of [-1, 1]) the scripted demonstrations
    are shaken by, and the policy's action noise after the warm start; PPO's own start is
    1.0, which buries an imitated reach in noise."""
    obstacle_source: str = "privileged"
    """Where the arms' obstacle state comes from: ``privileged`` (the fastest faithful
    source), ``camera_labels`` or ``pointnet`` (the paper's full pipeline)."""
    max_obstacles: int = 8
    episode_steps: int = 40
    n_steps: int = 512
    batch_size: int | None = None
    """PPO's minibatch. None: 256 after a warm start (at most ``n_steps``), 64 from scratch.
    PPO's updates were two thirds of a kinematic run's time: at 256 a run trains 1.5 times
    as fast (1,000 against 669 steps per second per arm) and every seed of the ``person``
    condition still held 98% to 100% out; from scratch (the ``paper`` condition) robot-1's
    training success halved at 256 (8.4% against 16.6%), since fewer updates a rollout
    teach an arm that starts from nothing less (measured in 0.15.0)."""
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.95
    """Discount. At SB3's 0.99 (and ``gae_lambda`` 0.95) robot-1 reached 43% success at 56k
    steps in a held-out evaluation; at 0.95 with ``gae_lambda`` 0.9, 100% (seed 0)."""
    gae_lambda: float = 0.9
    clip_range: float = 0.2
    ent_coef: float = 0.01
    """PPO's entropy bonus (SB3's default is 0.0). Without it robot-2 of seed 1 got trapped
    at the far end of its pan range (the elbow folded at its limit, the actions saturated)
    and reached 7% held-out success at 56k steps; with 0.01, 100%."""
    lstm_units: int = 64
    pi: tuple[int, ...] = (128, 128, 128)
    vf: tuple[int, ...] = (32, 32)
    normalize: bool = True
    checkpoint_every: int = 5120
    torch_threads: int = 1
    progress: bool = False
    tensorboard: bool = True
    extra: dict[str, Any] = field(default_factory=dict)
    """Further world options, as :class:`~mldenv.world.config.WorkspaceConfig` names them."""

    KIND = "training options"

    def __post_init__(self) -> None:
        self.speed_range = (float(self.speed_range[0]), float(self.speed_range[1]))
        self.pi, self.vf = tuple(self.pi), tuple(self.vf)
        if self.scenario is None:
            self.scenario = "default" if self.fixed_path else TRAINING_SCENARIOS
        if not isinstance(self.scenario, str):
            self.scenario = tuple(self.scenario)
        if "mate_passing" in scenario_names(self.scenario) and getattr(self, PASSER) == "learn":
            raise ValueError(
                f"scenario 'mate_passing' drives {PASSER} itself, so {PASSER} cannot learn in "
                f"it: set {PASSER} to a controller or a trained arm"
            )
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        for agent in AGENTS:
            c = getattr(self, agent)
            if c not in CONTROLLERS and not Path(c, "model.zip").is_file():
                raise ValueError(
                    f"{agent} must be one of {CONTROLLERS} or a trained arm's directory "
                    f"(holding model.zip), got {c!r}"
                )
        if not self.learners:
            raise ValueError("at least one of robot_1, robot_2 must be 'learn'")
        for name in ("timesteps", "n_steps", "n_epochs", "episode_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size is not None and self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1 or None, got {self.batch_size}")
        for name, low, high, closed in _PPO_RANGES:
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high) or (not closed and value == low):
                opening, closing = "[" if closed else "(", ")" if high == math.inf else "]"
                interval = f"{opening}{low}, {high}{closing}"
                raise ValueError(f"{name} must be a finite number in {interval}, got {value}")
        _check_sequence("pi", self.pi)
        _check_sequence("vf", self.vf)
        if self.cells is not None and self.cells < 1:
            raise ValueError(f"cells must be >= 1 or None, got {self.cells}")
        if self.n_cells > 1 and self.dynamics != "kinematic":
            raise ValueError(
                f"cells must be 1 with dynamics={self.dynamics!r}: the physics mode steps one "
                f"cell per PyBullet simulation, got {self.cells}"
            )
        if self.n_cells > 1 and self.obstacle_source != "privileged":
            raise ValueError(
                f"cells must be 1 with obstacle_source={self.obstacle_source!r}: a camera "
                f"renders one cell's PyBullet bodies, got {self.n_cells}"
            )
        if self.n_steps % self.n_cells:
            raise ValueError(
                f"n_steps must be a multiple of cells ({self.n_cells}): each cell fills an "
                f"equal share of a rollout, got {self.n_steps}"
            )
        if self.warm_start is not None and (
            isinstance(self.warm_start, bool)
            or not isinstance(self.warm_start, int)
            or self.warm_start < 0
        ):
            raise ValueError(f"warm_start must be an integer >= 0 or None, got {self.warm_start!r}")
        if self.warm_start and self.policy == "recurrent":
            raise ValueError(
                "warm_start must be 0 or None with policy='recurrent': its LSTM over time is "
                f"not imitated, got {self.warm_start}"
            )
        if self.warm_epochs < 1:
            raise ValueError(f"warm_epochs must be >= 1, got {self.warm_epochs}")
        if not (math.isfinite(self.warm_std) and self.warm_std > 0):
            raise ValueError(f"warm_std must be a finite number > 0, got {self.warm_std}")
        if self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")
        self.world_config()

    @property
    def flat(self) -> bool:
        """Whether the policy reads the original's flat 90-vector."""
        return self.policy != "lstm"

    @property
    def n_cells(self) -> int:
        """The cells the arms learn in: :attr:`cells`, or its default for the dynamics."""
        if self.cells is not None:
            return self.cells
        batched = self.dynamics == "kinematic" and self.obstacle_source == "privileged"
        return 16 if batched else 1

    @property
    def warm_steps(self) -> int:
        """The warm start's world steps: :attr:`warm_start`, or its default for the policy."""
        if self.warm_start is not None:
            return self.warm_start
        return 0 if self.policy == "recurrent" else 512

    @property
    def n_batch(self) -> int:
        """PPO's minibatch: :attr:`batch_size`, or its default for the warm start."""
        if self.batch_size is not None:
            return self.batch_size
        return min(256, self.n_steps) if self.warm_steps else 64

    @property
    def learners(self) -> list[str]:
        return [a for a in AGENTS if getattr(self, a) == "learn"]

    def world_config(self) -> WorkspaceConfig:
        assert self.scenario is not None  # set in __post_init__
        return WorkspaceConfig(
            dynamics=self.dynamics,
            human=self.human,
            people=self.people,
            scenario=self.scenario,
            reward=self.reward,
            fixed_path=self.fixed_path,
            shield=self.shield,
            speed_range=self.speed_range,
            action_scale=self.action_scale,
            physics_hz=self.physics_hz,
            joint_limits=self.joint_limits,
            obstacle_source=self.obstacle_source,
            max_obstacles=self.max_obstacles,
            flat_observation=self.flat,
            **self.extra,
        )


def _check_sequence(name: str, values: Sequence[int]) -> None:
    if not values or any(v < 1 for v in values):
        raise ValueError(f"{name} must hold positive layer sizes, got {values}")


def saved_options(path: str | Path) -> dict[str, Any]:
    """The training options a run saved (its ``config.json``), with those it predates
    filled in as it was trained (:data:`LEGACY_OPTIONS`)."""
    saved: dict[str, Any] = json.loads(Path(path).read_text())
    return {**LEGACY_OPTIONS, **saved}


def check_kept(run: Path, options: Mapping[str, Any], advice: str) -> None:
    """A run directory that holds a run must hold this one: the same options, else
    ``ValueError`` naming those that differ and ``advice``."""
    saved = run / "config.json"
    if not saved.is_file():
        return
    want = json.loads(json.dumps(json_ready(TrainConfig.from_dict(options).to_dict())))
    have = saved_options(saved)
    differ = sorted(k for k in want.keys() | have.keys() if want.get(k) != have.get(k))
    if differ:
        raise ValueError(f"{run} holds a run with other {differ}: {advice}")
