"""Training the arms: one PPO per arm, both learning at once in one shared cell.

How the two learners are synchronised (the paper's setting: each arm sees the other move
under the other's current policy):

- One :class:`SharedWorld` (one PyBullet cell, the people) is stepped in lock-step: at
  every control step each arm's controller picks its action from its own observation, then
  the world advances once with both.
- Each arm has its own episodes (the original's one MDP per robot): when an arm reaches its
  box or its 40 steps are up, only that arm restarts (:meth:`Workspace.reset_arm`) while the
  other and the people carry on; people whose walk is over get a new one. So both arms act
  at every world step, and both PPOs fill their rollout buffers of ``n_steps`` at the same
  step; then each updates on its own data (sequentially, in one thread, so a seeded run is
  deterministic on the CPU).
- A controller that does not learn is ``idle``, ``scripted`` (joint-space pursuit of its
  box), ``random``, or a frozen trained policy (a directory written by :meth:`Trainer.save`
  or ``mldenv train``).

Each learner is SB3's ``PPO`` with its own ``VecNormalize`` (observations and rewards)
over a one-env :class:`AgentVecEnv` view of the shared world, so a trained arm is saved in
SB3's own formats (``model.zip``, ``vecnormalize.pkl``) and loads with ``PPO.load``. The
baselines train under the same loop: ``policy="mlp"`` (PPO on the original's flat
90-vector) and ``policy="recurrent"`` (sb3-contrib's ``RecurrentPPO``, an LSTM over time on
the flat 90-vector).

Checkpoints (every ``checkpoint_every`` steps, at a rollout boundary where both buffers are
empty) hold the models with their optimisers, the normalisers, the counters and the random
states; ``resume`` starts the world afresh from the saved random state (the episodes in
progress at the checkpoint are dropped, as if truncated), cuts the episode log and the
TensorBoard events back to the checkpoint, and goes on to the same total.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import pickle
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from gymnasium import spaces
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat, configure
from stable_baselines3.common.utils import obs_as_tensor, set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from mldenv.policies import lstm_policy_kwargs, mlp_policy_kwargs
from mldenv.workspace import AGENTS, Obs, Workspace, WorkspaceConfig

__all__ = [
    "CONTROLLERS",
    "AgentVecEnv",
    "ArmPolicy",
    "EpisodeStats",
    "SharedWorld",
    "TrainConfig",
    "Trainer",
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
#: Training options an arm's evaluation must share.
WORLD_KEYS = ("action_scale", "physics_hz", "joint_limits", "obstacle_source")
#: Controllers that do not learn (besides a path to a trained arm).
CONTROLLERS = ("learn", "idle", "scripted", "random")
POLICIES = ("lstm", "mlp", "recurrent")
# (name, low, high, whether low itself is allowed) for PPO's float hyperparameters.
_PPO_RANGES = (
    ("learning_rate", 0.0, math.inf, False),
    ("gamma", 0.0, 1.0, False),
    ("gae_lambda", 0.0, 1.0, True),
    ("clip_range", 0.0, math.inf, False),
    ("ent_coef", 0.0, math.inf, True),
)
#: Observation keys VecNormalize scales; the mask stays 0/1 for the extractor.
NORMALIZED_KEYS = ["joint_positions", "obstacle_points", "obstacle_distances"]
EPISODE_FIELDS = [
    "agent",
    "episode",
    "timesteps",
    "return",
    "length",
    "success",
    "min_person_distance",
    "min_mate_distance",
    "arm_person",
    "arm_arm",
    "arm_table",
    "time_in_spheres",
]


@dataclass
class TrainConfig:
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
    human: bool = True
    people: int = 1
    fixed_path: bool = False
    speed_range: tuple[float, float] = (0.3, 1.5)
    action_scale: float = 0.5
    physics_hz: float = 240.0
    """Physics steps per simulated second (the env's default)."""
    joint_limits: Sequence[tuple[float, float]] | None = TRAINING_JOINT_LIMITS
    """Six (lower, upper) joint limits for both arms, or None for the URDF's (+-2 pi, the
    elbow +-pi). The default narrows the shoulder lift to [-pi, 0.5], so the upper arm
    cannot swing over the back: with the URDF's limits robot-2 got trapped there, in a
    mirrored pose with its elbow at the limit, in one seed of three."""
    obstacle_source: str = "privileged"
    """Where the arms' obstacle state comes from: ``privileged`` (the fastest faithful
    source), ``camera_labels`` or ``pointnet`` (the paper's full pipeline)."""
    max_obstacles: int = 8
    episode_steps: int = 40
    n_steps: int = 512
    batch_size: int = 64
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
    """Further world options, as :class:`~mldenv.workspace.WorkspaceConfig` names them."""

    def __post_init__(self) -> None:
        self.speed_range = (float(self.speed_range[0]), float(self.speed_range[1]))
        self.pi, self.vf = tuple(self.pi), tuple(self.vf)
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
        for name in ("timesteps", "n_steps", "batch_size", "n_epochs", "episode_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name, low, high, closed in _PPO_RANGES:
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high) or (not closed and value == low):
                opening, closing = "[" if closed else "(", ")" if high == math.inf else "]"
                interval = f"{opening}{low}, {high}{closing}"
                raise ValueError(f"{name} must be a finite number in {interval}, got {value}")
        _check_sequence("pi", self.pi)
        _check_sequence("vf", self.vf)
        if self.checkpoint_every < 0:
            raise ValueError(f"checkpoint_every must be >= 0, got {self.checkpoint_every}")
        self.world_config()

    @property
    def flat(self) -> bool:
        """Whether the policy reads the original's flat 90-vector."""
        return self.policy != "lstm"

    @property
    def learners(self) -> list[str]:
        return [a for a in AGENTS if getattr(self, a) == "learn"]

    def world_config(self) -> WorkspaceConfig:
        return WorkspaceConfig(
            human=self.human,
            people=self.people,
            fixed_path=self.fixed_path,
            speed_range=self.speed_range,
            action_scale=self.action_scale,
            physics_hz=self.physics_hz,
            joint_limits=self.joint_limits,
            obstacle_source=self.obstacle_source,
            max_obstacles=self.max_obstacles,
            flat_observation=self.flat,
            **self.extra,
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown training options {unknown}; known: {sorted(names)}")
        return cls(**d)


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
            reward, info = w.reward_and_info(a, s)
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


def _batch(obs: Obs) -> Any:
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
        return _batch(self.shared.obs[self.agent])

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
        return _batch(s.obs), np.array([s.reward], np.float32), np.array([done]), [info]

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
        batch = _batch(obs)
        if self.normalizer is not None:
            batch = self.normalizer.normalize_obs(batch)
        action, self._state = self.model.predict(
            batch, self._state, self._start, deterministic=deterministic
        )
        self._start = np.zeros(1, dtype=bool)
        return np.asarray(action, np.float32).reshape(6)


Controller = Callable[[str, Obs], npt.ArrayLike]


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


def fixed_controller(name: str, world: SharedWorld | Workspace, seed: int) -> Controller:
    """A controller that does not learn: ``idle``, ``scripted``, ``random`` or a trained
    arm's directory."""
    ws = world.world if isinstance(world, SharedWorld) else world
    if name == "idle":
        return lambda agent, obs: np.zeros(6)
    if name == "scripted":
        return lambda agent, obs: ws.scripted_action(agent)
    if name == "random":
        rng = np.random.default_rng(seed)
        return lambda agent, obs: rng.uniform(-1.0, 1.0, 6)
    policy = ArmPolicy.load(name)
    return lambda agent, obs: policy(obs)


class Trainer:
    """Trains the config's learning arms in one shared world; writes into ``run_dir``:

    - ``config.json``; ``episodes.csv`` (one row per finished episode per arm);
    - ``tb/<agent>/`` TensorBoard logs (SB3's); ``checkpoint/`` (latest, for ``resume``);
    - ``<agent>/model.zip`` + ``vecnormalize.pkl`` when done (:meth:`save`).
    """

    def __init__(self, config: TrainConfig, run_dir: str | Path, *, fresh: bool = True) -> None:
        self.config = cfg = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if fresh:
            # A new run starts a new log (:meth:`resume` keeps the old one).
            (self.run_dir / "episodes.csv").unlink(missing_ok=True)
        torch.set_num_threads(cfg.torch_threads)
        set_random_seed(cfg.seed)
        self.shared = SharedWorld(cfg.world_config(), cfg.episode_steps, cfg.seed)
        self.shared.reset()
        self.views = {a: AgentVecEnv(self.shared, a) for a in cfg.learners}
        self.envs: dict[str, VecEnv] = {}
        self.models: dict[str, PPO | RecurrentPPO] = {}
        for i, agent in enumerate(cfg.learners):
            env: VecEnv = self.views[agent]
            if cfg.normalize:
                keys = None if cfg.flat else list(NORMALIZED_KEYS)
                env = VecNormalize(env, gamma=cfg.gamma, norm_obs_keys=keys)
            self.envs[agent] = env
            self.models[agent] = self._model(env, cfg.seed + 1000 * i)
        self.fixed = {
            a: fixed_controller(getattr(cfg, a), self.shared, cfg.seed + 7)
            for a in AGENTS
            if a not in self.models
        }
        self._loggers(None)
        self._started = False
        self.episodes = dict.fromkeys(AGENTS, 0)
        self._episode_stats = {a: EpisodeStats() for a in AGENTS}
        (self.run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")

    def _model(self, env: VecEnv, seed: int) -> PPO | RecurrentPPO:
        cfg = self.config
        common: dict[str, Any] = {
            "n_steps": cfg.n_steps,
            "batch_size": cfg.batch_size,
            "n_epochs": cfg.n_epochs,
            "learning_rate": cfg.learning_rate,
            "gamma": cfg.gamma,
            "gae_lambda": cfg.gae_lambda,
            "clip_range": cfg.clip_range,
            "ent_coef": cfg.ent_coef,
            "seed": seed,
            "device": "cpu",
        }
        if cfg.policy == "lstm":
            kwargs = lstm_policy_kwargs(cfg.lstm_units, cfg.pi, cfg.vf)
            return PPO("MultiInputPolicy", env, policy_kwargs=kwargs, **common)
        if cfg.policy == "mlp":
            return PPO("MlpPolicy", env, policy_kwargs=mlp_policy_kwargs(cfg.pi, cfg.vf), **common)
        kwargs = {**mlp_policy_kwargs(cfg.pi, cfg.vf), "lstm_hidden_size": cfg.lstm_units}
        return RecurrentPPO("MlpLstmPolicy", env, policy_kwargs=kwargs, **common)

    # -- the lock-step loop ------------------------------------------------------------

    def _loggers(self, purge_step: int | None) -> None:
        for agent, model in self.models.items():
            if model._custom_logger:
                model.logger.close()
            formats = ["tensorboard"] if self.config.tensorboard else []
            logger: Logger = configure(str(self.run_dir / "tb" / agent), formats)
            for fmt in logger.output_formats:
                if isinstance(fmt, TensorBoardOutputFormat) and purge_step is not None:
                    # Events past the checkpoint were written by the killed run: drop them.
                    fmt.writer.close()
                    fmt.writer = type(fmt.writer)(log_dir=fmt.writer.log_dir, purge_step=purge_step)
            model.set_logger(logger)

    def _start(self) -> None:
        """SB3's set-up of a learn() call; it takes each arm's first observation."""
        for model in self.models.values():
            model._last_obs = None
            model._setup_learn(self.config.timesteps, None, reset_num_timesteps=False)

    def train(self) -> None:
        """Runs until every learner has ``config.timesteps`` steps."""
        cfg = self.config
        if not self._started:
            self._start()
            self._started = True
        total = cfg.timesteps
        done_steps = min(m.num_timesteps for m in self.models.values())
        bar = _progress(cfg.progress, total, done_steps)
        csv_file = open(self.run_dir / "episodes.csv", "a", newline="")
        writer = csv.DictWriter(csv_file, EPISODE_FIELDS)
        if csv_file.tell() == 0:
            writer.writeheader()
        try:
            while min(m.num_timesteps for m in self.models.values()) < total:
                self._rollout(writer)
                for model in self.models.values():
                    model._update_current_progress_remaining(model.num_timesteps, total)
                    model.dump_logs(model.num_timesteps // cfg.n_steps)
                    model.train()
                csv_file.flush()
                steps = min(m.num_timesteps for m in self.models.values())
                bar(steps)
                if cfg.checkpoint_every and (
                    steps // cfg.checkpoint_every > (steps - cfg.n_steps) // cfg.checkpoint_every
                    or steps >= total
                ):
                    self.checkpoint()
        finally:
            csv_file.close()
            bar(None)

    def _rollout(self, writer: csv.DictWriter[str]) -> None:
        """One rollout of ``n_steps`` world steps: every learner's buffer fills. The
        learners' steps follow SB3's own ``collect_rollouts`` (sb3-contrib's for
        RecurrentPPO), interleaved."""
        for model in self.models.values():
            model.policy.set_training_mode(False)
            model.rollout_buffer.reset()
        for _ in range(self.config.n_steps):
            actions: dict[str, Any] = {}
            acted = {a: _act(m) for a, m in self.models.items()}
            for agent, (raw, _, _, _) in acted.items():
                actions[agent] = np.clip(raw, -1.0, 1.0)[0]
            for agent, control in self.fixed.items():
                actions[agent] = control(agent, self.shared.obs[agent])
            outcome = self.shared.step(actions)
            for agent, s in outcome.items():
                self._log_step(agent, s, writer)
            for agent, model in self.models.items():
                raw, values, log_probs, state = acted[agent]
                self.views[agent].outcome = outcome[agent]
                env = self.envs[agent]
                env.step_async(actions[agent][None])
                new_obs, rewards, dones, infos = env.step_wait()
                model.num_timesteps += 1
                model._update_info_buffer(infos, dones)
                if dones[0] and infos[0].get("TimeLimit.truncated", False):
                    # Bootstrap a time-limit end with the value of its last observation.
                    terminal = model.policy.obs_to_tensor(infos[0]["terminal_observation"])[0]
                    rewards[0] += model.gamma * _value(model, terminal, state, False)
                if isinstance(model, RecurrentPPO):
                    # sb3-contrib types its buffer as SB3's base class; it is a recurrent one.
                    recurrent_buffer: Any = model.rollout_buffer
                    recurrent_buffer.add(
                        model._last_obs,
                        raw,
                        rewards,
                        model._last_episode_starts,
                        values,
                        log_probs,
                        lstm_states=model._last_lstm_states,
                    )
                    model._last_lstm_states = state
                else:
                    model.rollout_buffer.add(
                        model._last_obs,  # type: ignore[arg-type]
                        raw,
                        rewards,
                        model._last_episode_starts,  # type: ignore[arg-type]
                        values,
                        log_probs,
                    )
                model._last_obs = new_obs  # type: ignore[assignment]
                model._last_episode_starts = dones
        for model in self.models.values():
            obs = obs_as_tensor(model._last_obs, model.device)  # type: ignore[arg-type]
            dones = np.asarray(model._last_episode_starts)
            state = getattr(model, "_last_lstm_states", None)
            last = torch.tensor([[_value(model, obs, state, bool(dones[0]))]])
            model.rollout_buffer.compute_returns_and_advantage(last_values=last, dones=dones)

    def _log_step(self, agent: str, s: Step, writer: csv.DictWriter[str]) -> None:
        stats = self._episode_stats[agent]
        world = self.shared.world.config
        stats.add(s.reward, s.info, s.terminated, world.safety_radius, world.control_period)
        if s.terminated or s.truncated:
            self.episodes[agent] += 1
            model = self.models.get(agent)
            row = stats.row(agent, self.episodes[agent], model.num_timesteps + 1 if model else 0)
            writer.writerow(row)
            self._episode_stats[agent] = EpisodeStats()

    # -- saving, checkpoints, resume --------------------------------------------------

    def save(self, directory: str | Path | None = None) -> Path:
        """Writes each learner as ``<directory>/<agent>/model.zip`` + ``vecnormalize.pkl``
        (``ArmPolicy.load`` and ``PPO.load`` read them)."""
        out = Path(directory) if directory is not None else self.run_dir
        for agent, model in self.models.items():
            (out / agent).mkdir(parents=True, exist_ok=True)
            model.save(out / agent / "model.zip")
            meta = {"algorithm": type(model).__name__, "policy": self.config.policy}
            (out / agent / "arm.json").write_text(json.dumps(meta) + "\n")
            env = self.envs[agent]
            if isinstance(env, VecNormalize):
                env.save(str(out / agent / "vecnormalize.pkl"))
        return out

    def checkpoint(self) -> None:
        """The latest checkpoint, written to a temporary directory and then moved into
        place, so a run killed while writing keeps the previous one."""
        tmp = self.run_dir / "checkpoint.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        self.save(tmp)
        state = {
            "timesteps": {a: m.num_timesteps for a, m in self.models.items()},
            "n_updates": {a: m._n_updates for a, m in self.models.items()},
            "ep_info": {a: list(m.ep_info_buffer or []) for a, m in self.models.items()},
            "ep_success": {a: list(m.ep_success_buffer or []) for a, m in self.models.items()},
            "episodes": self.episodes,
            "world_rng": self.shared.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            # SB3 shuffles minibatches with NumPy's global generator.
            "numpy_rng": np.random.get_state(),  # noqa: NPY002
        }
        with open(tmp / "state.pkl", "wb") as f:
            pickle.dump(state, f)
        final = self.run_dir / "checkpoint"
        old = self.run_dir / "checkpoint.old"
        shutil.rmtree(old, ignore_errors=True)
        if final.exists():
            final.rename(old)
        tmp.rename(final)
        shutil.rmtree(old, ignore_errors=True)

    @classmethod
    def resume(cls, run_dir: str | Path, timesteps: int | None = None) -> Trainer:
        """A trainer that goes on from ``run_dir``'s last checkpoint (optionally to a new
        total of ``timesteps``)."""
        run = Path(run_dir)
        ckpt = run / "checkpoint"
        if not (ckpt / "state.pkl").is_file():
            raise FileNotFoundError(f"no checkpoint to resume in {run}")
        d = json.loads((run / "config.json").read_text())
        if timesteps is not None:
            d["timesteps"] = timesteps
        self = cls(TrainConfig.from_dict(d), run, fresh=False)
        with open(ckpt / "state.pkl", "rb") as f:
            state = pickle.load(f)
        for agent in list(self.models):
            env = self.envs[agent]
            self.models[agent].logger.close()
            model = load_model(ckpt / agent / "model.zip", env=env, device="cpu")
            if isinstance(env, VecNormalize):
                with open(ckpt / agent / "vecnormalize.pkl", "rb") as f:
                    saved = pickle.load(f)
                env.obs_rms, env.ret_rms = saved.obs_rms, saved.ret_rms
            model.num_timesteps = state["timesteps"][agent]
            model._n_updates = state["n_updates"][agent]
            self.models[agent] = model
        self.episodes = state["episodes"]
        self.shared.rng.bit_generator.state = state["world_rng"]
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(state["numpy_rng"])  # noqa: NPY002
        _truncate_log(run / "episodes.csv", state["episodes"])
        self.shared.reset()
        self._loggers(min(state["timesteps"].values()) + 1)
        self._start()
        for agent, model in self.models.items():
            assert model.ep_info_buffer is not None and model.ep_success_buffer is not None
            model.ep_info_buffer.extend(state["ep_info"][agent])
            model.ep_success_buffer.extend(state["ep_success"][agent])
        self._started = True
        return self

    def close(self) -> None:
        for model in self.models.values():
            model.logger.close()
        self.shared.close()


def _act(model: PPO | RecurrentPPO) -> tuple[np.ndarray, torch.Tensor, torch.Tensor, Any]:
    """The model's sampled action (unclipped), value, log-probability and, for
    RecurrentPPO, its LSTM states after this step, from its last observation."""
    obs = obs_as_tensor(model._last_obs, model.device)  # type: ignore[arg-type]
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            starts = torch.tensor(model._last_episode_starts, dtype=torch.float32)
            a, v, lp, state = model.policy(obs, model._last_lstm_states, starts)
            return a.cpu().numpy(), v, lp, state
        a, v, lp = model.policy(obs)
    return a.cpu().numpy(), v, lp, None


def _value(model: PPO | RecurrentPPO, obs: Any, state: Any, episode_start: bool) -> float:
    """The critic's value of ``obs`` (a tensor batch of one), after ``state`` for
    RecurrentPPO."""
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            vf = (state.vf[0][:, :1].contiguous(), state.vf[1][:, :1].contiguous())
            start = torch.tensor([float(episode_start)])
            # sb3-contrib types its policy as SB3's base class; it is a recurrent one.
            recurrent_policy: Any = model.policy
            return float(recurrent_policy.predict_values(obs, vf, start)[0])
        return float(model.policy.predict_values(obs)[0])


class EpisodeStats:
    """One arm's episode summary (the training log's row, the evaluation's record),
    accumulated step by step from the env's rewards and infos."""

    def __init__(self) -> None:
        self.ret, self.length, self.in_spheres = 0.0, 0, 0.0
        self.person, self.mate = np.inf, np.inf
        self.success = False
        self.collisions = {"arm_person": 0, "arm_arm": 0, "arm_table": 0}

    def add(
        self, reward: float, info: dict[str, Any], terminated: bool, radius: float, period: float
    ) -> None:
        """One step; ``radius`` is the safety spheres', ``period`` the step's seconds."""
        self.ret += reward
        self.length += 1
        self.success = self.success or terminated
        person = float(np.min(info["person_distances"]))
        mate = float(np.min(info["mate_distances"]))
        self.person, self.mate = min(self.person, person), min(self.mate, mate)
        if min(person, mate) < radius:
            self.in_spheres += period
        for k, v in info["collisions"].items():
            self.collisions[k] += v

    def row(self, agent: str, episode: int, timesteps: int) -> dict[str, Any]:
        return {
            "agent": agent,
            "episode": episode,
            "timesteps": timesteps,
            "return": round(self.ret, 6),
            "length": self.length,
            "success": int(self.success),
            "min_person_distance": round(self.person, 6) if np.isfinite(self.person) else "",
            "min_mate_distance": round(self.mate, 6),
            **self.collisions,
            "time_in_spheres": round(self.in_spheres, 6),
        }


def _truncate_log(path: Path, episodes: dict[str, int]) -> None:
    """Keeps the first ``episodes[agent]`` rows of each arm: those the checkpoint saw."""
    if not path.is_file():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    kept = [r for r in rows if int(r["episode"]) <= episodes[r["agent"]]]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, EPISODE_FIELDS)
        writer.writeheader()
        writer.writerows(kept)


def _progress(enabled: bool, total: int, initial: int) -> Callable[[int | None], None]:
    """A tqdm bar over the learners' steps (a no-op when disabled); None closes it."""
    if not enabled:
        return lambda steps: None
    from tqdm import tqdm

    bar = tqdm(total=total, initial=initial, unit="step", desc="train")

    def update(steps: int | None) -> None:
        if steps is None:
            bar.close()
        else:
            bar.update(min(steps, total) - bar.n)

    return update


def read_episodes(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """``episodes.csv`` per arm, numbers parsed."""
    out: dict[str, list[dict[str, Any]]] = {a: [] for a in AGENTS}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row: dict[str, Any] = {
                k: (float(v) if v not in ("", None) else np.nan)
                for k, v in r.items()
                if k != "agent"
            }
            out[r["agent"]].append(row)
    return out


def _check_sequence(name: str, values: Sequence[int]) -> None:
    if not values or any(v < 1 for v in values):
        raise ValueError(f"{name} must hold positive layer sizes, got {values}")
