"""Running shifts and ``mldenv shift``: one record per shift and arm with the metrics
named as the command documents them, the table and plot from those records, the demo,
one arm failing or alone from the command line, bad input refused with its name."""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mldenv.cli import main
from mldenv.learning.shift import TABLE_KEYS, run_shifts, shift_table
from mldenv.world.shift import ShiftConfig

KEYS = {
    "items_sorted",
    "items_per_minute",
    "wrong_box",
    "dropped",
    "left",
    "lost",
    "held",
    "grasp_failures",
    "arm_arm_contacts",
    "person_contacts_moving",
    "person_contacts_resting",
    "table_contacts",
    "box_stand_contacts",
    "item_knocks",
    "shield_stops",
    "shield_time_lost",
    "sorted_at",
    "agent",
    "shift",
    "seed",
    "controllers",
}


def test_records_are_one_per_shift_and_arm_and_the_table_their_means() -> None:
    config = ShiftConfig(duration=20.0, scenario="none", world={"dynamics": "kinematic"})
    records = run_shifts("turns", config, 2, seed=300)
    assert len(records) == 4
    assert {(r["shift"], r["agent"]) for r in records} == {
        (k, a) for k in (0, 1) for a in ("robot_1", "robot_2")
    }
    assert KEYS <= set(records[0])
    table = shift_table(records)
    for key in TABLE_KEYS:
        row = next(line for line in table.splitlines() if line.startswith(f"| {key} |"))
        both = float(row.split("|")[-2])
        mean = sum(
            np.mean([r[key] for r in records if r["agent"] == a]) for a in ("robot_1", "robot_2")
        )
        assert both == pytest.approx(mean, abs=0.006)
    again = run_shifts("turns", config, 2, seed=300)
    assert again == records


def test_the_command_writes_the_records_the_table_the_plot_and_a_demo(tmp_path: Path) -> None:
    out = tmp_path / "shifts"
    demo = tmp_path / "shift.webp"
    args = ["shift", "--shifts", "2", "--duration", "12", "--dynamics", "kinematic"]
    args += ["--shield", "ssm", "--seed", "40", "--output", str(out), "--demo", str(demo)]
    assert main(args) == 0
    payload = json.loads((out / "shift.json").read_text())
    assert payload["options"]["controllers"] == "turns"
    assert payload["options"]["world"] == {"dynamics": "kinematic", "shield": "ssm"}
    # Every option of the shift, as ShiftConfig takes it back.
    options = {f.name: payload["options"][f.name] for f in fields(ShiftConfig)}
    assert ShiftConfig.from_dict(options).duration == 12.0
    assert len(payload["records"]) == 4 and KEYS <= set(payload["records"][0])
    assert "| items_per_minute |" in (out / "shift.md").read_text()
    with Image.open(out / "sorted.png") as plot:
        assert plot.size[0] > 300
    with Image.open(demo) as im:
        assert im.size == (640, 480) and im.n_frames == 41


def test_one_arm_failing_and_one_alone_from_the_command_line(tmp_path: Path) -> None:
    base = ["shift", "--shifts", "1", "--duration", "15", "--dynamics", "kinematic"]
    base += ["--scenario", "none", "--layout", "shared"]
    assert main([*base, "--fail", "robot_2@3", "--output", str(tmp_path / "f")]) == 0
    records = json.loads((tmp_path / "f" / "shift.json").read_text())["records"]
    assert records[1]["failed_at"] == pytest.approx(3.0, abs=0.31)
    assert main([*base, "--active", "robot_1", "--output", str(tmp_path / "a")]) == 0
    records = json.loads((tmp_path / "a" / "shift.json").read_text())["records"]
    assert records[1]["items_sorted"] == 0 and not records[1]["active"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--duration", "0"], "duration"),
        (["--items", "500"], "does not fit on the table"),
        (["--fail", "robot_2@500"], "failure time"),
        (["--fail", "robot_9@5"], "failing arm"),
        (["--active", "robot_7"], "active must name"),
        (["--active", "robot_1", "--fail", "robot_2@5"], "failing arm must be one at work"),
        (["--demo", "x.mp4"], "demo must be"),
    ],
)
def test_bad_input_is_refused_by_name(extra: list[str], message: str, tmp_path: Path) -> None:
    args = ["shift", "--shifts", "1", "--duration", "10", "--dynamics", "kinematic"]
    with pytest.raises(SystemExit, match=message):
        main([*args, "--output", str(tmp_path), *extra])


@pytest.mark.parametrize("extra", [["--controllers", "chaos"], ["--fail", "robot_1"]])
def test_bad_flags_are_refused_by_argparse(
    extra: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit):
        main(["shift", *extra])
    assert "error" in capsys.readouterr().err
