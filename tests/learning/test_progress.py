"""The progress line of ``mldenv reproduce``: what it reads and when it is written."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from mldenv.learning.progress import Monitor, read_progress, write_progress


def test_progress_round_trip_and_missing(tmp_path: Path) -> None:
    assert read_progress(tmp_path) is None
    write_progress(tmp_path, 512, 2048, {"robot_1": 0.25}, "training")
    assert read_progress(tmp_path) == {
        "steps": 512,
        "total": 2048,
        "success": {"robot_1": 0.25},
        "phase": "training",
    }
    assert not list(tmp_path.glob("*.tmp"))


def test_line_sums_runs_and_estimates_time_left(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    write_progress(a, 1000, 4000, {}, "training")
    monitor = Monitor({"person/0": a, "person/1": b}, 4000, io.StringIO())
    monitor.line(monitor.start)  # the steps done before the monitor started
    write_progress(a, 3000, 4000, {"robot_1": 0.5, "robot_2": 1.0}, "training")
    write_progress(b, 1000, 4000, {}, "training")
    line = monitor.line(monitor.start + 60.0)
    # 3000 steps in a minute, 4000 to go: 1.3 min.
    assert line.startswith(" 50% 4,000/8,000 steps, 1.0 min so far, about 1.3 min left")
    assert "person/0 75% (1:50% 2:100%)" in line and line.endswith("person/1 25%")
    write_progress(b, 4000, 4000, {}, "evaluating (physics)")
    assert monitor.line(monitor.start + 90.0).endswith("person/1 evaluating (physics)")


def test_runs_of_different_lengths(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    monitor = Monitor({"person/0": a, "paper/0": b}, {"person/0": 3000, "paper/0": 1000})
    write_progress(a, 1500, 3000, {}, "training")
    write_progress(b, 500, 1000, {}, "training")
    line = monitor.line()
    assert line.startswith(" 50% 2,000/4,000 steps") and "person/0 50% | paper/0 50%" in line
    with pytest.raises(ValueError, match=r"total must name the runs \['paper/0', 'person/0'\]"):
        Monitor({"person/0": a, "paper/0": b}, {"person/0": 3000})


def test_not_a_terminal_writes_a_line_per_interval(tmp_path: Path) -> None:
    stream = io.StringIO()
    monitor = Monitor({"person/0": tmp_path}, 100, stream, interval=3600.0)
    monitor.update()
    monitor.update()
    assert stream.getvalue().count("\n") == 1
    monitor.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and all(ln.startswith("reproduce:") for ln in lines)
    assert "person/0 waiting" in lines[-1]
