"""A shift as a Rerun recording (``mldenv shift --record FILE.rrd``): the cell once per
control period, streamed into a ``.rrd`` file that the Rerun viewer opens
(``rerun FILE.rrd``), also while it is being written.

Everything is on the timeline ``shift_time`` (seconds of shift), in the world frame
(metres, z up), one row per control period and the shift's start:

- ``world/arms/<arm>``: the arm as a line strip from its base through its link frames;
- ``world/spheres/<arm>``: its 0.40 m safety spheres about its four distance frames, red
  where a person's body is inside one (the simulation's truth), green otherwise;
- ``world/verdicts/<arm>``: shielded (``shield="ssm"``), the monitor's verdict on the
  arm's last step by its tool, ``SLOW 40%`` in orange or ``STOP`` in red (the demo's
  tags), and ``shield/scale/<arm>`` the scale it kept of the command;
- ``world/perceived/<arm>``: the obstacle points the arm perceived, its observation
  source's nearest points (yellow for robot-1, cyan for robot-2, as in the demo);
- ``world/people``: the people's cloud the obstacle source built, labelled human;
- ``world/table_camera``: with a camera over the table (``camera_labels``, ``pointnet``),
  its last cloud labelled by class (the mask's or the segmenter's), every n-th point of
  at most :data:`CLOUD_POINTS`;
- ``world/items``: the heap's items on the table or in a gripper at their grip centres,
  coloured by kind; ``world/sight`` the items the arms' sight reports;
- ``metrics/items_sorted/<arm>``: the items the arm has sorted into its box.

Rerun (the ``rerun-sdk`` package) is an optional extra: ``pip install 'mldenv[viewer]'``.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mldenv.learning.demo import POINT_COLOURS, perceived, verdict
from mldenv.sensing.labels import CLASSES, HUMAN
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import body_distances
from mldenv.world.heap import HELD, TABLE
from mldenv.world.itemsight import CameraSight
from mldenv.world.shift import ShiftWorld

if TYPE_CHECKING:
    import rerun

__all__ = ["CLOUD_POINTS", "SUFFIX", "TIMELINE", "ShiftRecorder", "check_record"]

FloatArray = npt.NDArray[np.float64]
SUFFIX = ".rrd"
TIMELINE = "shift_time"
#: The most points of the table camera's cloud kept per period: its 320 x 240 frame,
#: whole, would make a 120 s shift's recording gigabytes.
CLOUD_POINTS = 4000
#: Each class's colour in the clouds (label order, :data:`~mldenv.sensing.labels.CLASSES`).
CLASS_COLOURS = ((150, 110, 70), (230, 60, 60), (90, 160, 90), (150, 150, 160), (240, 170, 0))
KIND_COLOURS = {"bolt": (235, 140, 0), "nut": (70, 110, 230)}
ARM_COLOURS = {"robot_1": (200, 170, 0), "robot_2": (0, 170, 200)}
FREE, INSIDE = (40, 200, 80), (230, 40, 40)


def check_record(path: str | Path) -> Path:
    """``path`` as a path, checked to name a ``.rrd`` file (``ValueError`` otherwise)."""
    out = Path(path)
    if out.suffix.lower() != SUFFIX:
        raise ValueError(f"the record must be a {SUFFIX} file (a Rerun recording), got {out}")
    return out


class ShiftRecorder:
    """Streams a shift, one control period at a time, into a Rerun recording (see the
    module docstring).

    Args:
        path: the ``.rrd`` file written (its folder made if need be).

    Raises:
        ValueError: ``path`` is not a ``.rrd`` file.
        ModuleNotFoundError: Rerun is not installed (the ``viewer`` extra).
    """

    def __init__(self, path: str | Path) -> None:
        out = check_record(path)
        try:
            import rerun as rr
        except ModuleNotFoundError as e:
            raise ModuleNotFoundError(
                "recording a shift needs Rerun (the rerun-sdk package): "
                "pip install 'mldenv[viewer]'",
                name="rerun",
            ) from e
        self.rr = rr
        self.path = out
        out.parent.mkdir(parents=True, exist_ok=True)
        self.stream: rerun.RecordingStream | None = rr.RecordingStream("mldenv_shift")
        self.stream.save(out)
        self.stream.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        classes = [
            rr.AnnotationInfo(id=i, label=name, color=colour)
            for i, (name, colour) in enumerate(zip(CLASSES, CLASS_COLOURS, strict=True))
        ]
        self.stream.log("world", rr.AnnotationContext(classes), static=True)

    def add(self, world: ShiftWorld) -> None:
        """Logs the cell as it stands now at ``world.t``."""
        if self.stream is None:
            raise ValueError(f"the recording {self.path} is closed")
        rr, s, w = self.rr, self.stream, world.workspace
        s.set_time(TIMELINE, duration=world.t)
        links = w.dynamics.link_poses()[0]
        poses = w.dynamics.people_poses()
        seen = perceived(w)
        for a, agent in enumerate(AGENTS):
            base = w.cell.robots[agent].base_position
            strip = np.vstack([base, links[a, :, :3, 3]])
            s.log(
                f"world/arms/{agent}",
                rr.LineStrips3D([strip], colors=[ARM_COLOURS[agent]], radii=0.02),
            )
            centres = w.distance_frames(agent)
            radius = w.config.safety_radius
            inside = np.asarray((body_distances(poses, centres) < radius).any(axis=0), dtype=bool)
            s.log(
                f"world/spheres/{agent}",
                rr.Ellipsoids3D(
                    centers=centres,
                    radii=np.full(len(centres), radius),
                    colors=[INSIDE if hit else FREE for hit in inside],
                    fill_mode=rr.components.FillMode.MajorWireframe,
                ),
            )
            s.log(
                f"world/perceived/{agent}",
                rr.Points3D(seen[agent], colors=[POINT_COLOURS[agent]], radii=0.012),
            )
            if w.shield is not None:
                mark = verdict(w, agent)
                if mark is None:
                    s.log(f"world/verdicts/{agent}", rr.Clear(recursive=False))
                else:
                    text, colour = mark
                    tag = rr.Points3D(
                        centres[-1:], labels=[text], colors=[colour], radii=0.03, show_labels=True
                    )
                    s.log(f"world/verdicts/{agent}", tag)
                s.log(f"shield/scale/{agent}", rr.Scalars(float(w.shield.scale[0, a])))
            s.log(f"metrics/items_sorted/{agent}", rr.Scalars(world.metrics[a].items_sorted))
        people, _ = w.person_cloud()
        s.log("world/people", rr.Points3D(people, class_ids=HUMAN, radii=0.01))
        sight = world.task.sight
        if isinstance(sight, CameraSight):
            step = max(1, -(-len(sight.points) // CLOUD_POINTS))
            s.log(
                "world/table_camera",
                rr.Points3D(sight.points[::step], class_ids=sight.labels[::step], radii=0.004),
            )
        heap = world.heap
        on = np.flatnonzero((heap.place == TABLE) | (heap.place == HELD))
        kinds = [heap.kinds[i] for i in on]
        s.log(
            "world/items",
            rr.Points3D(
                heap.centres()[on].reshape(-1, 3),
                colors=[KIND_COLOURS[k] for k in kinds],
                labels=kinds,
                radii=0.02,
            ),
        )
        s.log(
            "world/sight",
            rr.Points3D(
                sight.centres.reshape(-1, 3),
                colors=[KIND_COLOURS[k] for k in sight.kinds],
                radii=0.008,
            ),
        )

    def close(self) -> Path:
        """Writes what is pending and closes the file; returns its path. Closing twice is
        closing once."""
        if self.stream is not None:
            self.stream.flush()
            self.stream.disconnect()
            self.stream = None
        return self.path
