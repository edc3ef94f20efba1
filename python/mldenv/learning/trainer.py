"""Training the arms: one PPO per arm, both learning at once in one shared cell.

The two learners act in lock-step in one :class:`~mldenv.learning.lockstep.SharedWorld`
(the paper's setting: each arm sees the other move under the other's current policy):
both PPOs fill their rollout buffers of ``n_steps`` at the same world step, then each
updates on its own data (sequentially, in one thread, so a seeded run is deterministic on
the CPU). A controller that does not learn is ``idle``, ``scripted`` (joint-space pursuit
of its box), ``random``, or a frozen trained policy (a directory written by
:meth:`Trainer.save` or ``mldenv train``).

Each learner is SB3's ``PPO`` with its own ``VecNormalize`` (observations and rewards)
over a one-env :class:`~mldenv.learning.lockstep.AgentVecEnv` view of the shared world,
so a trained arm is saved in SB3's own formats (``model.zip``, ``vecnormalize.pkl``) and
loads with ``PPO.load``. The baselines train under the same loop: ``policy="mlp"`` (PPO
on the original's flat 90-vector) and ``policy="recurrent"`` (sb3-contrib's
``RecurrentPPO``, an LSTM over time on the flat 90-vector).

Checkpoints (every ``checkpoint_every`` steps, at a rollout boundary where both buffers are
empty) hold the models with their optimisers, the normalisers, the counters and the random
states; ``resume`` starts the world afresh from the saved random state (the episodes in
progress at the checkpoint are dropped, as if truncated), cuts the episode log and the
TensorBoard events back to the checkpoint, and goes on to the same total.
"""

from __future__ import annotations

import csv
import json
import pickle
import shutil
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from sb3_contrib import RecurrentPPO
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat, configure
from stable_baselines3.common.utils import obs_as_tensor, set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from mldenv.learning.arms import batch_controller, load_model
from mldenv.learning.config import TrainConfig, saved_options
from mldenv.learning.episodes import EPISODE_FIELDS, EpisodeStats, truncate_log
from mldenv.learning.lockstep import AgentVecEnv, SharedWorld, Step
from mldenv.learning.progress import TRAINED, write_progress
from mldenv.learning.warmstart import demonstrations, imitate
from mldenv.policies import lstm_policy_kwargs, mlp_policy_kwargs
from mldenv.records import json_ready
from mldenv.sim.cell import AGENTS

__all__ = ["Trainer", "train_run"]

#: Observation keys VecNormalize scales; the mask stays 0/1 for the extractor.
NORMALIZED_KEYS = ["joint_positions", "obstacle_points", "obstacle_distances"]
#: The episodes a learner's success in ``progress.json`` is taken over.
RECENT = 50
#: The warm start's minibatch (larger than PPO's: a supervised fit of thousands of steps).
WARM_BATCH = 256


class Trainer:
    """Trains the config's learning arms in one shared world; writes into ``run_dir``:

    - ``config.json``; ``episodes.csv`` (one row per finished episode per arm);
    - ``tb/<agent>/`` TensorBoard logs (SB3's); ``checkpoint/`` (latest, for ``resume``);
    - ``progress.json`` after every rollout (:mod:`~mldenv.learning.progress`);
    - ``<agent>/model.zip`` + ``vecnormalize.pkl`` when done (:meth:`save`).
    """

    def __init__(
        self, config: TrainConfig, run_dir: str | Path, *, checkpoint: Path | None = None
    ) -> None:
        self.config = cfg = config
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if checkpoint is None:
            # A new run starts a new log (:meth:`resume` keeps the old one).
            (self.run_dir / "episodes.csv").unlink(missing_ok=True)
        torch.set_num_threads(cfg.torch_threads)
        set_random_seed(cfg.seed)
        self.shared = SharedWorld(cfg.world_config(), cfg.episode_steps, cfg.seed, cfg.n_cells)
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
            self.models[agent] = (
                self._model(env, cfg.seed + 1000 * i)
                if checkpoint is None
                else _restored(checkpoint / agent, env)
            )
        self.fixed = {
            a: batch_controller(getattr(cfg, a), self.shared.world, cfg.n_cells, cfg.seed + 7)
            for a in AGENTS
            if a not in self.models
        }
        if checkpoint is None and cfg.warm_steps:
            self._warm_start()
        self._loggers(None)
        self._started = False
        self.episodes = dict.fromkeys(AGENTS, 0)
        self._episode_stats = {(a, c): EpisodeStats() for a in AGENTS for c in range(cfg.n_cells)}
        self._recent = {a: deque[bool](maxlen=RECENT) for a in cfg.learners}
        (self.run_dir / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")

    def _model(self, env: VecEnv, seed: int) -> PPO | RecurrentPPO:
        cfg = self.config
        common: dict[str, Any] = {
            # SB3 counts a rollout's steps per env: one env per cell.
            "n_steps": cfg.n_steps // cfg.n_cells,
            "batch_size": cfg.n_batch,
            "n_epochs": cfg.n_epochs,
            "learning_rate": cfg.learning_rate,
            "gamma": cfg.gamma,
            "gae_lambda": cfg.gae_lambda,
            "clip_range": cfg.clip_range,
            "ent_coef": cfg.ent_coef,
            "seed": seed,
            "device": "cpu",
        }
        # Adam's fused CPU kernel: the same update as SB3's default loop over the tensors,
        # which cost a fifth of PPO's minibatch step (measured: 0.49 ms of 3.2 ms a
        # minibatch of 64 for the LSTM policy, 0.14 ms fused).
        fused = {"optimizer_kwargs": {"fused": True}}
        if cfg.policy == "lstm":
            kwargs = {**lstm_policy_kwargs(cfg.lstm_units, cfg.pi, cfg.vf), **fused}
            return PPO("MultiInputPolicy", env, policy_kwargs=kwargs, **common)
        if cfg.policy == "mlp":
            kwargs = {**mlp_policy_kwargs(cfg.pi, cfg.vf), **fused}
            return PPO("MlpPolicy", env, policy_kwargs=kwargs, **common)
        kwargs = {
            **mlp_policy_kwargs(cfg.pi, cfg.vf),
            **fused,
            "lstm_hidden_size": cfg.lstm_units,
        }
        return RecurrentPPO("MlpLstmPolicy", env, policy_kwargs=kwargs, **common)

    def _warm_start(self) -> None:
        """Each learner imitates the scripted controller (:mod:`~mldenv.learning.warmstart`),
        then the world starts afresh; ``warm_start.json`` keeps what the imitation saw and
        its last losses."""
        cfg = self.config
        # The demonstrations are shaken by the noise the policy will act with.
        rng = np.random.default_rng([cfg.seed, 11])
        demos = demonstrations(
            self.shared, cfg.warm_steps, self.fixed, cfg.learners, cfg.warm_std, rng
        )
        record: dict[str, Any] = {"world_steps": cfg.warm_steps, "cells": cfg.n_cells}
        for agent, model in self.models.items():
            if not isinstance(model, PPO):
                raise TypeError(f"the warm start imitates with PPO's policy, got {type(model)}")
            d = demos[agent]
            losses = imitate(
                model,
                self.envs[agent],
                d,
                epochs=cfg.warm_epochs,
                batch_size=WARM_BATCH,
                std=cfg.warm_std,
            )
            record[agent] = {
                "episodes": int(d.dones.sum()),
                "script_success": float(d.successes.sum() / max(d.dones.sum(), 1)),
                "losses": losses,
            }
        text = json.dumps(json_ready(record), indent=2)
        (self.run_dir / "warm_start.json").write_text(text + "\n")
        self.shared.reset()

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

    def train(self, on_rollout: Callable[[int, dict[str, float]], None] | None = None) -> None:
        """Runs until every learner has ``config.timesteps`` steps; after each rollout and
        update, calls ``on_rollout`` (if given) with the steps so far and each learner's
        recent training success (as ``progress.json`` has them)."""
        cfg = self.config
        if not self._started:
            self._start()
            self._started = True
        total = cfg.timesteps
        done_steps = min(m.num_timesteps for m in self.models.values())
        bar = _progress(cfg.progress, total, done_steps)
        self._write_progress(done_steps)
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
                success = self._write_progress(steps)
                if on_rollout is not None:
                    on_rollout(steps, success)
                if cfg.checkpoint_every and (
                    steps // cfg.checkpoint_every > (steps - cfg.n_steps) // cfg.checkpoint_every
                    or steps >= total
                ):
                    self.checkpoint()
        finally:
            csv_file.close()
            bar(None)

    def _write_progress(self, steps: int, phase: str = "training") -> dict[str, float]:
        success = {a: float(np.mean(r)) for a, r in self._recent.items() if r}
        write_progress(self.run_dir, steps, self.config.timesteps, success, phase)
        return success

    def _rollout(self, writer: csv.DictWriter[str]) -> None:
        """One rollout of ``n_steps`` world steps: every learner's buffer fills. The
        learners' steps follow SB3's own ``collect_rollouts`` (sb3-contrib's for
        RecurrentPPO), interleaved."""
        for model in self.models.values():
            model.policy.set_training_mode(False)
            model.rollout_buffer.reset()
        cells = self.config.n_cells
        for _ in range(self.config.n_steps // cells):
            actions: dict[str, Any] = {}
            acted = {a: _act(m) for a, m in self.models.items()}
            for agent, (raw, _, _, _) in acted.items():
                actions[agent] = np.clip(raw, -1.0, 1.0)
            for agent, control in self.fixed.items():
                actions[agent] = control(agent, self.shared.obs[agent])
            outcome = self.shared.step(actions)
            for agent, s in outcome.items():
                self._log_step(agent, s, writer)
            for agent, model in self.models.items():
                raw, values, log_probs, state = acted[agent]
                self.views[agent].outcome = outcome[agent]
                env = self.envs[agent]
                env.step_async(actions[agent])
                new_obs, rewards, dones, infos = env.step_wait()
                model.num_timesteps += cells
                model._update_info_buffer(infos, dones)
                for c in np.flatnonzero(dones):
                    if infos[c].get("TimeLimit.truncated", False):
                        # Bootstrap a time-limit end with the value of its last observation.
                        obs = infos[c]["terminal_observation"]
                        terminal = model.policy.obs_to_tensor(obs)[0]
                        rewards[c] += model.gamma * _value(model, terminal, state, int(c))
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
            last = _values(model, obs, state, dones)
            model.rollout_buffer.compute_returns_and_advantage(last_values=last, dones=dones)

    def _log_step(self, agent: str, s: Step, writer: csv.DictWriter[str]) -> None:
        world = self.shared.world.config
        model = self.models.get(agent)
        for c, info in enumerate(s.infos):
            stats = self._episode_stats[(agent, c)]
            terminated = bool(s.terminated[c])
            stats.add(
                float(s.reward[c]), info, terminated, world.safety_radius, world.control_period
            )
            if terminated or s.truncated[c]:
                self.episodes[agent] += 1
                # The learner's step this episode ended at (cells count one step each).
                steps = model.num_timesteps + c + 1 if model else 0
                writer.writerow(stats.row(agent, self.episodes[agent], steps))
                if agent in self._recent:
                    self._recent[agent].append(stats.success)
                self._episode_stats[(agent, c)] = EpisodeStats()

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
            "world_rngs": [rng.bit_generator.state for rng in self.shared.rngs],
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
        d = saved_options(run / "config.json")
        if timesteps is not None:
            d["timesteps"] = timesteps
        self = cls(TrainConfig.from_dict(d), run, checkpoint=ckpt)
        with open(ckpt / "state.pkl", "rb") as f:
            state = pickle.load(f)
        for agent, model in self.models.items():
            model.num_timesteps = state["timesteps"][agent]
            model._n_updates = state["n_updates"][agent]
        self.episodes = state["episodes"]
        for rng, saved in zip(self.shared.rngs, state["world_rngs"], strict=True):
            rng.bit_generator.state = saved
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(state["numpy_rng"])  # noqa: NPY002
        truncate_log(run / "episodes.csv", state["episodes"])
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


def train_run(
    config: TrainConfig,
    run_dir: str | Path,
    on_rollout: Callable[[int, dict[str, float]], None] | None = None,
) -> None:
    """Trains ``config``'s run in ``run_dir`` to the end and saves its arms: from its last
    checkpoint if it has one (to ``config.timesteps``), from the start otherwise; then
    marks ``progress.json`` "trained" (after the arms are whole on disk). ``on_rollout`` as
    :meth:`Trainer.train`."""
    run = Path(run_dir)
    if (run / "checkpoint" / "state.pkl").is_file():
        trainer = Trainer.resume(run, config.timesteps)
    else:
        trainer = Trainer(config, run)
    try:
        trainer.train(on_rollout)
        trainer.save()
        trainer._write_progress(min(m.num_timesteps for m in trainer.models.values()), TRAINED)
    finally:
        trainer.close()


def _restored(directory: Path, env: VecEnv) -> PPO | RecurrentPPO:
    """A checkpointed arm's model on ``env``, and its normaliser's statistics put into
    ``env`` when it normalises."""
    if isinstance(env, VecNormalize):
        with open(directory / "vecnormalize.pkl", "rb") as f:
            saved = pickle.load(f)
        env.obs_rms, env.ret_rms = saved.obs_rms, saved.ret_rms
    return load_model(directory / "model.zip", env=env, device="cpu")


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


def _value(model: PPO | RecurrentPPO, obs: Any, state: Any, env: int) -> float:
    """The critic's value of ``obs`` (a tensor batch of one) of env ``env``, after its
    ``state`` for RecurrentPPO (the episode goes on: it is not a start)."""
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            vf = (
                state.vf[0][:, env : env + 1].contiguous(),
                state.vf[1][:, env : env + 1].contiguous(),
            )
            # sb3-contrib types its policy as SB3's base class; it is a recurrent one.
            recurrent_policy: Any = model.policy
            return float(recurrent_policy.predict_values(obs, vf, torch.zeros(1))[0])
        return float(model.policy.predict_values(obs)[0])


def _values(
    model: PPO | RecurrentPPO, obs: Any, state: Any, starts: npt.NDArray[np.bool_]
) -> torch.Tensor:
    """The critic's values (envs, 1) of a batch of observations, after ``state`` for
    RecurrentPPO."""
    with torch.no_grad():
        if isinstance(model, RecurrentPPO):
            recurrent_policy: Any = model.policy
            first = torch.tensor(starts, dtype=torch.float32)
            values: torch.Tensor = recurrent_policy.predict_values(obs, state.vf, first)
            return values
        out: torch.Tensor = model.policy.predict_values(obs)
        return out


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
