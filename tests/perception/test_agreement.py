"""The pointnet source against camera_labels, per step: hand-worked summaries (no one seen,
one side blind, a near miss), a short run in a stress scenario, the CLI, and bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from mldenv.cli.perception import add_perception_parsers
from mldenv.perception.agreement import agreement_summary, source_agreement

INF = np.inf


def _pair(mask: list[float], seen: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """(2, 4) per-joint distances with ``mask`` and ``seen`` on arm 0's first joints and
    arm 1 seeing no one in both."""
    m, s = np.full((2, 4), INF), np.full((2, 4), INF)
    m[0, : len(mask)], s[0, : len(seen)] = mask, seen
    return m, s


def test_summaries_worked_by_hand() -> None:
    pairs = [
        _pair([], []),  # nobody in view of either: agrees
        _pair([0.5, 0.6], [0.52, 0.58]),  # within 3 cm on every joint
        _pair([0.5, 0.6], [0.5, 0.65]),  # 5 cm off on one joint
        _pair([0.5], []),  # the segmenter missed the person
        _pair([], [0.3]),  # a phantom
    ]
    s = agreement_summary(pairs, 0.03)
    assert s["steps"] == 5 and s["agree"] == pytest.approx(2 / 5)
    assert s["steps_in_view"] == 3 and s["agree_in_view"] == pytest.approx(1 / 3)
    assert s["worst"] == pytest.approx(0.05)
    assert s["missed"] == 1 and s["phantom"] == 1


def test_a_short_run_in_a_stress_scenario() -> None:
    result = source_agreement(scenarios=("in_the_way",), episodes=1, dynamics="kinematic")
    every = result["all"]
    assert result["scenarios"]["in_the_way"] == every
    assert every["steps"] >= 1 and 0.0 <= every["agree"] <= 1.0
    # The person walks into robot-1's way: in view on most steps.
    assert every["steps_in_view"] > every["steps"] / 2
    # The shipped segmenter's level (100% of 996 stress steps, docs/perception.md); the
    # previous PointNet agreed on 85% of this scenario's steps.
    assert every["agree"] >= 0.95 and every["missed"] == every["phantom"] == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"episodes": 0}, "episodes"),
        ({"tolerance": 0.0}, "tolerance"),
        ({"tolerance": float("nan")}, "tolerance"),
        ({"scenarios": ()}, "scenarios"),
    ],
)
def test_bad_input_is_named(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        source_agreement(**kwargs)  # type: ignore[arg-type]


def test_the_cli_prints_a_table_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    parser = argparse.ArgumentParser(prog="mldenv")
    add_perception_parsers(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "agreement.json"
    argv = ["perception", "agreement", "--scenarios", "in_the_way", "--episodes", "1"]
    argv += ["--self-filter", "none"]
    args = parser.parse_args([*argv, "--output", str(out)])
    assert args.func(args) == 0
    assert "| in_the_way |" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert result["camera_backend"] == "rust" and result["tolerance"] == 0.03
    assert result["scenarios"]["in_the_way"]["steps"] == result["all"]["steps"] >= 1
    bad = parser.parse_args([*argv, "--tolerance", "-1"])
    with pytest.raises(SystemExit, match="tolerance"):
        bad.func(bad)
