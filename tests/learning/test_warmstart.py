"""The warm start: each learner imitates the scripted controller before PPO. Its policy
then acts as the script does on the world's observations (the script's own action is the
oracle), reaches the box in held-out episodes as the script does, its normaliser holds
the demonstrations' statistics, its action noise is the configured one; a resumed run does
not imitate again."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from mldenv.learning import trainer as trainer_module
from mldenv.learning.arms import trained_world
from mldenv.learning.config import TrainConfig
from mldenv.learning.evaluation import evaluate
from mldenv.learning.trainer import Trainer
from mldenv.learning.warmstart import demonstrations, discounted_returns
from mldenv.world.controllers import scripted_action

OPTIONS: dict[str, Any] = {
    "cells": 4,
    "timesteps": 32,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "checkpoint_every": 0,
    "tensorboard": False,
    "human": False,
}


@pytest.fixture(scope="module")
def imitated(tmp_path_factory: pytest.TempPathFactory) -> Any:
    run = tmp_path_factory.mktemp("warm")
    t = Trainer(TrainConfig(**OPTIONS, warm_start=96, warm_epochs=40), run)
    yield t, run
    t.close()


def test_the_policy_acts_as_the_script_on_new_observations(imitated: Any) -> None:
    t, _ = imitated
    world = t.shared.world
    # A few steps on from the fresh start, under the script: states the fit has not seen.
    for _ in range(3):
        t.shared.step(
            {a: np.stack([scripted_action(world, a, c) for c in range(4)]) for a in t.models}
        )
    for agent, model in t.models.items():
        obs = t.envs[agent].normalize_obs(t.shared.obs[agent])
        action, _ = model.predict(obs, deterministic=True)
        script = np.stack([scripted_action(world, agent, c) for c in range(4)])
        assert np.abs(np.clip(action, -1, 1) - script).mean() < 0.15, agent
        assert torch.exp(model.policy.log_std).detach().numpy() == pytest.approx(0.3)


def test_the_normaliser_took_the_demonstrations(imitated: Any) -> None:
    t, run = imitated
    record = json.loads((run / "warm_start.json").read_text())
    assert record["world_steps"] == 96 and record["cells"] == 4
    for agent in t.models:
        rms = t.envs[agent].obs_rms["joint_positions"]
        # 96 steps of 4 cells (the running statistics start from a count of 1e-4).
        assert rms.count == pytest.approx(96 * 4)
        assert record[agent]["episodes"] > 0 and 0 <= record[agent]["script_success"] <= 1
        assert record[agent]["losses"]["action"] < 0.05


@pytest.mark.learning
def test_the_imitated_arms_reach_their_boxes(imitated: Any) -> None:
    t, run = imitated
    out = t.save(run / "saved")
    arms = (str(out / "robot_1"), str(out / "robot_2"))
    world = {**trained_world(arms[0]), "human": False, "dynamics": "kinematic"}
    learned = evaluate(*arms, episodes=8, **world)
    scripted = evaluate("scripted", "scripted", episodes=8, **world)
    for agent in t.models:
        want = scripted.metrics[agent]["success_rate"]
        assert learned.metrics[agent]["success_rate"] >= want - 0.25, agent


def test_demonstrations_record_each_learner_step_major(tmp_path: Path) -> None:
    t = Trainer(TrainConfig(**OPTIONS, warm_start=0, robot_2="idle"), tmp_path)
    try:
        demos = demonstrations(t.shared, 12, t.fixed, ["robot_1"])
    finally:
        t.close()
    assert set(demos) == {"robot_1"}
    d = demos["robot_1"]
    assert d.actions.shape == (12, 4, 6) and d.rewards.shape == d.dones.shape == (12, 4)
    assert d.obs["joint_positions"].shape == (12, 4, 6)
    assert (np.abs(d.actions) <= 1).all() and (d.successes <= d.dones).all()
    assert not (tmp_path / "warm_start.json").exists()


def test_a_resumed_run_does_not_imitate_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    t = Trainer(TrainConfig(**{**OPTIONS, "checkpoint_every": 32}, warm_start=4), tmp_path)
    try:
        t.train()
    finally:
        t.close()

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("imitated again")

    monkeypatch.setattr(trainer_module, "imitate", refuse)
    Trainer.resume(tmp_path, timesteps=64).close()


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"warm_start": -1}, "warm_start must be an integer >= 0 or None, got -1"),
        ({"warm_start": 8.5}, "warm_start must be an integer"),
        ({"warm_start": True}, "warm_start must be an integer"),
        ({"warm_start": 8, "policy": "recurrent"}, "warm_start must be 0 or None"),
        ({"warm_epochs": 0}, "warm_epochs must be >= 1"),
        ({"warm_std": 0.0}, "warm_std must be a finite number > 0"),
        ({"warm_std": math.inf}, "warm_std must be a finite number > 0"),
        ({"reward": "eq2"}, "reward must be one of"),
    ],
)
def test_bad_warm_start_options(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**options)


def test_defaults() -> None:
    assert TrainConfig().warm_steps == 512 and TrainConfig(policy="recurrent").warm_steps == 0
    # Fewer, larger minibatches after a warm start; from scratch more updates a rollout.
    assert TrainConfig().n_batch == 256 and TrainConfig(warm_start=0).n_batch == 64
    assert TrainConfig(n_steps=128).n_batch == 128 and TrainConfig(batch_size=32).n_batch == 32
    assert TrainConfig().reward == "wait" and TrainConfig(reward="paper").reward == "paper"
    assert TrainConfig().scenario == ("default", "in_the_way", "crossing", "lingering")
    assert TrainConfig(fixed_path=True).scenario == "default"


def test_discounted_returns_by_hand() -> None:
    # Two cells, gamma 0.5. Cell 0: an episode ending in success at step 1, then one cut by
    # the time limit at step 3. Cell 1: one still running at the end.
    rewards = np.array([[1.0, 1.0], [2.0, 1.0], [4.0, 1.0], [8.0, 1.0]])
    dones = np.array([[False, False], [True, False], [False, False], [True, False]])
    successes = np.array([[False, False], [True, False], [False, False], [False, False]])
    returns, known = discounted_returns(rewards, dones, successes, 0.5)
    assert returns[:, 0] == pytest.approx([1 + 0.5 * 2, 2, 4 + 0.5 * 8, 8])
    assert known[:, 0].tolist() == [True, True, False, False]
    assert not known[:, 1].any()
