"""The physics side: one PyBullet client per simulation, and where the assets live.

Every object of the cell talks to PyBullet through a :class:`Simulation`, never through the
module-level ``pybullet`` functions, so two simulations in one process cannot disturb each
other and closing one releases exactly its own client. This is the package's only importer
of ``pybullet``: PyBullet's C code writes a build-time banner to the process's standard
error when it is imported and one ``argv[i]=`` line per connection argument to its
standard output for every client it connects, and both are kept out of the output of the
commands and environments here (:func:`quiet_native_output`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import shutil
import sys
import tempfile
import weakref
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

__all__ = ["ASSETS", "Simulation", "quiet_native_output"]

#: The URDFs and meshes shipped inside the package.
ASSETS = Path(__file__).resolve().parent.parent / "assets"

#: What PyBullet prints on import and on connecting, and nothing else.
_BANNER = re.compile(r"^(pybullet build time: .*|argv\[\d+\]=.*)$")


@contextlib.contextmanager
def quiet_native_output() -> Iterator[None]:
    """Runs the block with the process's file descriptors 1 and 2 redirected to temporary
    files, then writes back to each whatever was printed there except PyBullet's banner
    lines: native code's other messages (a warning, an error) still reach standard output
    and standard error, after the block, also when the block raised."""
    try:
        libc: Any = ctypes.CDLL(None)
    except OSError:  # no C library to flush through (not a POSIX system): leave it be
        yield
        return
    streams = ((1, sys.stdout), (2, sys.stderr))
    saved = []
    for fd, stream in streams:
        stream.flush()
        captured = tempfile.TemporaryFile()
        saved.append((fd, stream, os.dup(fd), captured))
        os.dup2(captured.fileno(), fd)
    try:
        yield
    finally:
        # C's stdio buffers may hold what PyBullet printed: flushed into the files first.
        libc.fflush(None)
        for fd, stream, original, captured in saved:
            os.dup2(original, fd)
            os.close(original)
            captured.seek(0)
            text = captured.read().decode(errors="replace")
            captured.close()
            rest = [line for line in text.splitlines() if not _BANNER.match(line)]
            if rest:
                stream.write("\n".join(rest) + "\n")
                stream.flush()


with quiet_native_output():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


class Simulation:
    """Owns one PyBullet physics client.

    Args:
        gui: open the PyBullet GUI instead of the headless DIRECT server.
        physics_hz: physics steps per simulated second.
    """

    def __init__(self, gui: bool = False, physics_hz: float = 240.0) -> None:
        if not physics_hz > 0:
            raise ValueError(f"physics_hz must be > 0, got {physics_hz}")
        self.physics_hz = float(physics_hz)
        with quiet_native_output():
            self._client: BulletClient | None = BulletClient(
                connection_mode=pybullet.GUI if gui else pybullet.DIRECT
            )
        self._client.resetSimulation()
        # Fixed substeps and solver iterations: the same actions give the same states.
        self._client.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / self.physics_hz,
            numSubSteps=0,
            numSolverIterations=50,
            deterministicOverlappingPairs=1,
        )
        self._client.setGravity(0.0, 0.0, -9.81)
        # Bound once: BulletClient resolves every attribute through a Python wrapper, and
        # the step runs hundreds of times per control step.
        self._step = self._client.stepSimulation
        # Bodies given as text go through files here; removed on close, or when the
        # simulation is collected unclosed (weakref.finalize runs once, without warnings).
        self._scratch = Path(tempfile.mkdtemp(prefix="mldenv-"))
        self._cleanup = weakref.finalize(self, shutil.rmtree, self._scratch, True)
        # What puts the bodies where the world has them, in the order they were marked
        # (a dict: one entry per callable however often it is marked).
        self._updates: dict[Callable[[], None], None] = {}

    @property
    def client(self) -> BulletClient:
        """The PyBullet client, its bodies up to date (:meth:`mark_stale`); raises once the
        simulation is closed."""
        if self._client is None:
            raise RuntimeError("the simulation is closed")
        if self._updates:
            self.refresh()
        return self._client

    def mark_stale(self, update: Callable[[], None]) -> None:
        """Says that PyBullet's bodies are not where the world has them, and that
        ``update`` puts them there: the next read through :attr:`client` (or
        :meth:`refresh`) calls it first, with every other update marked since the last
        read (each once, in the order first marked). How the kinematic mode keeps
        PyBullet's bodies (the arms and people, the items of a shift) up to date only when
        something reads them."""
        self._updates[update] = None

    def refresh(self) -> None:
        """Brings PyBullet's bodies up to date, if they are stale."""
        updates, self._updates = self._updates, {}
        for update in updates:
            update()

    def load_urdf(self, relative: str, **kwargs: Any) -> int:
        """Loads ``ASSETS / relative`` and returns its body id."""
        path = ASSETS / relative
        if not path.is_file():
            raise FileNotFoundError(f"no asset {relative!r} under {ASSETS}")
        body: int = self.client.loadURDF(str(path), **kwargs)
        return body

    def load_urdf_text(self, text: str, **kwargs: Any) -> int:
        """Loads a URDF given as text (PyBullet reads only files, so it goes through this
        simulation's scratch folder)."""
        path = self._scratch / f"body{len(list(self._scratch.iterdir()))}.urdf"
        path.write_text(text)
        body: int = self.client.loadURDF(str(path), **kwargs)
        return body

    def step(self) -> None:
        """Advances the physics by one fixed step."""
        if self._client is None:
            raise RuntimeError("the simulation is closed")
        self._step()

    def close(self) -> None:
        """Disconnects the client; closing twice is a no-op."""
        if self._client is not None:
            self._client.disconnect()
            self._client = None
        self._cleanup()

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
