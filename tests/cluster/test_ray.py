"""Ray: the experiment's runs as Ray tasks (the same results as the local runner, a killed
driver started again redoes no finished run), a sweep of ``train`` as Tune trials, the
two-arm env trained by RLlib with 0 and 2 env runners, the embedded Ray on the loopback
interface only, and bad input named.

Every test starts its own local Ray (in this process, or in the command it runs) and
stops it; subprocesses are bounded in time and killed with their process group.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ray = pytest.importorskip("ray", reason='the Ray tests need the extra: pip install "mldenv[ray]"')
#: Each test ends by itself or fails here: none waits on Ray for ever.
pytestmark = pytest.mark.timeout(300)

from mldenv.cli import main  # noqa: E402  (after the skip: these need Ray)
from mldenv.cluster import RayExecutor, ray_session, sweep  # noqa: E402
from mldenv.cluster.rllib import ENV_NAME, env_creator, ppo_config  # noqa: E402
from tests.cli.test_cli import TOML  # noqa: E402  (the CLI tests' tiny budget)

#: A tiny experiment: one condition, the kinematic mode only, one scenario.
TINY = [
    "--timesteps", "32", "--eval-episodes", "1", "--eval-dynamics", "kinematic",
    "--scenarios", "in_the_way", "--scenario-episodes", "1", "--conditions", "person",
    "--quiet",
]  # fmt: skip
#: What differs between two runs of the same seeds: wall times.
TIMES = {"train_seconds", "seconds", "wall_seconds"}


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    (tmp_path / "tiny.toml").write_text(TOML)
    return tmp_path / "tiny.toml"


def untimed(value: object) -> object:
    """``value`` (parsed JSON) without its wall times."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if k not in TIMES}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value


def results(out: Path) -> dict[str, object]:
    """Every result file of an experiment's output, by relative path: JSON without wall
    times, CSV as text (the plots and the report, which states the runner, left out)."""
    files: dict[str, object] = {}
    for path in sorted(out.rglob("*")):
        rel = str(path.relative_to(out))
        if path.suffix == ".json" and path.name not in ("timing.json", "progress.json"):
            files[rel] = untimed(json.loads(path.read_text()))
        elif path.suffix == ".csv":
            files[rel] = path.read_text()
    return files


def test_reproduce_on_ray_equals_the_local_runner(tmp_path: Path, tiny: Path) -> None:
    base = ["reproduce", "--config", str(tiny), "--seeds", "2", "--workers", "2", *TINY]
    assert main([*base, "--output", str(tmp_path / "local")]) == 0
    assert main([*base, "--output", str(tmp_path / "ray"), "--ray"]) == 0
    local, on_ray = results(tmp_path / "local"), results(tmp_path / "ray")
    assert "runs/person/seed1/evaluation.json" in local
    assert "baselines" in " ".join(local) and "runs/person/seed0/episodes.csv" in local
    assert local.keys() == on_ray.keys()
    for name in local:
        assert on_ray[name] == local[name], name
    report = (tmp_path / "ray" / "report.md").read_text()
    assert "each run a Ray task of 1 CPU on a local Ray of 2 CPUs" in report
    assert "2 runs at a time in local processes" in (tmp_path / "local" / "report.md").read_text()
    assert not ray.is_initialized(), "the command stops the Ray it started"


def _finished(run: Path) -> bool:
    progress = run / "progress.json"
    return progress.is_file() and json.loads(progress.read_text())["phase"] == "done"


@pytest.fixture
def process_group() -> Iterator[list[subprocess.Popen[bytes]]]:
    """Started processes, each in a group of its own, killed with it at the end."""
    started: list[subprocess.Popen[bytes]] = []
    yield started
    for proc in started:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)


def test_a_killed_driver_started_again_redoes_no_finished_run(
    tmp_path: Path, tiny: Path, process_group: list[subprocess.Popen[bytes]]
) -> None:
    out = tmp_path / "results"
    # 400 steps (13 rollouts): long enough that the second run is still training when
    # the first one finishes with one run at a time.
    args = ["reproduce", "--config", str(tiny), "--seeds", "2", "--workers", "1", *TINY]
    args[args.index("--timesteps") + 1] = "400"
    cmd = [sys.executable, "-m", "mldenv", *args, "--output", str(out), "--ray"]
    driver = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    process_group.append(driver)
    runs = [out / "runs" / "person" / f"seed{s}" for s in range(2)]
    deadline = time.monotonic() + 240
    while not any(_finished(r) for r in runs):
        assert driver.poll() is None, "the driver ended before a run finished"
        assert time.monotonic() < deadline, "no run finished in 240 s"
        time.sleep(0.2)
    driver.kill()  # the driver alone, as a crash would
    driver.wait(timeout=30)
    # Its workers too before the driver starts again (a cluster ends a dead driver's tasks
    # in its own time; two runs writing one directory is not what this tests).
    os.killpg(driver.pid, signal.SIGKILL)
    done = next(r for r in runs if _finished(r))
    # Every file but progress.json, which the runner marks "done" again.
    kept = {p: p.stat().st_mtime_ns for p in done.rglob("*") if p.is_file()}
    del kept[done / "progress.json"]
    result = json.loads((done / "evaluation.json").read_text())
    assert not (out / "report.md").exists()
    assert main([*args, "--output", str(out), "--ray"]) == 0
    assert {p: p.stat().st_mtime_ns for p in kept} == kept, "a finished run was redone"
    assert json.loads((done / "evaluation.json").read_text()) == result
    assert all(_finished(r) for r in runs) and (out / "report.md").is_file()


def test_sweep_trains_each_point_as_a_tune_trial(tmp_path: Path, tiny: Path) -> None:
    runs = tmp_path / "sweep"
    args = ["train", "--config", str(tiny), "--timesteps", "64", "--run-dir", str(runs)]
    assert main([*args, "--sweep", "seed=0,1", "--ray"]) == 0
    summary = json.loads((runs / "sweep.json").read_text())
    assert [Path(r["run_dir"]).name for r in summary] == ["seed=0", "seed=1"]
    for r in summary:
        assert r["report"]["finished"] and r["report"]["timesteps"] == 64
        progress = json.loads((Path(r["run_dir"]) / "progress.json").read_text())
        assert progress["phase"] == "trained"
        assert set(r["report"]) >= {"success_robot_1", "success_robot_2"}
        for agent in ("robot_1", "robot_2"):
            assert (Path(r["run_dir"]) / agent / "model.zip").is_file()
    # A trial trains as `mldenv train` does: the same episodes, step for step.
    assert main([*args[:-1], str(tmp_path / "local"), "--seed", "1"]) == 0
    local = (tmp_path / "local" / "episodes.csv").read_text()
    assert (runs / "seed=1" / "episodes.csv").read_text() == local
    assert (runs / "tune").is_dir() and not ray.is_initialized()
    # Started again: finished runs are kept as they are.
    models = {p: p.stat().st_mtime_ns for p in runs.glob("seed=*/robot_*/model.zip")}
    assert main([*args, "--sweep", "seed=0,1", "--ray"]) == 0
    assert {p: p.stat().st_mtime_ns for p in models} == models
    assert json.loads((runs / "sweep.json").read_text()) == summary
    # Not with other options: the runs there are not those.
    other = [*args, "--sweep", "seed=0,1", "--ray", "--n-steps", "16"]
    with pytest.raises(ValueError, match=r"seed=0 holds a run with other \['n_steps'\]"):
        main(other)


def test_bad_ray_input_is_named(tiny: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="num_cpus is for the embedded Ray"):
        with ray_session("auto", num_cpus=2):
            pass
    with pytest.raises(ValueError, match="num_cpus must be >= 1"):
        with ray_session(num_cpus=0):
            pass
    with pytest.raises(ValueError, match="address must name a Ray cluster"):
        with ray_session(""):
            pass
    with pytest.raises(ValueError, match="grid must name at least one"):
        sweep({}, {}, tmp_path)
    with pytest.raises(ValueError, match=r"grid\['seed'\] must be a non-empty list"):
        sweep({"seed": []}, {}, tmp_path)
    with pytest.raises(ValueError, match=r"\['seed'\] are both swept and fixed"):
        sweep({"seed": [0]}, {"seed": 1}, tmp_path)
    with pytest.raises(ValueError, match="learning_rat"):
        sweep({"learning_rat": [0.1]}, {}, tmp_path)
    with pytest.raises(ValueError, match=r"grid\['seed'\] repeats a value"):
        sweep({"seed": [0, 0]}, {}, tmp_path)
    with pytest.raises(ValueError, match=r"grid\['human'\] holds \['false'\]: human takes bool"):
        sweep({"human": ["false"]}, {}, tmp_path)
    with pytest.raises(ValueError, match=r"grid\['seed'\] holds \[True\]: seed takes int"):
        sweep({"seed": [True]}, {}, tmp_path)
    with pytest.raises(ValueError, match="cpus_per_trial must be a positive number"):
        sweep({"seed": [0]}, {}, tmp_path, cpus_per_trial=float("inf"))
    with pytest.raises(ValueError, match="a value with '/' cannot name a run directory"):
        sweep({"robot_2": ["scripted", "a/b"]}, {}, tmp_path)
    with pytest.raises(ValueError, match="num_env_runners must be >= 0"):
        ppo_config(num_env_runners=-1)
    train = ["train", "--config", str(tiny), "--run-dir", str(tmp_path / "r")]
    with pytest.raises(SystemExit, match="expected NAME=VALUE"):
        main([*train, "--sweep", "seed"])
    with pytest.raises(SystemExit, match="names 'seed' twice"):
        main([*train, "--sweep", "seed=0", "--sweep", "seed=1"])
    with pytest.raises(SystemExit, match="--ray trains on Ray with --sweep"):
        main([*train, "--ray"])
    with pytest.raises(SystemExit, match=r"\['True'\] are neither TOML values"):
        main([*train, "--sweep", "human=True"])
    with pytest.raises(SystemExit, match="--cpus-per-run is a reservation on Ray"):
        main([*train, "--cpus-per-run", "2"])
    reproduce = ["reproduce", "--output", str(tmp_path / "r"), "--cpus-per-run"]
    with pytest.raises(SystemExit, match="--cpus-per-run is a reservation on Ray"):
        main([*reproduce, "2"])
    for bad in ("0", "nan", "inf", "two"):
        with pytest.raises(SystemExit) as exit_:
            main([*reproduce, bad, "--ray"])
        assert exit_.value.code == 2, "argparse's usage error, naming --cpus-per-run"
    assert not ray.is_initialized() and not (tmp_path / "r").exists()


def test_the_embedded_ray_is_started_whatever_ray_address_says(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # What `ray job submit` sets for its driver: a cluster this command must not join.
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:9")
    with ray_session(num_cpus=1) as started:
        assert started.cluster_resources()["CPU"] == 1
    assert not ray.is_initialized()


@pytest.fixture(scope="module")
def local_ray() -> Iterator[object]:
    with ray_session(num_cpus=2) as started:
        yield started
    assert not ray.is_initialized()


def descendants(pid: int) -> set[int]:
    """``pid`` and every process below it (from /proc)."""
    children: dict[int, set[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), set()).add(int(stat.parent.name))
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        out.add(p)
        todo += children.get(p, set()) - out
    return out


def listening_addresses(pids: set[int]) -> dict[str, set[int]]:
    """The local addresses (hex, as /proc/net has them) of the listening TCP sockets of
    ``pids``, each with its ports."""
    inodes = set()
    for pid in pids:
        try:
            links = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()]
        except OSError:
            continue
        inodes |= {link[8:-1] for link in links if link.startswith("socket:[")}
    out: dict[str, set[int]] = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            address, _, port = cols[1].partition(":")
            if cols[3] == "0A" and cols[9] in inodes:
                out.setdefault(address, set()).add(int(port, 16))
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").is_file(), reason="reads Linux's socket tables")
def test_the_embedded_ray_listens_on_the_loopback_interface_only(local_ray: object) -> None:
    host, _, port = ray.get_runtime_context().gcs_address.rpartition(":")
    assert host == "127.0.0.1"
    # Every server of this driver and the processes it started: GCS, raylet, workers,
    # agents.
    addresses = listening_addresses(descendants(os.getpid()))
    ports = set().union(*addresses.values())
    assert int(port) in ports and len(ports) >= 4, addresses
    loopback = {"0100007F", "0000000000000000FFFF00000100007F", "00000000000000000000000001000000"}
    assert set(addresses) <= loopback, addresses


def test_executor_runs_calls_as_tasks_and_refuses_bad_input(local_ray: object) -> None:
    def pid() -> tuple[int, float]:
        return os.getpid(), ray.get_runtime_context().get_assigned_resources()["CPU"]

    with RayExecutor(cpus_per_run=0.5) as pool:
        futures = [pool.submit(pid) for _ in range(3)]
        pids = [f.result(timeout=60) for f in futures]
    assert len({p for p, _ in pids}) == 3, "each run gets a worker process of its own"
    assert os.getpid() not in {p for p, _ in pids}
    assert {cpus for _, cpus in pids} == {0.5}, "each task holds its reservation"
    assert ray.is_initialized(), "a Ray the caller started is left running"
    assert str(pool) == "each run a Ray task of 0.5 CPUs on the Ray this process runs, of 2 CPUs"
    with pytest.raises(RuntimeError, match="after shutdown"):
        pool.submit(pid)
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="cpus_per_run must be a positive number"):
            RayExecutor(cpus_per_run=bad)
    with pytest.raises(ValueError, match=r"cpus_per_run \(3\) is more than the local Ray's 2"):
        RayExecutor(cpus_per_run=3)


def test_executor_cancels_the_runs_left_when_the_block_fails(
    local_ray: object, tmp_path: Path
) -> None:
    started = tmp_path / "started"

    def sleep() -> None:
        started.write_text("running")
        time.sleep(120)

    with pytest.raises(KeyError):
        with RayExecutor() as pool:
            future = pool.submit(sleep)
            deadline = time.monotonic() + 60
            while not started.exists():  # a running task, not one still queued
                assert time.monotonic() < deadline, "the task did not start in 60 s"
                time.sleep(0.05)
            start = time.monotonic()
            raise KeyError("a run failed")
    assert time.monotonic() - start < 30, "the block waited for the run it should cancel"
    with pytest.raises(ray.exceptions.TaskCancelledError):
        future.result(timeout=10)


def test_rllib_env_is_the_two_arm_cell() -> None:
    env = env_creator({"human": False})
    try:
        obs, _ = env.reset(seed=3)
        assert set(obs) == {"robot_1", "robot_2"}
        assert env.observation_space["robot_1"].contains(obs["robot_1"])
        actions = {a: env.action_space[a].sample() for a in obs}
        _, rewards, terminated, truncated, _ = env.step(actions)
        assert set(rewards) == {"robot_1", "robot_2"} and "__all__" in truncated
        assert not terminated["__all__"]
    finally:
        env.close()
    with pytest.raises(TypeError, match="dance"):
        env_creator({"dance": True})


@pytest.mark.parametrize("runners", [0, 2])
def test_rllib_trains_one_policy_per_arm(local_ray: object, runners: int) -> None:
    config = ppo_config({"human": True}, num_env_runners=runners, seed=0).training(
        train_batch_size_per_learner=160, minibatch_size=40, num_epochs=1
    )
    assert config.env == ENV_NAME
    algo = config.build_algo()
    try:
        before = {a: algo.get_module(a).get_state() for a in ("robot_1", "robot_2")}
        sampled = 0
        for _ in range(2):
            result = algo.train()
            sampled = result["env_runners"]["num_env_steps_sampled_lifetime"]
        assert sampled >= 2 * 160, "two iterations of at least 160 steps each"
        assert {"robot_1", "robot_2"} <= set(result["learners"])
        for agent, state in before.items():
            after = algo.get_module(agent).get_state()
            changed = [k for k in state if not (state[k] == after[k]).all()]
            assert changed, f"{agent}'s module did not learn"
    finally:
        algo.stop()
