"""Speed and separation monitoring (ISO/TS 15066): a safety layer between every
controller and the arms that no controller can override.

Before each control period the shield asks :class:`mldenv.geometry.SeparationMonitor`
(the Rust kernel, which documents the bound) for the largest scale of each arm's command
that keeps every person beyond the protective separation distance
``S_p = v_h (T_r + T_s) + S_r + S_s + C + Z_d + Z_r``, scales the command by it, and
records the verdict: ``info["shield_scale"]``, ``info["shield_stop"]`` (a protective
stop: no scale keeps the distance, the arm is held), ``info["shield_intervened"]`` (a
moving command was slowed or stopped). The physics mode checks again every 50 ms of the
period (:data:`CHECKS`; ``T_r`` is the time between checks), re-scaling the held command:
its ``shield_scale`` is the mean over the period's checks, ``shield_stop`` a stop at any.

What the people are to the monitor is what the obstacle source gives:

- ``privileged``: each person's body capsules, exactly;
- ``camera_labels`` and ``pointnet``: the human points the camera saw this frame, and the
  human points of earlier frames whose places the camera does not see now (behind an
  arm, out of view, no return: :meth:`~mldenv.sensing.pointcloud.PointCloudSensor.sees`),
  up to :attr:`SsmConfig.memory` seconds old, each grown into a ball of radius ``v_h``
  times its age: a person hidden under an arm is still where they could have got to
  since. A remembered point whose place is seen again is dropped (the frame shows what is
  there now); one hidden for longer than the memory is forgotten, so an arm that hides
  a person's last seen place from the camera waits at most that long. What this does not
  guard: a body part that moves from a place seen again into a hidden one between two
  frames (docs/safety.md measures what the memory costs).

The person's approach speed ``v_h`` is ISO 13855's 1.6 m/s by default; with
``measured_speed`` (privileged source only: it knows who is who) each person's speed is
taken from the last two frames, plus :attr:`SsmConfig.speed_margin`, and a person seen for
the first time gets the 1.6 m/s bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.sim.people import CAPSULES
from mldenv.world.truth import REACH, REST_SPEED

__all__ = ["ISO_13855_SPEED", "SHIELDS", "STOPPING_TIME", "Shield", "SsmConfig"]

FloatArray = npt.NDArray[np.float64]

#: The shields an environment can run: none, or speed and separation monitoring.
SHIELDS = (None, "ssm")
#: Joint speeds at or under this move no point of an arm at REST_SPEED.
_STILL = REST_SPEED / REACH
#: ISO 13855's approach speed of a walking person's body, m/s.
ISO_13855_SPEED = 1.6
#: Checks per control period by dynamics: the physics mode re-checks the held command
#: every 50 ms (12 of its 72 steps), as a safety controller runs faster than the policy;
#: the kinematic mode steps a whole period in one Rust call and checks once.
CHECKS = {"physics": 6, "kinematic": 1}
#: T_s per dynamics, seconds. Physics: measured (``tests/world/test_separation.py``): the
#: simulated UR10 commanded to rest from full speed on every joint is under 1e-3 rad/s
#: within 92 ms over 8 random poses, but gravity first speeds a joint up (the elbow from
#: 3.15 to 3.44 rad/s), so it travels up to 0.19 rad, 1.2 times the v0 T_s / 2 of a
#: linear brake over 0.1 s; 0.15 s holds both. A real UR10's stop data (its manual's
#: stopping time charts) belong here for a real cell. Kinematic: the commanded velocity
#: takes effect within the control period's first tick.
STOPPING_TIME = {"physics": 0.15, "kinematic": 0.0}


@dataclass(frozen=True)
class SsmConfig:
    """The protective separation distance's terms (see the module docstring)."""

    person_speed: float = ISO_13855_SPEED
    """v_h, m/s: how fast a person may approach (ISO 13855's 1.6 m/s)."""
    measured_speed: bool = False
    """Take each person's speed from the last two frames (privileged source only)."""
    speed_margin: float = 0.3
    """Added to a measured speed, m/s: what a person may gain within a period."""
    checks: int | None = None
    """Checks per control period (the command is re-scaled at each); None:
    :data:`CHECKS` of the dynamics. The kinematic mode takes 1 only."""
    reaction_time: float | None = None
    """T_r, seconds; None: the time between two checks (a scaled command holds that
    long)."""
    stopping_time: float | None = None
    """T_s, seconds; None: :data:`STOPPING_TIME` of the dynamics."""
    intrusion: float = 0.05
    """C, metres."""
    person_uncertainty: float | None = None
    """Z_d, metres; None: 0 for the privileged source (exact bodies), 0.03 for the camera
    sources (their depth noise and quantisation)."""
    robot_uncertainty: float = 0.01
    """Z_r, metres."""
    memory: float = 2.0
    """How long the camera sources keep a person's last points while their places stay
    hidden, seconds (an arm over them waits at most this long)."""
    watchdog: float = 0.5
    """The oldest the camera's newest frame may be at a check, seconds: beyond it the
    monitor gives a protective stop until a newer frame arrives (with floor scanners, it
    goes on with theirs alone). With 0.3 s control periods one lost frame is bridged by
    the last one's grown elements (0.3 s old, 0.45 s with 150 ms of latency), a second
    is not."""

    def __post_init__(self) -> None:
        optional = ("reaction_time", "stopping_time", "person_uncertainty")
        for name in ("person_speed", "speed_margin", "intrusion", "robot_uncertainty", "memory"):
            _check_non_negative(name, getattr(self, name), optional=False)
        _check_non_negative("watchdog", self.watchdog, optional=False)
        if self.watchdog == 0:
            raise ValueError("ssm.watchdog must be > 0 (a frame is some time old at a check)")
        for name in optional:
            _check_non_negative(name, getattr(self, name), optional=True)
        if self.reaction_time == 0:
            raise ValueError("ssm.reaction_time must be > 0 (a command holds for some time)")
        if self.checks is not None and not (isinstance(self.checks, int) and self.checks >= 1):
            raise ValueError(f"ssm.checks must be None or an int >= 1, got {self.checks!r}")


def _check_non_negative(name: str, value: object, optional: bool) -> None:
    """Raises ``ValueError`` naming ``ssm.<name>`` unless ``value`` is a finite number
    >= 0 (or, ``optional``, None)."""
    if optional and value is None:
        return
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        what = "None or a finite number >= 0" if optional else "a finite number >= 0"
        raise ValueError(f"ssm.{name} must be {what}, got {value!r}")


def check_shield(shield: str | None) -> None:
    """Raises ``ValueError`` unless ``shield`` is one of :data:`SHIELDS`."""
    if shield not in SHIELDS:
        raise ValueError(f"shield must be None or 'ssm', got {shield!r}")


class Shield:
    """The monitor of both arms of ``cells`` cells (see the module docstring).

    Args:
        config: the terms.
        arms: both arms' models, in :data:`~mldenv.sim.cell.AGENTS` order.
        period: the control period, seconds.
        dynamics: ``"physics"`` or ``"kinematic"`` (the default stopping time and checks).
        camera: whether the people come from a camera (points, remembered when unseen)
            rather than from the bodies (capsules).
        cells: independent cells.
        substeps: physics steps (or kinematic ticks) per period: checks fall on them, and
            in the physics mode the people a check sees were placed one step before.
    """

    def __init__(
        self,
        config: SsmConfig,
        arms: Sequence[geometry.ArmModel],
        period: float,
        dynamics: str,
        camera: bool,
        cells: int = 1,
        substeps: int = 1,
    ) -> None:
        if config.measured_speed and camera:
            raise ValueError(
                "ssm.measured_speed needs the privileged source: the camera sources do not "
                "know who is who between frames (use the 1.6 m/s bound)"
            )
        checks = min(CHECKS[dynamics], substeps) if config.checks is None else config.checks
        if checks > 1 and dynamics != "physics":
            raise ValueError(
                f"ssm.checks must be 1 with dynamics={dynamics!r}: the kinematic mode steps a "
                f"control period in one call"
            )
        if checks > substeps:
            raise ValueError(
                f"ssm.checks must be at most the {substeps} physics steps of a period, got {checks}"
            )
        #: Checks per control period, and physics steps between two of them.
        self.checks, self.every = checks, substeps // checks
        interval = period * self.every / substeps
        if config.reaction_time is not None and config.reaction_time < interval - 1e-12:
            raise ValueError(
                f"ssm.reaction_time must be at least the {interval:.3f} s between two checks "
                f"(a scaled command holds that long), got {config.reaction_time}"
            )
        # A check of the physics mode sees the people where the last physics step put them.
        self.lag = period / substeps if dynamics == "physics" else 0.0
        self._speeds = np.full(8, config.person_speed)
        self.config = config
        # The privileged source's people as frames, their capsules placed in Rust.
        self._body = None if camera else self._grown_body(config.person_speed)
        stopping = STOPPING_TIME[dynamics] if config.stopping_time is None else config.stopping_time
        #: T_s, seconds.
        self.stopping_time = stopping
        uncertainty = config.person_uncertainty
        if uncertainty is None:
            uncertainty = 0.03 if camera else 0.0
        self.monitor = geometry.SeparationMonitor(
            arms,
            interval if config.reaction_time is None else config.reaction_time,
            stopping,
            config.intrusion,
            uncertainty,
            config.robot_uncertainty,
        )
        n = (cells, len(arms))
        #: (cells, 2) the last verdicts: scale, protective stop, a moving command slowed.
        self.scale = np.ones(n)
        self.stop = np.zeros(n, dtype=bool)
        self.intervened = np.zeros(n, dtype=bool)
        #: (cells, 2) the smallest gap the monitor saw to a person, metres.
        self.separation = np.full(n, np.inf)
        # Per cell: the camera's earlier human points and when they were seen; the
        # people's last body frames and when (measured speeds); the elements of the last
        # frame and its time (a later check in the period ages them).
        self._seen: list[list[tuple[float, FloatArray]]] = [[] for _ in range(cells)]
        # Per cell: the floor scanners' earlier elements and when they were scanned.
        self._scanned: list[list[tuple[float, FloatArray]]] = [[] for _ in range(cells)]
        self._last_poses: list[tuple[float, FloatArray] | None] = [None] * cells
        self._frame: list[tuple[float, FloatArray, FloatArray] | None] = [None] * cells
        self._checked = np.zeros(cells, dtype=np.int64)

    def _grown_body(self, speed: float) -> FloatArray:
        """A person's capsules grown by how far ``speed`` carries them in :attr:`lag` (the
        people a physics check sees were placed one physics step before)."""
        body = CAPSULES.copy()
        body[:, 6] += speed * self.lag
        return body

    def reset(self, cell: int, arms: Sequence[int] | None = None) -> None:
        """Clears the verdicts of ``arms`` of ``cell``; with ``arms`` None (a new episode
        of the cell) both, and forgets what the cell's earlier frames showed."""
        if arms is None:
            self._seen[cell], self._scanned[cell] = [], []
            self._last_poses[cell] = self._frame[cell] = None
            arms = range(len(self.monitor))
        for a in arms:
            self.scale[cell, a] = 1.0
            self.stop[cell, a] = self.intervened[cell, a] = False
            self.separation[cell, a] = np.inf

    def verdict(self, cell: int, arm: int) -> tuple[float, bool, bool]:
        """The last verdict on ``arm`` of ``cell``: scale, protective stop, a moving
        command slowed."""
        return (
            float(self.scale[cell, arm]),
            bool(self.stop[cell, arm]),
            bool(self.intervened[cell, arm]),
        )

    def bodies(
        self, cell: int, poses: Sequence[FloatArray] | FloatArray, t: float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """The (P, 4, 4) frames and (P,) speeds of the people at body frames ``poses`` at
        world time ``t`` (the privileged source), for :meth:`apply` to place their
        capsules at."""
        cfg = self.config
        frames = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        if not cfg.measured_speed:
            if len(frames) > len(self._speeds):
                self._speeds = np.full(len(frames), cfg.person_speed)
            return frames, self._speeds[: len(frames)]
        speed = np.full(len(frames), cfg.person_speed)
        last = self._last_poses[cell]
        if last is not None and len(last[1]) and len(frames) and t > last[0]:
            # Each person is the one of the last frame nearest to where they stand now.
            now, before = frames[:, :3, 3], last[1][:, :3, 3]
            moved = np.linalg.norm(now[:, None] - before[None], axis=2).min(axis=1)
            speed = moved / (t - last[0]) + cfg.speed_margin
        self._last_poses[cell] = (t, frames) if len(frames) else None
        return frames, speed

    def points(
        self,
        cell: int,
        t: float,
        points: FloatArray,
        sees: Callable[[FloatArray], npt.NDArray[np.bool_]] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """(M, 7) person elements and (M,) speeds from the camera's human ``points``
        (N, 3) seen at world time ``t``, with the remembered ones grown by their age;
        ``sees``: whether the frame saw each of (K, 3) places (None: nothing is seen
        again, every remembered point is kept until the memory forgets it)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        rows = np.column_stack([p, p, np.zeros(len(p))])
        self._seen[cell] = self._remember(self._seen[cell], t, rows, sees)
        out = self._grown(self._seen[cell], t)
        speeds = np.full(len(out), self.config.person_speed)
        self._frame[cell] = (t, out, speeds)
        return out, speeds

    def scanned(
        self,
        cell: int,
        t: float,
        elements: FloatArray,
        sees: Callable[[FloatArray], npt.NDArray[np.bool_]],
        response_time: float,
    ) -> tuple[FloatArray, FloatArray]:
        """(M, 7) person elements and (M,) speeds from a floor scan at world time ``t``:
        its ``elements`` (N, 7), and the earlier scans' whose places ``sees`` says the scan
        does not see now (kept up to the memory), each grown by how far a person walks in
        its age and the scanner's ``response_time``."""
        rows = np.asarray(elements, dtype=np.float64).reshape(-1, 7)
        self._scanned[cell] = self._remember(self._scanned[cell], t, rows, sees)
        out = self._grown(self._scanned[cell], t + response_time)
        return out, np.full(len(out), self.config.person_speed)

    def _remember(
        self,
        store: list[tuple[float, FloatArray]],
        t: float,
        rows: FloatArray,
        sees: Callable[[FloatArray], npt.NDArray[np.bool_]] | None,
    ) -> list[tuple[float, FloatArray]]:
        """``store``'s element batches still held at time ``t`` (younger than the memory,
        places not seen again), with ``rows`` seen at ``t`` last."""
        kept = []
        for s, r in store:
            if t - s > self.config.memory + 1e-9:
                continue
            if sees is not None and len(r):
                r = r[~sees(r[:, :3])]
            if len(r):
                kept.append((s, r))
        kept.append((t, rows))
        return kept

    def _grown(self, store: list[tuple[float, FloatArray]], t: float) -> FloatArray:
        """Every batch of ``store``, each element's radius grown by ``v_h`` times its age
        at ``t``."""
        v = self.config.person_speed
        rows = []
        for s, r in store:
            grown = r.copy()
            grown[:, 6] += v * (t - s)
            rows.append(grown)
        return np.concatenate(rows) if rows else np.zeros((0, 7))

    def camera_age(self, cell: int, t: float) -> float:
        """Seconds from the newest camera frame to world time ``t`` (inf before the
        first)."""
        frame = self._frame[cell]
        return math.inf if frame is None else t - frame[0]

    def aged(self, cell: int, t: float) -> tuple[FloatArray, FloatArray]:
        """The elements of ``cell``'s last camera frame at world time ``t`` later in the
        period: each grown by ``v_h`` times the time since."""
        frame = self._frame[cell]
        if frame is None:
            return np.zeros((0, 7)), np.zeros(0)
        seen, rows, speeds = frame
        grown = rows.copy()
        grown[:, 6] += self.config.person_speed * (t - seen)
        return grown, speeds

    def apply(
        self,
        q: FloatArray,
        qdot: FloatArray,
        people: Sequence[tuple[FloatArray, FloatArray]],
        cells: Sequence[int],
        again: bool = False,
        current: FloatArray | None = None,
        blind: Sequence[bool] | None = None,
    ) -> FloatArray:
        """The commands ``qdot`` (C, A, D) at angles ``q`` (C, A, D) of ``cells`` scaled
        by the monitor, with ``people[i]`` what :meth:`bodies` (frames and speeds per
        person) or :meth:`points` (elements and speeds) gave for cell ``cells[i]``; the
        verdicts are kept: ``again``, a later check in the same period, adds to the
        period's (the mean scale, any stop, any slowing, the least gap);
        ``current``: the arms' joint velocities now (C, A, D) (None: at rest);
        ``blind[i]``: cell ``cells[i]``'s sensors have gone silent past the watchdog's bound
        (:attr:`SsmConfig.watchdog`): every moving command there is a protective stop."""
        if len(people) == 1:
            rows, speeds = people[0]
        else:
            rows = np.concatenate([p[0] for p in people])
            speeds = np.concatenate([p[1] for p in people])
        counts = np.array([len(p[0]) for p in people], dtype=np.int64)
        body = self._body
        if body is not None and self.config.measured_speed and len(speeds):
            # Measured speeds may exceed the bound: the bodies grow by the fastest's.
            body = self._grown_body(max(self.config.person_speed, float(speeds.max())))
        # A command that moves no point faster than REST_SPEED is no motion to slow
        # (truth.driven's threshold).
        v = self.monitor.verdicts(q, qdot, rows, speeds, counts, current, _STILL, body)
        stop, intervened = v.stop, v.intervened
        if blind is not None and any(blind):
            # Nothing known of the people now: what moves, stops.
            silent = np.asarray(blind, dtype=bool)
            moving = silent[:, None] & (np.abs(np.asarray(qdot)) > _STILL).any(axis=-1)
            scale = np.where(silent[:, None], 0.0, v.scale)
            stop, intervened = stop | moving, intervened | moving
            v = v._replace(scale=scale, stop=stop, intervened=intervened)
        if again:
            for i, c in enumerate(cells):
                n = self._checked[c]
                self.scale[c] = (self.scale[c] * n + v.scale[i]) / (n + 1)
                self.stop[c] |= stop[i]
                self.intervened[c] |= intervened[i]
                self.separation[c] = np.minimum(self.separation[c], v.separation[i])
                self._checked[c] = n + 1
        elif len(cells) == len(self.scale):
            # Every cell (the batch's step): the verdicts are the new record.
            self.scale, self.stop, self.intervened = v.scale, stop, intervened
            self.separation = v.separation
            self._checked[:] = 1
        else:
            for i, c in enumerate(cells):
                self.scale[c], self.stop[c] = v.scale[i], stop[i]
                self.intervened[c], self.separation[c] = intervened[i], v.separation[i]
                self._checked[c] = 1
        out: FloatArray = qdot * v.scale[:, :, None]
        return out
