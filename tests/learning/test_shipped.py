"""The trained pair that ships inside the package works right after install."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mldenv.cli import main
from mldenv.learning.arms import ArmPolicy, shipped_arm, trained_world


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
