"""The benchmark harness runs end to end and its ratios mean what the table says."""

from __future__ import annotations

from pathlib import Path

import pytest

from mldenv.bench import env as env_suite
from mldenv.bench import timing
from mldenv.bench.camera import run_camera
from mldenv.bench.env import run_env
from mldenv.bench.geometry import format_table, run_geometry
from mldenv.bench.perception import run_perception
from mldenv.bench.run import main
from mldenv.world.scenarios import SCENARIOS


def test_geometry_suite_runs_and_reports_ratios(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(timing, "SETTLE_S", 0.0)
    rows = run_geometry([600], [0.2], repeat=1, budget=1.0)
    cases = {r.case for r in rows}
    assert cases == {"dbscan n=600 eps=0.2", "nearest 4 joints n=600", "transform n=600"}
    for r in rows:
        assert r.median_s > 0
        assert r.ratio is not None
        if r.contender == "mldenv":
            assert r.ratio == 1.0
    notes = {(r.case, r.contender): r.note for r in rows}
    assert notes[("dbscan n=600 eps=0.2", "scikit-learn DBSCAN")] == "labels identical"
    assert notes[("transform n=600", "NumPy points @ R.T + t")] == "agrees"
    assert notes[("nearest 4 joints n=600", "SciPy cKDTree build + query")] == "indices identical"
    table = format_table(rows)
    assert table.count("\n") == len(rows) + 1


def test_command_line_writes_the_table(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(timing, "SETTLE_S", 0.0)
    out = tmp_path / "b.md"
    argv = ["geometry", "--sizes", "300", "--eps", "0.2", "--repeat", "1", "--output", str(out)]
    assert main(argv) == 0
    text = out.read_text()
    assert "python -m mldenv.bench geometry --sizes 300" in text
    assert "| dbscan n=300 eps=0.2 | mldenv |" in text


def test_camera_and_perception_suites_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(timing, "SETTLE_S", 0.0)
    table = run_camera(frames=1, steps=3)
    assert "| 160 x 120 |" in table and "| 640 x 480 |" in table
    assert "| privileged | " in table and "| camera_labels, rust |" in table
    table = run_perception(3, ["privileged", "camera_labels"], 256)
    rows = [r for r in table.splitlines() if r.startswith("| camera_labels")]
    assert len(rows) == 1 and rows[0].count("%") == 7


def test_env_suite_alternates_and_counts_physics(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(timing, "SETTLE_S", 0.0)
    monkeypatch.setattr(env_suite, "optional", lambda name: None)
    single, batched, resets, shield = run_env(steps=5, copies=2).split("\n\n")
    rows = [r.split("|")[1:-1] for r in single.splitlines()[2:]]
    assert [r[0].split()[1] for r in rows] == ["physics", "kinematic", "physics", "kinematic"]
    for r in rows:
        assert float(r[1]) > 0 and r[3].strip() == "n/a"
        share = int(r[5].strip().rstrip("%"))
        # The kinematic mode never calls stepSimulation; the physics mode spends most there.
        assert (0 < share < 100) if "physics" in r[0] else share == 0
    assert rows[0][2].strip() == "1.00x"
    rows = [r.split("|")[1:-1] for r in batched.splitlines()[2:]]
    assert "SyncVectorEnv" in rows[0][0] and "SharedWorkspaceVectorEnv(2)" in rows[1][0]
    assert rows[0][2].strip() == "1.00x" and float(rows[1][1]) > 0
    rows = [r.split("|")[1:-1] for r in resets.splitlines()[2:]]
    assert [r[0].strip() for r in rows] == list(SCENARIOS)
    assert rows[0][2].strip() == "1.00x" and all(float(r[1]) > 0 for r in rows)
    rows = [r.split("|")[1:-1] for r in shield.splitlines()[2:]]
    assert [r[0].strip().endswith(", ssm") for r in rows] == [False, False, True, True]
    assert [r[3].strip() == "-" for r in rows] == [True, True, False, False]
    for r in rows[2:]:
        # Time in the monitor: some, and less than the whole step.
        assert float(r[3]) > 0 and 0 < float(r[4].strip().rstrip("%")) < 100
    assert all(float(r[1]) > 0 for r in rows)


def test_env_runner_counts_every_copy_of_a_vector_env() -> None:
    from mldenv.envs.vector import SharedWorkspaceVectorEnv

    venv = SharedWorkspaceVectorEnv(3)
    try:
        runner = timing.EnvRunner(venv, None, vector=True)
        runner.run(2)
        assert runner.steps == 6 and runner.physics == [0.0]
    finally:
        venv.close()


def test_env_runner_adds_up_blocks_and_forgets_the_warm_up() -> None:
    import gymnasium as gym

    env = gym.make("mldenv/SharedWorkspace-v0")
    try:
        runner = timing.EnvRunner(env, env.unwrapped.world.sim)
        runner.warm_up(3)
        assert (runner.steps, runner.wall, runner.physics[0]) == (0, 0.0, 0.0)
        runner.run(2)
        runner.run(2)
        assert runner.steps == 4
        # One timer around PyBullet's stepping however many blocks ran.
        assert 0 < runner.physics[0] < runner.wall
    finally:
        env.close()


def test_train_suite_keeps_the_best_run_and_compares_with_physics(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from mldenv.bench import train

    rates = iter([100.0, 500.0, 200.0, 800.0, 120.0, 400.0, 150.0, 900.0])
    # Per minibatch, the two repeats' rates: the best of them is kept. The from-scratch
    # minibatch (64) is the LSTM's kinematic contender, not timed again.
    batched = {128: iter([550.0, 450.0]), 256: iter([700.0, 800.0])}

    def fake(
        policy: str, dynamics: str, steps: int, workdir: Path, batch_size: int | None = None
    ) -> tuple[float, ...]:
        rate = next(rates) if batch_size is None else next(batched[batch_size])
        return rate, 0.5, 0.25, 16 if dynamics == "kinematic" else 1

    monkeypatch.setattr(train, "_train_once", fake)
    policies, minibatches = train.run_train(64, repeat=2).split("\n\n")
    rows = [r.split("|")[1:-1] for r in policies.splitlines()[2:]]
    got = {(r[0].strip(), r[1].strip()): (r[3].strip(), r[4].strip()) for r in rows}
    sizes = {int(r.split("|")[1]): r.split("|")[2:4] for r in minibatches.splitlines()[2:]}
    assert {k: (v[0].strip(), v[1].strip()) for k, v in sizes.items()} == {
        64: ("500", "1.00x"),
        128: ("550", "1.10x"),
        256: ("800", "1.60x"),
    }
    # Best of two per contender; the ratio against the same policy's physics run.
    assert got == {
        ("PPO + lstm", "physics"): ("120", "1.00x"),
        ("PPO + lstm", "kinematic"): ("500", "4.17x"),
        ("PPO + mlp", "physics"): ("200", "1.00x"),
        ("PPO + mlp", "kinematic"): ("900", "4.50x"),
    }


def test_profile_suite_names_the_native_calls_and_splits_the_step() -> None:
    from mldenv.bench.profile import profile_shares, run_profile

    p = profile_shares(30)
    # The cell's period is the largest native call of a kinematic step.
    top = next(iter(p["rust"]))
    assert "advance" in top and "KinematicCells" in top
    assert all(p[k] > 0 for k in ("plain", "numpy", "python"))
    table = run_profile(20)
    assert "| `KinematicCells.advance` |" in table and "| Python |" in table
    shares = [int(r.split("|")[3].strip().rstrip("%")) for r in table.splitlines() if "% |" in r]
    assert 98 <= sum(shares) <= 102
    with pytest.raises(ValueError, match="steps must be >= 1, got 0"):
        profile_shares(0)
