"""The trained pair that ships inside the package works right after install."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mldenv.cli import main
from mldenv.learning.arms import ArmPolicy, arms_world, shipped_arm, trained_world
from mldenv.learning.evaluation import evaluate


def test_shipped_arms_load_and_say_how_they_were_trained() -> None:
    for agent in ("robot_1", "robot_2"):
        arm = ArmPolicy.load(shipped_arm(agent))
        assert not arm.flat
    world = trained_world(str(shipped_arm("robot_1")))
    assert world["action_scale"] == 0.5 and world["physics_hz"] == 240.0
    assert world["joint_limits"][1] == [-math.pi, 0.5]
    assert "mldenv reproduce" in (shipped_arm("robot_1").parent / "TRAINED.md").read_text()


def test_evaluate_and_demo_default_to_the_shipped_pair(tmp_path: Path) -> None:
    out = tmp_path / "e.json"
    assert main(["evaluate", "--episodes", "2", "--json", str(out)]) == 0
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics["robot_1"]["success_rate"] > 0
    assert metrics["robot_1"]["arm_person_points"] == 0
    gif = tmp_path / "d.gif"
    assert main(["demo", "--output", str(gif), "--episodes", "1"]) == 0
    assert gif.stat().st_size > 0


def test_python_evaluate_runs_trained_arms_in_their_own_world() -> None:
    # The shipped pair learned with half the action scale: evaluated from Python without
    # options it must see the same cell as the CLI gives it, not the default one.
    arms = (str(shipped_arm("robot_1")), str(shipped_arm("robot_2")))
    cell = {"dynamics": "kinematic", "episodes": 1, "seed": 7}
    plain = evaluate(*arms, **cell).episodes
    assert plain == evaluate(*arms, action_scale=0.5, **cell).episodes
    assert plain != evaluate(*arms, action_scale=1.0, **cell).episodes


def test_arms_world_reads_trained_arms_and_refuses_a_disagreement(tmp_path: Path) -> None:
    for run, scale in (("a", 0.5), ("b", 1.0)):
        (tmp_path / run / "robot_1").mkdir(parents=True)
        (tmp_path / run / "robot_1" / "model.zip").write_bytes(b"")
        (tmp_path / run / "config.json").write_text(json.dumps({"action_scale": scale}))
    a, b = str(tmp_path / "a" / "robot_1"), str(tmp_path / "b" / "robot_1")
    assert arms_world("scripted", "idle") == {}
    assert arms_world(a, "scripted") == {"action_scale": 0.5}
    with pytest.raises(ValueError, match=r"action_scale=0\.5 and .* action_scale=1\.0"):
        arms_world(a, b)
    assert arms_world(a, b, given={"action_scale": 0.7}) == {}


def test_unknown_arm() -> None:
    with pytest.raises(ValueError, match="agent must be one of"):
        shipped_arm("robot_3")


def test_shipped_segmenter_knows_the_arms_in_unseen_scenes_of_both_backends() -> None:
    from mldenv.perception.generation import SceneGenerator
    from mldenv.perception.metrics import accuracy, class_iou, confusion_matrix, mistaken_share
    from mldenv.sensing.labels import HUMAN, ROBOT
    from mldenv.sensing.segmenter import Segmenter, shipped_segmenter
    from mldenv.world.cellfield import ROBOT_CHANNELS, cell_field

    for backend in ("rust", "pybullet"):
        gen = SceneGenerator(camera_backend=backend)
        try:
            seg = Segmenter(
                shipped_segmenter(),
                field=cell_field(gen.world.sim, gen.world.cell),
                robot_channels=ROBOT_CHANNELS,
            )
            assert seg.inputs == "cell" and seg.self_filter == 0.02
            # Seeds no dataset of the recipe draws from (those are SeedSequence([seed,
            # ...])), every person right next to an arm.
            clouds = [
                gen.scene(np.random.default_rng(90_000 + i), close_fraction=1.0) for i in range(8)
            ]
        finally:
            gen.close()
        cm = sum(confusion_matrix(seg.labels(p, q), lab, 5) for p, lab, q in clouds)
        # Its level on such scenes (100 held-out ones, docs/perception.md: accuracy
        # 0.9983 and human IoU 0.9953, TinyRenderer 0.9980 and 0.9963; the previous
        # PointNet 0.978 and 0.882).
        assert accuracy(cm) > 0.99, backend
        assert class_iou(cm)[HUMAN] > 0.97, backend
        assert mistaken_share(cm, ROBOT, HUMAN) < 0.005, backend
        assert mistaken_share(cm, HUMAN, ROBOT) < 0.02, backend
    text = (shipped_segmenter().parent / "TRAINED.md").read_text()
    assert "mldenv perception train" in text and "previous/" in text
