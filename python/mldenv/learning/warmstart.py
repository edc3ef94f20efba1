"""The warm start: before PPO, each learning arm's policy imitates the scripted controller
(joint-space pursuit of the pose above its box) on episodes of the training world, and its
critic learns those episodes' returns under the run's reward.

Why: from a random policy, whether an arm ever finds its box decided a run more than its
reward or its budget (robot-1 on ``default`` at 300k steps: 100% in one seed, 82% in
another; among the scenario families from the start, 0% to 60%), and with a person in the
way an arm that has not yet learned to reach cannot learn to wait. Imitation gives every
seed the reach in seconds; PPO then learns, under the reward, what the script does not
know: when to hold back. The script is person-blind, so what is imitated carries no
safety: that comes from the reward alone.

The normaliser (``VecNormalize``) first takes the demonstrations' statistics, so the
imitated policy sees the observations PPO will give it; the policy's action noise is then
set to ``std`` (PPO's initial 1.0 would bury the imitated reach in noise).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from mldenv.learning.arms import BatchController, batch_controller
from mldenv.learning.lockstep import SharedWorld, row
from mldenv.sim.cell import AGENTS

__all__ = ["Demonstrations", "demonstrations", "discounted_returns", "imitate"]

FloatArray = npt.NDArray[np.float64]


@dataclass
class Demonstrations:
    """One arm's scripted episodes in every cell, step-major: ``T`` world steps of ``N``
    cells."""

    obs: Any
    """The observations acted from: a dict of (T, N, ...) arrays, or (T, N, D) flat."""
    actions: npt.NDArray[np.float32]
    """(T, N, 6) the script's actions, in [-1, 1]."""
    rewards: FloatArray
    """(T, N) the run's reward of each step."""
    dones: npt.NDArray[np.bool_]
    """(T, N) whether the arm's episode ended at the step (success or time limit)."""
    successes: npt.NDArray[np.bool_]
    """(T, N) whether it ended there in success."""


def demonstrations(
    shared: SharedWorld,
    steps: int,
    others: Mapping[str, BatchController],
    learners: list[str],
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> dict[str, Demonstrations]:
    """Runs ``shared`` for ``steps`` world steps with every learner scripted and the other
    arms under their own controllers (``others``), recording each learner's steps.

    With ``noise``, each learner executes the script's action plus Gaussian noise of that
    standard deviation (drawn from ``rng``) while the script's own action is recorded: the
    demonstrations then also show how the script recovers from where an imperfect
    imitation drifts to (near a box's rim, off the straight path), which the noiseless
    script's do not: imitating those, robot-2 reached its box in 44% of held-out episodes
    (2 seeds, 512 steps of 16 cells) and touched its box in 46%."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if not (math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite number >= 0, got {noise}")
    if noise and rng is None:
        raise ValueError("noise needs a generator (rng)")
    n = shared.cells
    # The script draws nothing: its seed is unused.
    scripted = batch_controller("scripted", shared.world, n, 0)
    record: dict[str, dict[str, list[Any]]] = {
        a: {"obs": [], "actions": [], "rewards": [], "dones": [], "successes": []} for a in learners
    }
    for _ in range(steps):
        actions: dict[str, npt.ArrayLike] = {}
        script: dict[str, FloatArray] = {}
        for agent in AGENTS:
            if agent in record:
                script[agent] = np.asarray(scripted(agent, shared.obs[agent]))
                shaken = script[agent]
                if noise:
                    assert rng is not None  # checked above
                    shaken = shaken + rng.normal(0.0, noise, (n, 6))
                actions[agent] = np.clip(shaken, -1.0, 1.0)
            else:
                actions[agent] = others[agent](agent, shared.obs[agent])
        before = shared.obs
        outcome = shared.step(actions)
        for agent, rec in record.items():
            s = outcome[agent]
            rec["obs"].append(before[agent])
            rec["actions"].append(script[agent].astype(np.float32))
            rec["rewards"].append(s.reward)
            rec["dones"].append(s.terminated | s.truncated)
            rec["successes"].append(s.terminated)
    out = {}
    for agent, rec in record.items():
        out[agent] = Demonstrations(
            _stacked(rec["obs"]),
            *(np.stack(rec[k]) for k in ("actions", "rewards", "dones", "successes")),
        )
    return out


def imitate(
    model: PPO,
    env: VecEnv,
    demos: Demonstrations,
    *,
    epochs: int,
    batch_size: int,
    std: float,
    learning_rate: float = 1e-3,
) -> dict[str, float]:
    """Fits ``model``'s policy mean to ``demos``' actions and its critic to their
    discounted returns (:func:`discounted_returns`, the model's ``gamma``; steps without
    a known return train the policy only), the observations and rewards
    normalised as ``env`` (a ``VecNormalize``, whose statistics take the demonstrations
    first) will give them; then sets the action noise to ``std``. Minibatches are drawn
    with torch's generator (seeded by the run). Returns the last epoch's mean action and
    value losses (the value's NaN where no episode ended)."""
    t, n = demos.rewards.shape
    obs, rewards = demos.obs, demos.rewards
    if isinstance(env, VecNormalize):
        obs, rewards = _normalised(env, demos)
    if epochs < 1 or batch_size < 1:
        raise ValueError(f"epochs and batch_size must be >= 1, got {epochs} and {batch_size}")
    if not (math.isfinite(std) and std > 0):
        raise ValueError(f"std must be a finite number > 0, got {std}")
    returns, valid = discounted_returns(rewards, demos.dones, demos.successes, model.gamma)
    flat_obs = _flat(obs, t * n)
    actions = torch.as_tensor(demos.actions.reshape(t * n, 6))
    targets = torch.as_tensor(returns.reshape(-1), dtype=torch.float32)
    known = torch.as_tensor(valid.reshape(-1))
    policy = model.policy
    optimiser = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    policy.set_training_mode(True)
    losses = {"action": math.nan, "value": math.nan}
    for _ in range(epochs):
        order = torch.randperm(t * n).numpy()
        sums = np.zeros(3)
        for start in range(0, len(order), batch_size):
            batch = order[start : start + batch_size]
            tensors = policy.obs_to_tensor(row(flat_obs, batch))[0]
            gaussian: Any = policy.get_distribution(tensors).distribution
            action_loss = torch.nn.functional.mse_loss(gaussian.mean, actions[batch])
            with_return = known[batch]
            value = policy.predict_values(tensors).flatten()[with_return]
            value_loss = (
                torch.nn.functional.mse_loss(value, targets[batch][with_return])
                if len(value)
                else torch.zeros(())
            )
            optimiser.zero_grad()
            torch.autograd.backward(action_loss + 0.5 * value_loss)
            optimiser.step()
            sums += (action_loss.item() * len(batch), value_loss.item() * len(value), len(value))
        value_mean = sums[1] / sums[2] if sums[2] else math.nan
        losses = {"action": sums[0] / len(order), "value": value_mean}
    policy.set_training_mode(False)
    with torch.no_grad():
        policy.log_std.fill_(math.log(std))
    return losses


def discounted_returns(
    rewards: npt.ArrayLike,
    dones: npt.ArrayLike,
    successes: npt.ArrayLike,
    gamma: float,
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Each step's discounted return to its episode's end, (T, N) step-major, and whether
    it is known: only in episodes that ended in success (terminated). One cut by the time
    limit goes on past the cut in PPO's view (it bootstraps with the value of the last
    observation), and one still running at the end has no end here: their steps' returns
    are unknown."""
    r = np.asarray(rewards, dtype=float)
    done, success = np.asarray(dones, dtype=bool), np.asarray(successes, dtype=bool)
    returns = np.zeros_like(r)
    known = np.zeros(r.shape, dtype=bool)
    running = np.zeros(r.shape[1:])
    ends_in_success = np.zeros(r.shape[1:], dtype=bool)
    for i in range(len(r) - 1, -1, -1):
        running = np.where(done[i], 0.0, running * gamma) + r[i]
        ends_in_success = np.where(done[i], success[i], ends_in_success)
        returns[i], known[i] = running, ends_in_success
    return returns, known


def _normalised(env: VecNormalize, demos: Demonstrations) -> tuple[Any, FloatArray]:
    """The demonstrations' observations and rewards as ``env`` normalises them, after its
    running statistics have taken them in step order (as if it had stepped them)."""
    for i in range(demos.rewards.shape[0]):
        step_obs = row(demos.obs, i)
        if env.norm_obs:
            if isinstance(env.obs_rms, dict):
                for key, rms in env.obs_rms.items():
                    rms.update(step_obs[key])
            else:
                env.obs_rms.update(step_obs)
        env.returns = env.returns * env.gamma + demos.rewards[i]
        env.ret_rms.update(env.returns)
        env.returns[demos.dones[i]] = 0.0
    # Training starts new episodes: no return is running into them.
    env.returns = np.zeros(env.num_envs)
    # Both are elementwise over the leading (step, cell) axes.
    return env.normalize_obs(demos.obs), env.normalize_reward(demos.rewards).astype(float)


def _stacked(steps: list[Any]) -> Any:
    """Per-step observations (dicts of arrays, or arrays) stacked on a new leading axis."""
    if isinstance(steps[0], dict):
        return {k: np.stack([o[k] for o in steps]) for k in steps[0]}
    return np.stack(steps)


def _flat(obs: Any, rows: int) -> Any:
    if isinstance(obs, dict):
        return {k: v.reshape(rows, *v.shape[2:]) for k, v in obs.items()}
    return obs.reshape(rows, *obs.shape[2:])
