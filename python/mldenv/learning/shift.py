"""Running shifts: N seeded shifts of a sorting cell, their records, table, plot and demo
(``mldenv shift``).

Each shift is one :class:`~mldenv.world.shift.ShiftWorld` episode driven by a controller
(:data:`CONTROLLERS`: the scripted cell ``blind`` or ``turns`` of
:mod:`mldenv.world.sorting`), seeded ``seed + k`` for the k-th shift, so every controller
meets the same heaps, the same operator and the same gripper draws. One arm alone
(``active``) or one arm failing at a given time (``fail``: a protective stop that does not
clear) are options of the run, and so are a demo of the first shift and its Rerun
recording (:mod:`~mldenv.learning.record`). Every figure is the simulation's truth
(:class:`~mldenv.world.shift.ShiftMetrics`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mldenv.learning.demo import FORMATS, Painter, perceived
from mldenv.learning.record import ShiftRecorder, check_record
from mldenv.sim.cell import AGENTS
from mldenv.world.shift import ShiftConfig, ShiftWorld
from mldenv.world.sorting import COORDINATIONS, SortingCell

__all__ = ["CONTROLLERS", "TABLE_KEYS", "plot_sorted", "run_shifts", "shift_table", "write_shifts"]

CONTROLLERS = COORDINATIONS
#: The per-arm figures the table shows, in its order (shift.json holds every one).
TABLE_KEYS = (
    "items_sorted",
    "items_per_minute",
    "wrong_box",
    "dropped",
    "grasp_failures",
    "arm_arm_contacts",
    "person_contacts_moving",
    "person_contacts_resting",
    "table_contacts",
    "box_stand_contacts",
    "item_knocks",
    "shield_stops",
    "shield_time_lost",
)


def check_fail(
    fail: tuple[str, float] | None, duration: float, active: Sequence[str] = AGENTS
) -> None:
    """A failing arm's name (one at work) and time, checked."""
    if fail is None:
        return
    agent, at = fail
    if agent not in active:
        raise ValueError(f"the failing arm must be one at work, {tuple(active)}, got {agent!r}")
    if not (isinstance(at, int | float) and 0 <= at < duration):
        raise ValueError(f"the failure time must be in [0, {duration}) s, got {at!r}")


def run_shifts(
    controllers: str,
    config: ShiftConfig,
    shifts: int,
    seed: int = 0,
    active: Sequence[str] = AGENTS,
    fail: tuple[str, float] | None = None,
    progress: bool = False,
    demo: str | Path | None = None,
    demo_size: tuple[int, int] = (640, 480),
    record: str | Path | None = None,
) -> list[dict[str, Any]]:
    """Runs ``shifts`` shifts (seeds ``seed``, ``seed + 1``, ...) of the ``controllers``
    cell; one record per shift and arm (:meth:`~mldenv.world.shift.ShiftWorld.records`
    with the shift's number, seed and controllers). ``demo``: the first shift is drawn,
    one frame per control period, into this ``.gif`` or ``.webp`` file. ``record``: the
    first shift is streamed, one row per control period, into this Rerun ``.rrd`` file
    (:class:`~mldenv.learning.record.ShiftRecorder`; needs the ``viewer`` extra)."""
    if controllers not in CONTROLLERS:
        raise ValueError(f"controllers must be one of {CONTROLLERS}, got {controllers!r}")
    if isinstance(shifts, bool) or not isinstance(shifts, int) or shifts < 1:
        raise ValueError(f"shifts must be an integer >= 1, got {shifts!r}")
    check_fail(fail, config.duration, active)
    if demo is not None and Path(demo).suffix.lower() not in FORMATS:
        raise ValueError(f"the demo must be a {' or '.join(FORMATS)} file, got {demo}")
    if record is not None:
        check_record(record)
    world = ShiftWorld(config, active=active)
    cell = SortingCell(world, controllers)
    records: list[dict[str, Any]] = []
    recorder: ShiftRecorder | None = None
    bar = None
    try:
        if record is not None:
            recorder = ShiftRecorder(record)
        bar = _bar(shifts, controllers) if progress else None
        for k in range(shifts):
            painter = None
            if demo is not None and k == 0:
                painter = Painter(world.workspace, *demo_size)
            records += _one_shift(
                world, cell, seed + k, fail, painter, recorder if k == 0 else None
            )
            if recorder is not None and k == 0:
                # Complete on disk while the other shifts run.
                recorder.close()
            for r in records[-len(AGENTS) :]:
                r.update(shift=k, seed=seed + k, controllers=controllers)
            if painter is not None and demo is not None:
                painter.save(demo, world.period)
            if bar is not None:
                sorted_now = sum(r["items_sorted"] for r in records)
                bar.set_postfix(sorted=sorted_now)
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if recorder is not None:
            recorder.close()
        world.workspace.close()
    return records


def _one_shift(
    world: ShiftWorld,
    cell: SortingCell,
    seed: int,
    fail: tuple[str, float] | None,
    painter: Painter | None,
    recorder: ShiftRecorder | None,
) -> list[dict[str, Any]]:
    world.reset(seed)
    cell.reset()
    failed = fail is None
    if painter is not None:
        painter.add(perceived(world.workspace), world.t, _lines(world))
    if recorder is not None:
        recorder.add(world)
    while not world.done:
        if not failed and fail is not None and world.t >= fail[1]:
            world.fail(fail[0])
            failed = True
        world.step(cell.actions())
        if painter is not None:
            painter.add(perceived(world.workspace), world.t, _lines(world))
        if recorder is not None:
            recorder.add(world)
    world.finish()
    return world.records()


def _lines(world: ShiftWorld) -> list[str]:
    """The demo's lines about the shift: each arm's sorted items and gripper."""
    out = []
    for a, agent in enumerate(AGENTS):
        m = world.metrics[a]
        state = "holding" if world.heap.held_by(a) >= 0 else "empty"
        out.append(f"{agent}: sorted {m.items_sorted}, gripper {state}")
    left = world.heap.account()["table"]
    out.append(f"heap: {left} on the table")
    return out


def _bar(total: int, controllers: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=f"shifts ({controllers})", unit="shift")


def shift_table(records: Sequence[dict[str, Any]]) -> str:
    """A Markdown table of the records: per arm, the mean over shifts of every figure of
    :data:`TABLE_KEYS`, and both arms together; the heap's places at the end."""
    shifts = sorted({r["shift"] for r in records})
    lines = [
        f"{len(shifts)} shifts; means per shift",
        "",
        "| figure | " + " | ".join(AGENTS) + " | both |",
        "|---|" + "---:|" * (len(AGENTS) + 1),
    ]
    for key in TABLE_KEYS:
        per = [np.mean([r[key] for r in records if r["agent"] == a]) for a in AGENTS]
        lines.append(f"| {key} | " + " | ".join(f"{v:.2f}" for v in per) + f" | {sum(per):.2f} |")
    firsts = [r for r in records if r["agent"] == AGENTS[0]]
    for key in ("items_in_play", "in_boxes", "left", "held", "lost"):
        lines.append(f"| heap: {key} | | | {np.mean([r[key] for r in firsts]):.2f} |")
    return "\n".join(lines) + "\n"


def plot_sorted(records: Sequence[dict[str, Any]], path: str | Path, duration: float) -> Path:
    """Items sorted over the shift's time per arm, each shift a thin line and the mean a
    thick one (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = np.linspace(0.0, duration, 241)
    fig, ax = plt.subplots(figsize=(7, 4))
    for agent, colour in zip(AGENTS, ("tab:orange", "tab:blue"), strict=True):
        curves = []
        for r in (r for r in records if r["agent"] == agent):
            times = np.asarray(r["sorted_at"], dtype=np.float64)
            curve = np.searchsorted(np.sort(times), grid, side="right")
            curves.append(curve)
            ax.plot(grid, curve, color=colour, alpha=0.15, linewidth=0.8)
        if curves:
            ax.plot(grid, np.mean(curves, axis=0), color=colour, linewidth=2.2, label=agent)
    ax.set_xlabel("seconds into the shift")
    ax.set_ylabel("items sorted into the right box")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def write_shifts(
    records: Sequence[dict[str, Any]], output: str | Path, options: dict[str, Any]
) -> Path:
    """``shift.json`` (the options, one record per shift and arm), ``shift.md`` (the
    table) and ``sorted.png`` (the plot) into ``output``; returns the folder."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    payload = {"options": options, "records": list(records)}
    (out / "shift.json").write_text(json.dumps(payload, indent=1, default=_json) + "\n")
    (out / "shift.md").write_text(shift_table(records))
    plot_sorted(records, out / "sorted.png", float(options["duration"]))
    return out


def _json(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON: {type(value).__name__}")
