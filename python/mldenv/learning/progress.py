"""How far training runs have come, for a person waiting on them.

Each run writes ``progress.json`` into its directory after every rollout (its learners'
steps, its target, each arm's success over its last 50 episodes, and what it is doing:
training or evaluating); :class:`Monitor` reads every run's file and shows one line: the
steps of all runs together with an estimate of the time left, then each run's steps and
success. On a terminal the line is a progress bar redrawn in place; written to a file
(``mldenv reproduce > log 2>&1``), it is a plain line every ``interval`` seconds.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from mldenv.records import write_text_atomic

__all__ = ["TRAINED", "Monitor", "read_progress", "write_progress"]

FILE = "progress.json"
#: The phase of a run whose arms are trained and saved whole.
TRAINED = "trained"


def write_progress(
    run_dir: str | Path, steps: int, total: int, success: dict[str, float], phase: str
) -> None:
    """Writes ``run_dir``'s progress (atomically: a reader never sees half a file)."""
    body = {"steps": steps, "total": total, "success": success, "phase": phase}
    write_text_atomic(Path(run_dir) / FILE, json.dumps(body) + "\n")


def read_progress(run_dir: str | Path) -> dict[str, Any] | None:
    """``run_dir``'s progress, or None before its first rollout."""
    path = Path(run_dir) / FILE
    try:
        data: dict[str, Any] = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    return data


class Monitor:
    """Shows the progress of the runs in ``runs`` (label -> directory) on ``stream`` (see
    the module docstring); ``total``: the steps of every run, or per label."""

    def __init__(
        self,
        runs: dict[str, Path],
        total: int | Mapping[str, int],
        stream: TextIO | None = None,
        interval: float = 30.0,
    ) -> None:
        self.runs = runs
        self.totals = dict(total) if isinstance(total, Mapping) else dict.fromkeys(runs, total)
        if set(self.totals) != set(runs):
            raise ValueError(f"total must name the runs {sorted(runs)}, got {sorted(self.totals)}")
        self.stream = stream if stream is not None else sys.stderr
        self.interval = interval
        self.start = time.perf_counter()
        self._last = -float("inf")
        self._tty = self.stream.isatty()
        self._done_before: int | None = None

    def steps(self) -> dict[str, tuple[int, str, dict[str, float]]]:
        """Per run: its steps, what it is doing, each arm's recent success."""
        out = {}
        for label, run in self.runs.items():
            p = read_progress(run)
            out[label] = (
                (0, "waiting", {}) if p is None else (int(p["steps"]), p["phase"], p["success"])
            )
        return out

    def line(self, now: float | None = None) -> str:
        """The progress line now."""
        now = time.perf_counter() if now is None else now
        runs = self.steps()
        done = sum(s for s, _, _ in runs.values())
        everything = sum(self.totals.values())
        if self._done_before is None:
            # Steps of runs finished before this invocation are not part of its rate.
            self._done_before = done
        rate = (done - self._done_before) / max(now - self.start, 1e-9)
        left = (everything - done) / rate if rate > 0 else float("inf")
        eta = "?" if left == float("inf") else _minutes(left)
        parts = [
            f"{done / everything:4.0%} {done:,}/{everything:,} steps, "
            f"{_minutes(now - self.start)} so far, about {eta} left"
        ]
        for label, (steps, phase, success) in runs.items():
            rates = " ".join(f"{a[-1]}:{v:.0%}" for a, v in sorted(success.items()))
            state = f"{steps / self.totals[label]:.0%}" if phase == "training" else phase
            parts.append(f"{label} {state}" + (f" ({rates})" if rates else ""))
        return " | ".join(parts)

    def update(self, force: bool = False) -> None:
        """Shows the line if it is due (always on a terminal, every ``interval`` seconds
        otherwise)."""
        now = time.perf_counter()
        if not (force or self._tty or now - self._last >= self.interval):
            return
        self._last = now
        text = self.line(now)
        if self._tty:
            width = os.get_terminal_size(self.stream.fileno()).columns
            self.stream.write("\r" + text[: max(width - 1, 20)].ljust(max(width - 1, 20)))
        else:
            self.stream.write(f"reproduce: {text}\n")
        self.stream.flush()

    def close(self) -> None:
        self.update(force=True)
        if self._tty:
            self.stream.write("\n")
            self.stream.flush()


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"
