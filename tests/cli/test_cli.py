"""The ``mldenv`` command line end to end on tiny budgets: train (config file + flags),
resume, evaluate, plot, demo, reproduce."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mldenv.cli import main
from mldenv.learning.curves import learning_curves
from mldenv.learning.demo import SLOW, STOP

TOML = """
[train]
cells = 2
n_steps = 32
batch_size = 32
n_epochs = 1
episode_steps = 10
tensorboard = false
warm_start = 4
warm_epochs = 1
"""


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("cli")
    (root / "tiny.toml").write_text(TOML)
    run_dir = root / "run"
    args = ["train", "--config", str(root / "tiny.toml"), "--run-dir", str(run_dir)]
    assert main([*args, "--timesteps", "64", "--seed", "1", "--checkpoint-every", "32"]) == 0
    return run_dir


def test_train_writes_arms_config_and_log(run: Path) -> None:
    config = json.loads((run / "config.json").read_text())
    assert config["n_steps"] == 32 and config["seed"] == 1 and config["timesteps"] == 64
    for agent in ("robot_1", "robot_2"):
        assert (run / agent / "model.zip").is_file()
        assert (run / agent / "vecnormalize.pkl").is_file()
    assert (run / "episodes.csv").read_text().count("robot_1") == 6


def test_train_refuses_to_overwrite_and_resumes(run: Path, tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="--resume"):
        main(["train", "--run-dir", str(run)])
    copy = tmp_path / "copy"
    import shutil

    shutil.copytree(run, copy)
    assert main(["train", "--run-dir", str(copy), "--resume", "--timesteps", "96"]) == 0
    assert json.loads((copy / "config.json").read_text())["timesteps"] == 96
    # 16 more steps of each of the 2 cells, from fresh episodes (cell 1's first one starts
    # halfway through its 10 steps): one more in cell 0, two in cell 1.
    assert (copy / "episodes.csv").read_text().count("robot_1") == 9


def test_evaluate_writes_json_and_a_table(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "eval.json"
    assert main(["evaluate", "--run-dir", str(run), "--episodes", "2", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for agent in ("robot_1", "robot_2"):
        m = data["metrics"][agent]
        assert m["episodes"] == 2 and 0 <= m["success_rate"] <= 1
        assert m["arm_person_points"] >= 0 and m["time_in_spheres"] >= 0
    assert len(data["episodes"]) == 4
    assert "| success rate |" in capsys.readouterr().out


def test_evaluate_fixed_controllers_without_person(tmp_path: Path) -> None:
    out = tmp_path / "e.json"
    args = ["evaluate", "--robot-1", "scripted", "--robot-2", "idle", "--no-human"]
    assert main([*args, "--episodes", "1", "--json", str(out)]) == 0
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics["robot_1"]["min_person_distance"] is None
    assert metrics["robot_1"]["success_rate"] == 1.0, "the scripted arm reaches its box"


def test_evaluate_scenarios_against_the_baselines(
    run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, png = tmp_path / "s.json", tmp_path / "s.png"
    args = ["evaluate", "--run-dir", str(run), "--scenario", "in_the_way,lingering"]
    args += ["--episodes", "1", "--dynamics", "kinematic", "--json", str(out), "--plot", str(png)]
    assert main(args) == 0
    table = capsys.readouterr().out
    rows = [r for r in table.splitlines() if r.startswith(("| in_the_way", "| lingering"))]
    # Two scenarios x (the arms, scripted, idle) x two arms.
    assert len(rows) == 12
    assert {r.split("|")[2].strip() for r in rows} == {"arms", "scripted", "idle"}
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics["lingering"]["idle"]["robot_1"]["success_rate"] == 0.0
    with Image.open(png) as img:
        assert img.size[0] > 400
    with pytest.raises(SystemExit, match="--scenario"):
        main(["evaluate", "--run-dir", str(run), "--scenario", "stampede"])


def test_evaluate_and_train_under_the_shield(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    args = ["evaluate", "--robot-1", "random", "--robot-2", "scripted", "--scenario", "in_the_way"]
    args += ["--episodes", "2", "--dynamics", "kinematic", "--shield", "ssm", "--json", str(out)]
    assert main(args) == 0
    metrics = json.loads(out.read_text())["metrics"]["in_the_way"]
    arms = metrics["arms"]
    assert sum(arms[a]["shield_interventions"] for a in ("robot_1", "robot_2")) > 0
    assert sum(arms[a]["shield_time_lost"] for a in ("robot_1", "robot_2")) > 0
    for controller in ("arms", "scripted", "idle"):
        for agent in ("robot_1", "robot_2"):
            assert metrics[controller][agent]["person_contacts_moving"] == 0
    (tmp_path / "tiny.toml").write_text(TOML)
    run = tmp_path / "run"
    args = ["train", "--config", str(tmp_path / "tiny.toml"), "--run-dir", str(run)]
    assert main([*args, "--timesteps", "32", "--shield", "ssm"]) == 0
    assert json.loads((run / "config.json").read_text())["shield"] == "ssm"
    header = (run / "episodes.csv").read_text().splitlines()[0]
    assert "shield_interventions" in header and "shield_time_lost" in header


def test_plot_and_curves(run: Path, tmp_path: Path) -> None:
    png = tmp_path / "c.png"
    assert main(["plot", str(run), "--output", str(png), "--bin", "20"]) == 0
    with Image.open(png) as img:
        assert img.size[0] > 100
    curves = learning_curves({"x": [run]}, 20)["x"]["robot_1"]
    assert curves["steps"].tolist() == [20, 40, 60]
    # Bin 2 holds the episodes ending at steps 21..40 (two 10-step episodes).
    rows = [r for r in (run / "episodes.csv").read_text().splitlines()[1:] if "robot_1" in r]
    returns = [float(r.split(",")[3]) for r in rows]
    np.testing.assert_allclose(curves["mean"][1], np.mean(returns[2:4]), rtol=1e-6)


def test_demo_writes_a_gif(run: Path, tmp_path: Path) -> None:
    gif = tmp_path / "demo.gif"
    args = ["demo", "--run-dir", str(run), "--output", str(gif), "--episodes", "1"]
    assert main([*args, "--size", "320", "240", "--smooth", "2"]) == 0
    with Image.open(gif) as img:
        assert img.n_frames >= 3 and img.size == (320, 240)
    webp = tmp_path / "demo.webp"
    args = ["demo", "--robot-1", "scripted", "--robot-2", "scripted", "--output", str(webp)]
    assert main([*args, "--episodes", "1", "--scenario", "in_the_way", "--smooth", "3"]) == 0
    with Image.open(webp) as img:
        # The first frame, then 3 per step until both arms are in their boxes; 640 x 480
        # by default.
        assert (img.n_frames - 1) % 3 == 0 and 1 < img.n_frames < 1 + 3 * 40
        assert img.size == (640, 480)
        plain = img.n_frames

    # Shielded, the arms wait for the person (more frames) and the slow-downs are drawn
    # in the shield's orange or red, which nothing else in the picture is.
    def marked_frames(shield: list[str]) -> tuple[int, int]:
        gif = tmp_path / f"in_the_way{len(shield)}.gif"
        args = ["demo", "--robot-1", "scripted", "--robot-2", "scripted", "--output", str(gif)]
        args += ["--episodes", "1", "--scenario", "in_the_way", "--smooth", "1", *shield]
        assert main([*args, "--size", "320", "240"]) == 0
        marked = 0
        with Image.open(gif) as img:
            for k in range(img.n_frames):
                img.seek(k)
                rgb = np.asarray(img.convert("RGB")).reshape(-1, 3).astype(int)
                marked += any(
                    (np.abs(rgb - colour).sum(axis=1) < 30).sum() > 5 for colour in (SLOW, STOP)
                )
            return img.n_frames, marked

    assert marked_frames([]) == (1 + (plain - 1) // 3, 0)
    frames, marked = marked_frames(["--shield", "ssm"])
    assert frames > 1 + (plain - 1) // 3 and marked > 0
    with pytest.raises(ValueError, match=r"output must be a \.gif or \.webp"):
        main(["demo", "--robot-1", "idle", "--robot-2", "idle", "--output", "x.mp4"])


def test_reproduce_tiny(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "tiny.toml").write_text(TOML)
    out = tmp_path / "results"
    args = ["reproduce", "--config", str(tmp_path / "tiny.toml"), "--output", str(out)]
    args += ["--seeds", "1", "--timesteps", "32", "--workers", "1", "--eval-episodes", "1"]
    args += ["--scenarios", "in_the_way,crossing", "--scenario-episodes", "2"]
    assert main([*args, "--conditions", "person", "person_paper"]) == 0
    report = (out / "report.md").read_text()
    assert "robot-2" in report and "Held-out evaluation" in report
    assert "### Physics mode" in report and "### Kinematic mode" in report
    assert "## Transfer: learned in the kinematic mode" in report
    assert (out / "curves.png").is_file() and (out / "curves.csv").is_file()
    assert "## Safety where it is tested" in report and (out / "scenarios.png").is_file()
    table = (out / "scenarios.md").read_text()
    for scenario in ("in_the_way", "crossing"):
        for controller in ("learned, wait reward", "learned, Eq. 1", "scripted", "idle"):
            assert table.count(f"| {scenario} | {controller} |") == 2
    # The targets of both rewards, and every seed of both conditions.
    assert "## The targets" in report and "| learned, Eq. 1 | in_the_way |" in report
    assert "| person_paper | 0 | robot_2 |" in report and "| person | 0 | robot_1 |" in report
    paper = json.loads((out / "runs" / "person_paper" / "seed0" / "config.json").read_text())
    assert paper["reward"] == "paper"
    run = out / "runs" / "person" / "seed0"
    assert json.loads((run / "config.json").read_text())["reward"] == "wait"
    result = json.loads((run / "evaluation.json").read_text())
    assert set(result["evaluations"]) == {"physics", "kinematic"}
    assert set(result["scenarios"]) == {"in_the_way", "crossing"}
    assert not list(out.rglob("*.tmp")), "a file was left half written"
    # Started again with other scenario episodes: those are evaluated anew, the rest kept.
    assert main([*args[:-1], "1", "--conditions", "person", "--quiet"]) == 0
    result = json.loads((run / "evaluation.json").read_text())
    assert {s["tag"] for s in result["scenarios"].values()} == {"kinematic_1"}
    assert len(list((out / "baselines").glob("*_kinematic_1.json"))) == 4
    # Shielded scenario tables are their own: the arms and baselines evaluated anew.
    assert main([*args[:-1], "1", "--conditions", "person", "--quiet", "--shield", "ssm"]) == 0
    result = json.loads((run / "evaluation.json").read_text())
    assert {s["tag"] for s in result["scenarios"].values()} == {"kinematic_1_ssm"}
    assert len(list((out / "baselines").glob("*_kinematic_1_ssm.json"))) == 4
    assert "speed and separation monitoring" in (out / "report.md").read_text()
    assert json.loads((run / "config.json").read_text())["dynamics"] == "kinematic"
    assert json.loads((run / "progress.json").read_text())["phase"] == "done"
    # Not a terminal: the progress goes to stderr as plain lines, the last one at 100%.
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("reproduce:")]
    assert lines and "100% 64/64 steps" in lines[-1] and "person_paper/0 done" in lines[-1]


def test_reproduce_the_papers_setting(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The config's warm start and its walks do not reach the paper's condition.
    (tmp_path / "tiny.toml").write_text(TOML + 'scenario = "in_the_way"\n')
    out = tmp_path / "results"
    args = ["reproduce", "--config", str(tmp_path / "tiny.toml"), "--output", str(out)]
    args += ["--seeds", "1", "--timesteps", "32", "--paper-timesteps", "64", "--workers", "1"]
    args += ["--eval-episodes", "1", "--eval-dynamics", "kinematic", "--scenarios", "crossing"]
    args += ["--scenario-episodes", "1", "--conditions", "person", "paper"]
    assert main(args) == 0
    run = out / "runs" / "paper" / "seed0"
    config = json.loads((run / "config.json").read_text())
    assert (config["reward"], config["warm_start"], config["scenario"]) == ("paper", 0, "default")
    assert config["timesteps"] == 64
    person = json.loads((out / "runs" / "person" / "seed0" / "config.json").read_text())
    assert (person["timesteps"], person["warm_start"]) == (32, 4)
    # Held out only: the scenario tables are the project's conditions'.
    assert not json.loads((run / "evaluation.json").read_text()).get("scenarios")
    report = (out / "report.md").read_text()
    assert "1 seed x 2 conditions, steps per arm 32 (person), 64 (paper)," in report
    assert "- **paper**: steps to 50% success per seed: robot-1 " in report
    assert "| learned, Eq. 1 |" not in (out / "scenarios.md").read_text()
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("reproduce:")]
    assert "100% 96/96 steps" in lines[-1]


def test_bad_config_key_is_named(tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text("learning_rat = 0.1\n")
    with pytest.raises(ValueError, match="learning_rat"):
        main(["train", "--config", str(tmp_path / "bad.toml"), "--run-dir", str(tmp_path / "r")])


def test_the_parsers_conditions_are_the_experiments() -> None:
    from mldenv.cli.arms import CONDITION_NAMES
    from mldenv.learning.experiment import CONDITIONS, ExperimentConfig

    assert CONDITION_NAMES == tuple(CONDITIONS) == ExperimentConfig.conditions


def test_evaluate_under_a_camera_fault_with_the_scanners(tmp_path: Path) -> None:
    out = tmp_path / "f.json"
    args = ["evaluate", "--robot-1", "scripted", "--robot-2", "scripted", "--episodes", "2"]
    args += ["--dynamics", "kinematic", "--obstacle-source", "camera_labels", "--shield", "ssm"]
    assert main([*args, "--sensor-faults", "camera_fails", "--scanner", "--json", str(out)]) == 0
    payload = json.loads(out.read_text())
    assert all(r["frames_missed"] > 0 and r["watchdog_stops"] == 0 for r in payload["episodes"])
    blind = tmp_path / "b.json"
    assert main([*args, "--sensor-faults", "camera_fails", "--json", str(blind)]) == 0
    assert sum(r["watchdog_stops"] for r in json.loads(blind.read_text())["episodes"]) > 0
    with pytest.raises(SystemExit, match="sensor_faults are the camera's"):
        main(["evaluate", "--episodes", "1", "--sensor-faults", "lost", "--dynamics", "kinematic"])


def test_the_parsers_faults_are_the_cameras() -> None:
    from mldenv.cli.arms import FAULT_NAMES
    from mldenv.sensing.faults import FAULTS

    assert tuple(FAULTS) == FAULT_NAMES


def test_scenario_tables_take_their_baselines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "b.json"
    args = ["evaluate", "--robot-1", "scripted", "--robot-2", "scripted", "--episodes", "1"]
    args += ["--dynamics", "kinematic", "--scenario", "in_the_way", "--json", str(out)]
    assert main([*args, "--baselines", "idle"]) == 0
    assert set(json.loads(out.read_text())["metrics"]["in_the_way"]) == {"arms", "idle"}
    assert main([*args, "--baselines", "none"]) == 0
    assert set(json.loads(out.read_text())["metrics"]["in_the_way"]) == {"arms"}
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main([*args, "--baselines", "clever"])
    assert "must be 'none' or among" in capsys.readouterr().err
