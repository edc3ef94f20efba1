"""The camera's faults: frames lost (alone or in bursts), late (a fixed and a jittered
latency), frozen (the last frame delivered again), and the camera failing for good.

A camera source takes a frame once per control period. :class:`FaultProcess` decides, for
the period starting at time ``t``, what the frame is:

- ``"ok"``: a new frame, taken ``delay`` seconds ago (``latency`` plus a uniform draw of
  up to ``jitter``: a depth camera and its segmentation run 30 to 150 ms behind the world);
- ``"lost"``: no frame. A period starts a loss with probability ``lost``; the loss lasts a
  uniform draw of up to ``burst`` seconds (at least the period): lost frames come in
  bursts, as a camera's do when its link or its driver stalls;
- ``"frozen"``: the last frame again, with its own time stamp (a pipeline that stalls
  repeats its last frame; the stamp, not the image, tells: a still scene with still arms
  gives the same image twice);
- ``"failed"``: no frame, for good, from ``fails_at`` seconds into the episode.

What the consumers make of it: the policy's observation keeps the last frame it was given;
the monitor (:mod:`~mldenv.world.separation`) grows what the last frame showed with its
age, and stops the arms when that age passes its watchdog bound.

All draws come from one generator, seeded per episode: the same seed gives the same faults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["FAULTS", "FRAME_STATES", "FaultProcess", "SensorFaults"]

#: What a period's frame can be.
FRAME_STATES = ("ok", "lost", "frozen", "failed")


@dataclass(frozen=True)
class SensorFaults:
    """The camera's faults (see the module docstring); all zero: a camera that never
    fails."""

    lost: float = 0.0
    """Probability that a period's frame starts a loss."""
    burst: float = 0.0
    """The longest loss, seconds (each a uniform draw up to this; at least one period)."""
    latency: float = 0.0
    """Seconds from the world to the frame that shows it."""
    jitter: float = 0.0
    """Up to this many seconds more, drawn per frame."""
    frozen: float = 0.0
    """Probability that a period's frame is the last one again."""
    fails_at: float | None = None
    """Seconds into the episode from which the camera gives no frame (None: never)."""

    def __post_init__(self) -> None:
        for name in ("lost", "frozen"):
            value = getattr(self, name)
            if not (_number(value) and 0.0 <= value < 1.0):
                raise ValueError(f"sensor_faults.{name} must be in [0, 1), got {value!r}")
        for name in ("burst", "latency", "jitter"):
            value = getattr(self, name)
            if not (_number(value) and math.isfinite(value) and value >= 0.0):
                raise ValueError(
                    f"sensor_faults.{name} must be a finite number of seconds >= 0, got {value!r}"
                )
        at = self.fails_at
        if at is not None and not (_number(at) and math.isfinite(at) and at >= 0.0):
            raise ValueError(
                f"sensor_faults.fails_at must be None or a finite time >= 0, got {at!r}"
            )

    @property
    def active(self) -> bool:
        return any(
            getattr(self, f.name) not in (0.0, None) for f in fields(self) if f.name != "burst"
        )

    @property
    def most_delay(self) -> float:
        """The oldest a new frame can be when it arrives, seconds."""
        return self.latency + self.jitter

    @classmethod
    def named(cls, name: str) -> SensorFaults:
        """One of :data:`FAULTS` by its name."""
        if name not in FAULTS:
            raise ValueError(f"sensor faults must be one of {tuple(FAULTS)}, got {name!r}")
        return FAULTS[name]


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


#: The faults the evaluation runs by name (``--sensor-faults``): a loss started in one
#: period of ten, lasting up to 1 s; frames 100 ms late, and up to 50 ms more; a frame in
#: five the last one again; the camera failing for good 1.5 s into the episode.
FAULTS = {
    "lost": SensorFaults(lost=0.1, burst=1.0),
    "late": SensorFaults(latency=0.1, jitter=0.05),
    "frozen": SensorFaults(frozen=0.2),
    "camera_fails": SensorFaults(fails_at=1.5),
}


class FaultProcess:
    """The seeded faults of one camera over an episode (see the module docstring).

    Args:
        faults: the faults.
        period: the control period, seconds (a loss lasts at least one).
    """

    def __init__(self, faults: SensorFaults, period: float) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"period must be finite and > 0, got {period}")
        self.faults, self.period = faults, period
        self.rng = np.random.default_rng(0)
        self._lost_until = -math.inf
        self._started = False

    def reset(self, seed: int) -> None:
        """A new episode: no loss under way, nothing delivered yet."""
        self.rng = np.random.default_rng(seed)
        self._lost_until = -math.inf
        self._started = False

    def next(self, t: float) -> tuple[str, float]:
        """The frame of the period starting at ``t`` (seconds into the episode): one of
        :data:`FRAME_STATES` and, for ``"ok"``, how long ago it was taken."""
        f = self.faults
        if f.fails_at is not None and t >= f.fails_at - 1e-9:
            return "failed", 0.0
        # Every draw is made every period, so that one fault's draws do not shift another's.
        starts_loss, length = self.rng.random() < f.lost, self.rng.uniform(0.0, f.burst)
        freezes, late = self.rng.random() < f.frozen, f.latency + self.rng.uniform(0.0, f.jitter)
        if t < self._lost_until - 1e-9:
            return "lost", 0.0
        # The first frame of an episode always arrives: a camera that is up at the start.
        if self._started and starts_loss:
            self._lost_until = t + max(self.period, length)
            return "lost", 0.0
        if self._started and freezes:
            return "frozen", 0.0
        self._started = True
        return "ok", late
