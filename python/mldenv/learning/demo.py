"""``mldenv demo``: an animation (GIF or WebP) of two arms in the cell with the people
walking, in any scenario (``scenario="in_the_way"`` puts a person in an arm's way).

Each control step is drawn in ``smooth`` frames, in real time: between two steps the
arms' joints move along the straight line in joint space that the held velocity command
gives (the kinematic mode's exact path; the physics' within its motor lag) and the people
walk on. The in-between frames are posed in PyBullet with its state saved and restored
around them, so the episode runs as it would unwatched. Drawn over every frame: each
arm's 0.40 m safety spheres about its four distance frames (red where a person's body is
inside one: the simulation's truth; green otherwise), the obstacle points the arm
perceived when it chose its action (its observation source's nearest points: yellow for
robot-1, cyan for robot-2), the scenario, the time and each arm's true distance to the
nearest person. Shielded (``shield="ssm"``), the monitor's verdict on each arm's step is
written by its tool: ``SLOW 40%`` in orange where it scaled the command, ``STOP`` in red
for a protective stop, and beside the arm's distance in the corner. With a camera source,
a line says the camera's frame (``ok``, ``lost``, ``frozen``, ``failed``), its age and the
watchdog's stop; with floor scanners, their returns are magenta dots at the people's legs.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mldenv import geometry
from mldenv.envs.parallel import SharedWorkspaceParallelEnv
from mldenv.learning.evaluation import act, load_controllers, policies_flat, start_episode
from mldenv.sim.cell import AGENTS
from mldenv.sim.people import body_distances
from mldenv.world.physics import PhysicsDynamics
from mldenv.world.workspace import View, Workspace

__all__ = ["DEMO_VIEW", "FORMATS", "Painter", "perceived", "record", "verdict"]

FloatArray = npt.NDArray[np.float64]
#: Each arm's colour for the points it perceives.
POINT_COLOURS = {"robot_1": (255, 220, 0), "robot_2": (0, 220, 255)}
#: The floor scanners' returns.
SCAN_COLOUR = (220, 0, 220)
FORMATS = (".gif", ".webp")
LEGEND = (
    "circles: 0.40 m safety spheres (red: a person's body inside)\n"
    "dots: the obstacle points each arm perceives (yellow robot_1, cyan robot_2)"
)
SHIELD_LEGEND = "\ntags: the speed and separation monitor slowed (SLOW) or stopped (STOP) the arm"
SCANNER_LEGEND = "\nmagenta: the floor scanners' returns (the people's legs)"
#: The shield's marks: a slowed command, a protective stop.
SLOW, STOP = (235, 140, 0), (220, 0, 0)
#: Closer than the env's view: the arms, the boxes and the people by them fill the frame.
DEMO_VIEW = View((1.9, -2.5, 2.0), (-0.1, -0.15, 0.55), 55.0)


def record(
    robot_1: str,
    robot_2: str,
    output: str | Path,
    seed: int = 10_000,
    episodes: int = 2,
    width: int = 640,
    height: int = 480,
    smooth: int = 4,
    **world: Any,
) -> Path:
    """Plays ``episodes`` seeded episodes of both arms (trained directories or fixed
    controllers) and writes them to ``output`` (``.gif`` or ``.webp``): ``smooth`` frames
    per control step of ``width`` x ``height``, with the overlays of the module
    docstring; ``world`` are the cell's options (``scenario``, ``dynamics``, ...)."""

    out = Path(output)
    if out.suffix.lower() not in FORMATS:
        raise ValueError(f"output must be a {' or '.join(FORMATS)} file, got {out}")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if smooth < 1:
        raise ValueError(f"smooth must be >= 1, got {smooth}")
    if width < 64 or height < 48:
        raise ValueError(f"the frames must be at least 64 x 48, got {width} x {height}")
    world.setdefault("flat_observation", policies_flat(robot_1, robot_2))
    env = SharedWorkspaceParallelEnv(render_mode="rgb_array", **world)
    w = env.world
    try:
        controllers = load_controllers(robot_1, robot_2, env, seed)
        painter = Painter(w, width, height)
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            start_episode(controllers)
            seen = perceived(w)
            painter.add(seen, w.t)
            while env.agents:
                q0 = {a: w.joint_positions(a) for a in AGENTS}
                t0 = w.t
                obs, *_ = env.step({a: act(controllers[a], a, obs[a]) for a in env.agents})
                painter.frames += painter.between(q0, t0, smooth, seen)
                seen = perceived(w)
                painter.add(seen, w.t)
    finally:
        env.close()
    return painter.save(out, w.config.control_period / smooth)


def perceived(w: Workspace) -> dict[str, FloatArray]:
    """Each arm's perceived obstacle points now, (M, 3) in the world."""
    out = {}
    for agent in AGENTS:
        arm = w.cell.robots[agent]
        features = w.state(agent).features
        base = geometry.pose_to_matrix(arm.base_position, arm.base_orientation)
        pts = features.points[features.mask].reshape(-1, 3)
        out[agent] = pts @ base[:3, :3].T + base[:3, 3]
    return out


def verdict(w: Workspace, agent: str) -> tuple[str, tuple[int, int, int]] | None:
    """The shield's mark for ``agent``'s last step and its colour: ``STOP``, ``SLOW 40%``,
    or None (unshielded, or the command kept)."""
    shield = w.shield
    if shield is None:
        return None
    a = AGENTS.index(agent)
    if shield.stop[0, a]:
        return "STOP", STOP
    if shield.intervened[0, a]:
        return f"SLOW {shield.scale[0, a]:.0%}", SLOW
    return None


class Painter:
    """The frames of one workspace at one size: PyBullet's render from :data:`DEMO_VIEW`
    with the overlays of the module docstring."""

    def __init__(self, w: Workspace, width: int, height: int) -> None:
        self.w, self.width, self.height = w, width, height
        self.view, self.proj = w.view(width, height, DEMO_VIEW)
        # Reads PyBullet's bodies as they stand: the true gaps of what is drawn, also in
        # the frames posed by hand.
        self.posed = PhysicsDynamics(w.sim, w.cell, w.people, 1)
        from PIL import ImageFont

        self.font = ImageFont.load_default(size=max(12, height // 30))
        #: The frames drawn so far (:meth:`add`).
        self.frames: list[Any] = []

    def add(self, seen: dict[str, FloatArray], t: float, extra: Sequence[str] = ()) -> None:
        """Draws the cell now (:meth:`frame`) as the next frame."""
        self.frames.append(self.frame(seen, t, extra=extra))

    def save(self, output: str | Path, seconds: float) -> Path:
        """Writes the frames to ``output`` (``.gif`` or ``.webp``), ``seconds`` apart."""
        out = Path(output)
        if out.suffix.lower() not in FORMATS:
            raise ValueError(f"output must be a {' or '.join(FORMATS)} file, got {out}")
        if not self.frames:
            raise ValueError("no frames to write")
        out.parent.mkdir(parents=True, exist_ok=True)
        first, *rest = self.frames
        first.save(
            out,
            save_all=True,
            append_images=rest,
            duration=round(1000 * seconds),
            loop=0,
            quality=70,
        )
        return out

    def between(
        self, q0: dict[str, FloatArray], t0: float, smooth: int, seen: dict[str, FloatArray]
    ) -> list[Any]:
        """The ``smooth - 1`` frames between the state at (``q0``, ``t0``) and now."""
        if smooth == 1:
            return []
        w = self.w
        w.dynamics.sync()
        c = w.sim.client
        q1 = {a: w.joint_positions(a) for a in AGENTS}
        t1 = w.t
        saved = c.saveState()
        frames = []
        try:
            for k in range(1, smooth):
                f = k / smooth
                for a in AGENTS:
                    w.cell.robots[a].reset(q0[a] + f * (q1[a] - q0[a]))
                for person, walk, start in zip(w.people, w.walks, w.starts, strict=False):
                    person.follow(walk, t0 + f * (t1 - t0) - start)
                frames.append(self.frame(seen, t0 + f * (t1 - t0), synced=False))
        finally:
            c.restoreState(saved)
            c.removeState(saved)
            # The people's own record of where they are: put back with them.
            for person, walk, start in zip(w.people, w.walks, w.starts, strict=False):
                person.follow(walk, t1 - start)
        return frames

    def frame(
        self,
        seen: dict[str, FloatArray],
        t: float,
        synced: bool = True,
        extra: Sequence[str] = (),
    ) -> Any:
        """The cell as PyBullet shows it at time ``t``, with the overlays and ``extra``
        lines of text; ``synced=False``: PyBullet's bodies are posed by hand, draw them as
        they stand."""
        from PIL import Image, ImageDraw

        w = self.w
        img = Image.fromarray(w.render(self.width, self.height, sync=synced, camera=DEMO_VIEW))
        draw = ImageDraw.Draw(img)
        right = self.view[0, :3]
        poses = [p.pose_matrix() for p in w.people if p.present]
        radius = w.config.safety_radius
        lines = [f"{_scenario(w)}  t = {t:4.1f} s"]
        for agent in AGENTS:
            centres = w.cell.robots[agent].distance_frame_positions()
            inside = np.asarray((body_distances(poses, centres) < radius).any(axis=0), dtype=bool)
            for centre, hit in zip(centres, inside, strict=True):
                u, v = self._pixel(centre)
                edge, _ = self._pixel(centre + right * radius)
                if u is not None and v is not None and edge is not None:
                    du = abs(edge - u)
                    colour = (230, 40, 40) if hit else (40, 200, 80)
                    draw.ellipse((u - du, v - du, u + du, v + du), outline=colour, width=2)
            for p in seen[agent]:
                u, v = self._pixel(p)
                if u is not None and v is not None:
                    draw.ellipse((u - 3, v - 3, u + 3, v + 3), fill=POINT_COLOURS[agent])
            gap = float(self.posed.person_gaps(agent).min(initial=np.inf))
            line = f"{agent}: person {'-' if not np.isfinite(gap) else f'{gap:.2f} m'}"
            mark = verdict(w, agent)
            if mark is not None:
                text, colour = mark
                u, v = self._pixel(centres[3])
                if u is not None and v is not None:
                    # A filled tag beside the tool: readable over the arm and the floor.
                    box = draw.textbbox((u + 12, v - 22), text, font=self.font)
                    draw.rectangle((box[0] - 3, box[1] - 2, box[2] + 3, box[3] + 2), fill=colour)
                    draw.text((u + 12, v - 22), text, fill=(255, 255, 255), font=self.font)
                line += f"  ssm {text}"
            lines.append(line)
        lines += self._sensor_lines(draw)
        lines += extra
        draw.multiline_text((8, 6), "\n".join(lines), fill=(0, 0, 0))
        legend = LEGEND + (SHIELD_LEGEND if w.shield is not None else "")
        legend += SCANNER_LEGEND if w.scanner is not None else ""
        draw.multiline_text(
            (8, self.height - 16 - 14 * legend.count("\n")), legend, fill=(60, 60, 60)
        )
        return img

    def _sensor_lines(self, draw: Any) -> list[str]:
        """The camera's state (a camera source) as a line, and the floor scanners'
        returns drawn as magenta dots at the people's legs."""
        w = self.w
        if w.sensor is None:
            return []
        status = w.sensor_status()
        line = f"camera: {status.frame}"
        if status.frame != "ok" or status.frame_age > 0:
            line += f", newest frame {status.frame_age:.2f} s old"
        if status.watchdog:
            line += "  watchdog STOP"
        if w.scanner is not None:
            for p in w.last_scan():
                u, v = self._pixel(p)
                if u is not None and v is not None:
                    draw.ellipse((u - 2, v - 2, u + 2, v + 2), fill=SCAN_COLOUR)
            stale = w.shield is not None and status.frame_age > w.config.ssm.watchdog
            line += f"  scanners: {len(w.last_scan())} returns" + (", alone" if stale else "")
        return [line]

    def _pixel(self, point: FloatArray) -> tuple[float | None, float | None]:
        """The pixel of a world point (None behind the camera)."""
        clip = self.proj @ self.view @ np.append(point, 1.0)
        if clip[3] <= 1e-9:
            return None, None
        x, y = clip[0] / clip[3], clip[1] / clip[3]
        return (x + 1) / 2 * self.width, (1 - y) / 2 * self.height


def _scenario(w: Workspace) -> str:
    s = w.config.scenario
    return s if isinstance(s, str) else "+".join(s)
