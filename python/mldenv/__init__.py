"""mldenv: learning manipulation in dynamic, shared 3D workspaces.

The geometry of the MLDEnv obstacle pipeline (DBSCAN, link sampling, nearest points,
frames, the paper's reward) runs in a Rust core; :mod:`mldenv.geometry` is its typed face.
Importing the package registers ``mldenv/SharedWorkspace-v0`` with Gymnasium.
"""

import gymnasium

from mldenv import geometry
from mldenv._core import __version__
from mldenv.parallel import parallel_env

__all__ = ["__version__", "geometry", "parallel_env"]

gymnasium.register(
    id="mldenv/SharedWorkspace-v0",
    entry_point="mldenv.env:SharedWorkspaceEnv",
    max_episode_steps=40,
)
