"""The lock-step trainer: SB3 conventions of the arm views, short runs end to end,
determinism, save / load, checkpoints and resume; and a learning sanity check."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mldenv.learning.arms import ArmPolicy
from mldenv.learning.config import TrainConfig
from mldenv.learning.episodes import read_episodes
from mldenv.learning.lockstep import AgentVecEnv, SharedWorld, row
from mldenv.learning.progress import TRAINED
from mldenv.learning.trainer import Trainer, train_run
from mldenv.world.config import WorkspaceConfig

TINY: dict[str, Any] = {
    "cells": 2,
    "timesteps": 64,
    "n_steps": 32,
    "batch_size": 32,
    "n_epochs": 1,
    "episode_steps": 10,
    "checkpoint_every": 0,
    "tensorboard": False,
    "warm_start": 4,
    "warm_epochs": 1,
}


def _trainer(tmp: Path, **kw: Any) -> Trainer:
    return Trainer(TrainConfig(**{**TINY, **kw}), tmp)


WORLDS = [("physics", 1), ("kinematic", 3)]


@pytest.mark.parametrize(("dynamics", "cells"), WORLDS)
def test_shared_world_restarts_one_arm_and_keeps_the_other(dynamics: str, cells: int) -> None:
    world = SharedWorld(WorkspaceConfig(dynamics=dynamics), episode_steps=3, seed=0, cells=cells)
    still = {a: np.zeros((cells, 6)) for a in ("robot_1", "robot_2")}
    try:
        world.reset()
        world.steps[:] = 0  # the cells' staggered starts (tested below) set aside
        world.steps[0, 0] = 1  # robot_1 of cell 0 started its episode one step earlier
        for _ in range(2):
            out = world.step(still)
        assert out["robot_1"].truncated[0] and not out["robot_2"].truncated.any()
        assert not out["robot_1"].truncated[1:].any()
        assert "terminal_observation" in out["robot_1"].infos[0]
        assert world.steps[0].tolist() == [0, 2] and (world.steps[1:] == 2).all()
        out = world.step(still)
        assert out["robot_2"].truncated.all() and world.steps[0].tolist() == [1, 0]
    finally:
        world.close()


def test_cells_first_episodes_are_staggered() -> None:
    world = SharedWorld(WorkspaceConfig(dynamics="kinematic"), episode_steps=8, seed=0, cells=4)
    still = {a: np.zeros((4, 6)) for a in ("robot_1", "robot_2")}
    try:
        world.reset()
        # Cell c's first episodes are c / 4 of the way through: they end 2 steps apart.
        assert world.steps.tolist() == [[0, 0], [2, 2], [4, 4], [6, 6]]
        ends = []
        for _ in range(8):
            ends.append(world.step(still)["robot_1"].truncated.copy())
        assert [int(np.flatnonzero(e)[0]) for e in ends if e.any()] == [3, 2, 1, 0]
    finally:
        world.close()


@pytest.mark.parametrize(("dynamics", "cells"), WORLDS)
def test_agent_view_speaks_sb3(dynamics: str, cells: int) -> None:
    world = SharedWorld(WorkspaceConfig(dynamics=dynamics), episode_steps=2, seed=0, cells=cells)
    still = {a: np.zeros((cells, 6)) for a in ("robot_1", "robot_2")}
    try:
        world.reset()
        world.steps[:] = 0
        view = AgentVecEnv(world, "robot_1")
        first = view.reset()
        assert first["obstacle_points"].shape == (cells, 8, 4, 3)
        with pytest.raises(RuntimeError, match="not stepped"):
            view.step_wait()
        infos: list[dict[str, Any]] = []
        for _ in range(2):
            view.outcome = world.step(still)["robot_1"]
            _, rewards, dones, infos = view.step_wait()
        assert dones.tolist() == [True] * cells and rewards.shape == (cells,)
        assert infos[0]["TimeLimit.truncated"] and infos[0]["episode"]["l"] == 2
        assert "terminal_observation" in infos[0]
    finally:
        world.close()


@pytest.mark.parametrize("policy", ["lstm", "mlp", "recurrent"])
def test_short_run_end_to_end_and_save_load(tmp_path: Path, policy: str) -> None:
    # RecurrentPPO's LSTM over time is not imitated: its default is no warm start.
    t = _trainer(tmp_path, policy=policy, warm_start=None if policy == "recurrent" else 4)
    try:
        t.train()
        assert {a: m.num_timesteps for a, m in t.models.items()} == {
            "robot_1": 64,
            "robot_2": 64,
        }
        out = t.save()
        obs = row(t.shared.obs["robot_1"], 0)
        batch = {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else obs[None]
        norm = t.envs["robot_1"].normalize_obs(batch)  # type: ignore[attr-defined]
        expected, _ = t.models["robot_1"].predict(norm, deterministic=True)
    finally:
        t.close()
    arm = ArmPolicy.load(out / "robot_1")
    np.testing.assert_array_equal(arm(obs), np.asarray(expected, np.float32).reshape(6))
    episodes = read_episodes(tmp_path / "episodes.csv")
    assert [r["episode"] for r in episodes["robot_1"]] == list(range(1, 7))
    # Failures run their 10 steps, but cell 1's first episode, which started halfway.
    lengths = [r["length"] for r in episodes["robot_1"] if not r["success"]]
    assert set(lengths) <= {5, 10} and lengths.count(5) <= 1


def test_same_seed_same_rollouts_other_seed_other(tmp_path: Path) -> None:
    def first_rollout(seed: int, name: str) -> tuple[np.ndarray, np.ndarray]:
        t = _trainer(tmp_path / name, timesteps=32, seed=seed)
        try:
            t.train()
            buf = t.models["robot_2"].rollout_buffer
            return buf.actions.copy(), buf.rewards.copy()  # type: ignore[attr-defined]
        finally:
            t.close()

    a, b, c = first_rollout(3, "a"), first_rollout(3, "b"), first_rollout(4, "c")
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_one_arm_learns_beside_a_scripted_or_frozen_mate(tmp_path: Path) -> None:
    t = _trainer(tmp_path / "scripted", robot_2="scripted", timesteps=32)
    try:
        t.train()
        assert list(t.models) == ["robot_1"]
        trained = t.save()
    finally:
        t.close()
    _trainer(tmp_path / "unused").close()  # closing an untrained trainer is fine
    t = _trainer(tmp_path / "mate", robot_1=str(trained / "robot_1"), robot_2="learn", timesteps=32)
    try:
        t.train()
        assert list(t.models) == ["robot_2"]
    finally:
        t.close()


def test_resume_after_a_kill_loses_no_steps_or_episodes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    t = _trainer(run, timesteps=96, checkpoint_every=64, tensorboard=True)
    try:
        t.train()  # checkpoints at 64 and 96; pretend it was killed after 96 without one
    finally:
        t.close()
    # The kill: the checkpoint says 64 steps, the log went on to 96.
    t = Trainer.resume(run, timesteps=96)
    try:
        assert t.models["robot_1"].num_timesteps == 96
    finally:
        t.close()
    ckpt = run / "checkpoint"
    assert (ckpt / "robot_1" / "model.zip").is_file() and (ckpt / "state.pkl").is_file()
    t = Trainer.resume(run, timesteps=160)
    try:
        t.train()
        assert {m.num_timesteps for m in t.models.values()} == {160}
    finally:
        t.close()
    episodes = read_episodes(run / "episodes.csv")
    for rows in episodes.values():
        assert [r["episode"] for r in rows] == list(range(1, len(rows) + 1))
        steps = [r["timesteps"] for r in rows]
        assert steps == sorted(steps) and steps[-1] <= 160
    assert any((run / "tb" / "robot_1").rglob("events.out.tfevents.*"))


def test_resume_cuts_the_log_back_to_the_checkpoint(tmp_path: Path) -> None:
    run = tmp_path / "run"
    t = _trainer(run, timesteps=64, checkpoint_every=32)
    t.train()
    t.close()
    with open(run / "episodes.csv", "a", newline="") as f:
        # Episodes the killed run logged after its last checkpoint.
        csv.writer(f).writerow(["robot_1", 99, 70, -1, 10, 0, 1, 1, 0, 0, 0, 0])
    Trainer.resume(run).close()
    assert all(r["episode"] != 99 for r in read_episodes(run / "episodes.csv")["robot_1"])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"policy": "gru"}, "policy must be"),
        ({"robot_1": "nowhere", "robot_2": "idle"}, "robot_1 must be"),
        ({"robot_1": "idle", "robot_2": "scripted"}, "at least one"),
        ({"timesteps": 0}, "timesteps must be"),
        ({"batch_size": 0}, "batch_size must be >= 1 or None, got 0"),
        ({"pi": ()}, "pi must hold"),
        ({"action_scale": 2.0}, "action_scale"),
        ({"gamma": 0.0}, r"gamma must be a finite number in \(0.0, 1.0\], got 0.0"),
        ({"gamma": 1.01}, "gamma must be"),
        ({"gae_lambda": -0.1}, r"gae_lambda must be a finite number in \[0.0, 1.0\]"),
        ({"learning_rate": float("nan")}, "learning_rate must be a finite number"),
        ({"clip_range": float("inf")}, r"clip_range must be a finite number in \(0.0, inf\)"),
        ({"ent_coef": -0.01}, r"ent_coef must be a finite number in \[0.0, inf\), got -0.01"),
        ({"scenario": "stampede"}, "scenario must be among"),
        ({"scenario": ("default", "mate_passing")}, "robot_2 cannot learn"),
        ({"shield": "iso"}, "shield must be None or 'ssm'"),
    ],
)
def test_bad_config(options: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrainConfig(**options)


def test_arms_learn_among_a_mix_of_scenarios(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, scenario=["in_the_way", "two_people"])
    try:
        world = trainer.shared.world
        assert world.config.scenario == ("in_the_way", "two_people")
        assert len(world.people) == 2
        trainer.train()
        # A walk renewed while the arms learn comes from the mix too: every walk of
        # the in-the-way family stops by a box for 4 to 9 s, the crossings for 2 to 4.
        for cell in range(world.cells):
            assert all(2.0 <= w.pause <= 9.0 for w in world._walks[cell])
    finally:
        trainer.close()
    saved = json.loads((tmp_path / "config.json").read_text())
    assert saved["scenario"] == ["in_the_way", "two_people"]


def test_unknown_option_is_named() -> None:
    with pytest.raises(ValueError, match=r"unknown training options \['lr'\]"):
        TrainConfig.from_dict({"lr": 1.0})


def test_resume_without_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        Trainer.resume(tmp_path)


@pytest.mark.learning
def test_lstm_policy_improves_its_return(tmp_path: Path) -> None:
    """No person, mate idle, one arm: the mean return of the last 1,000 steps' episodes
    clearly beats the first 1,000's."""
    t = Trainer(
        TrainConfig(
            timesteps=6144,
            robot_2="idle",
            human=False,
            warm_start=0,
            checkpoint_every=0,
            tensorboard=False,
            seed=0,
        ),
        tmp_path,
    )
    try:
        t.train()
    finally:
        t.close()
    rows = read_episodes(tmp_path / "episodes.csv")["robot_1"]
    # Episodes of full length only: the cells' staggered first episodes are shorter.
    whole = [r for r in rows if r["length"] == 40 or r["success"]]
    first = np.mean([r["return"] for r in whole if r["timesteps"] <= 1000])
    last = np.mean([r["return"] for r in whole if r["timesteps"] > 5144])
    assert last > first + 5.0, (first, last)


def test_a_new_run_starts_a_new_log(tmp_path: Path) -> None:
    (tmp_path / "episodes.csv").write_text("stale\n")
    _trainer(tmp_path).close()
    assert not (tmp_path / "episodes.csv").exists()


def test_camera_source_trains_and_is_remembered_for_evaluation(tmp_path: Path) -> None:
    from mldenv.learning.arms import trained_world

    t = _trainer(tmp_path, obstacle_source="camera_labels", cells=1)
    try:
        assert t.shared.world.config.obstacle_source == "camera_labels"
        t.train()
        out = t.save()
    finally:
        t.close()
    assert trained_world(str(out / "robot_1"))["obstacle_source"] == "camera_labels"


def test_the_experiment_refuses_an_unknown_shield() -> None:
    from mldenv.learning.experiment import ExperimentConfig

    with pytest.raises(ValueError, match="shield must be None or 'ssm'"):
        ExperimentConfig(shield="iso")
    assert ExperimentConfig(shield="ssm").scenario_runs["shield"] == "ssm"


def test_train_run_reports_each_rollout_and_marks_the_run_trained(tmp_path: Path) -> None:
    run = tmp_path / "run"
    reports: list[tuple[int, dict[str, float]]] = []
    config = TrainConfig(**{**TINY, "timesteps": 96, "checkpoint_every": 32})
    train_run(config, run, lambda steps, success: reports.append((steps, dict(success))))
    # One report per 32-step rollout, as progress.json had them, the last at the end.
    assert [s for s, _ in reports] == [32, 64, 96]
    assert all(set(success) <= {"robot_1", "robot_2"} for _, success in reports)
    progress = json.loads((run / "progress.json").read_text())
    assert progress["phase"] == TRAINED and progress["steps"] == 96
    assert progress["success"] == reports[-1][1]
    assert (run / "robot_1" / "model.zip").is_file() and (run / "robot_2" / "model.zip").is_file()
    # Again to a longer total: it goes on from the checkpoint at 96 (a new run would
    # start a new log), not from the start.
    before = read_episodes(run / "episodes.csv")["robot_1"]
    train_run(TrainConfig(**{**TINY, "timesteps": 128, "checkpoint_every": 32}), run)
    assert json.loads((run / "progress.json").read_text())["steps"] == 128
    after = read_episodes(run / "episodes.csv")["robot_1"]
    assert after[: len(before)] == before and len(after) > len(before)
