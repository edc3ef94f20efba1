"""A shift as a Rerun recording (``mldenv shift --record``): read back with Rerun's own
reader, one row per control period on the shift's timeline, the arms' sorted items as the
shift's records count them, and the shift itself unchanged by being recorded; a file
that is no ``.rrd`` and a missing Rerun refused by name."""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from mldenv.cli import main
from mldenv.learning.record import TIMELINE
from mldenv.learning.shift import run_shifts
from mldenv.world.shift import ShiftConfig

DURATION = 6.0
SHIFT = ["shift", "--shifts", "1", "--duration", str(DURATION), "--dynamics", "kinematic"]
SHIFT += ["--scenario", "none", "--seed", "40"]


def rows(path: Path) -> dict[str, list[tuple[float, dict[str, object]]]]:
    """Each entity's rows in the recording at ``path`` as Rerun's reader gives them back:
    (seconds of shift, its components' values by column name), in time order."""
    from rerun.chunk import RrdReader

    out: dict[str, list[tuple[float, dict[str, object]]]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        table = chunk.to_record_batch().to_pylist()
        out[chunk.entity_path] += [(row[TIMELINE].total_seconds(), row) for row in table]
    return {k: sorted(v, key=lambda r: r[0]) for k, v in out.items()}


def test_a_recorded_shift_has_one_row_per_control_period(tmp_path: Path) -> None:
    pytest.importorskip("rerun")
    rrd = tmp_path / "s.rrd"
    assert main([*SHIFT, "--output", str(tmp_path), "--record", str(rrd)]) == 0
    assert rrd.stat().st_size > 10_000
    config = ShiftConfig(duration=DURATION, scenario="none", world={"dynamics": "kinematic"})
    period = config.workspace_config().control_period
    periods = round(DURATION / period) + 1
    read = rows(rrd)
    items = read["/world/items"]
    assert len(items) == periods
    assert np.allclose([t for t, _ in items], period * np.arange(periods), atol=1e-6)
    # The heap is on the table from the start.
    assert len(items[0][1]["Points3D:positions"]) > 0
    for arm in ("robot_1", "robot_2"):
        assert len(read[f"/world/arms/{arm}"]) == periods
        assert len(read[f"/world/spheres/{arm}"]) == periods
    records = json.loads((tmp_path / "shift.json").read_text())["records"]
    for r in records:
        series = read[f"/metrics/items_sorted/{r['agent']}"]
        assert len(series) == periods
        assert series[-1][1]["Scalars:scalars"] == [r["items_sorted"]]
    # Recording only reads the world: the same shift unrecorded is the same shift.
    again = run_shifts("turns", config, 1, seed=40)
    for r, s in zip(records, again, strict=True):
        assert r["items_sorted"] == s["items_sorted"]
        assert r["sorted_at"] == pytest.approx(s["sorted_at"])


def test_a_record_that_is_no_rrd_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match=r"record must be a \.rrd file.*x\.mp4"):
        main([*SHIFT, "--output", str(tmp_path), "--record", str(tmp_path / "x.mp4")])
    assert not (tmp_path / "shift.json").exists()


def test_recording_without_rerun_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # None in sys.modules: `import rerun` fails as if it were not installed.
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(SystemExit, match=r"pip install 'mldenv\[viewer\]'"):
        main([*SHIFT, "--output", str(tmp_path), "--record", str(tmp_path / "s.rrd")])
    assert not (tmp_path / "s.rrd").exists()
