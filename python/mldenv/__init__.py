"""mldenv: learning manipulation in dynamic, shared 3D workspaces.

The package's parts, in layer order (each imports only the ones before it; a test checks):

- :mod:`mldenv.geometry`: the Rust core's typed face (DBSCAN, link sampling, nearest
  points, frames, the paper's reward, the ray-cast camera), with :mod:`mldenv.records`
  and :mod:`mldenv.policies` (the policy network saved models name);
- :mod:`mldenv.sim`: the cell's bodies in PyBullet;
- :mod:`mldenv.sensing`: cameras, point clouds, labels, the segmenter's network;
- :mod:`mldenv.world`: the shared workspace that steps, its obstacle sources and task;
- :mod:`mldenv.envs`: the Gymnasium and PettingZoo environments;
- :mod:`mldenv.perception`: the segmenter's datasets and training;
- :mod:`mldenv.learning`: PPO for both arms, evaluation, the experiment;
- :mod:`mldenv.bench`, :mod:`mldenv.cli`: the benchmarks and the command line.

Importing the package registers ``mldenv/SharedWorkspace-v0`` and ``mldenv/Shift-v0`` (a
segregation shift: :mod:`mldenv.envs.shift`) with Gymnasium: ``make`` builds the one-arm
env, ``make_vec`` the batched kinematic vector env
(:mod:`mldenv.envs.vector`; ``vectorization_mode="sync"`` for Gymnasium's own over copies of
the one-arm env, as the physics mode and the camera sources need).
"""

import gymnasium

from mldenv import geometry
from mldenv._core import __version__
from mldenv.envs.parallel import SharedWorkspaceParallelEnv, parallel_env
from mldenv.envs.shared_workspace import SharedWorkspaceEnv
from mldenv.envs.shift import ShiftEnv, ShiftParallelEnv, shift_parallel_env
from mldenv.envs.vector import SharedWorkspaceVectorEnv

__all__ = [
    "SharedWorkspaceEnv",
    "SharedWorkspaceParallelEnv",
    "SharedWorkspaceVectorEnv",
    "ShiftEnv",
    "ShiftParallelEnv",
    "__version__",
    "geometry",
    "parallel_env",
    "shift_parallel_env",
]

gymnasium.register(
    id="mldenv/SharedWorkspace-v0",
    entry_point="mldenv.envs.shared_workspace:SharedWorkspaceEnv",
    vector_entry_point="mldenv.envs.vector:SharedWorkspaceVectorEnv",
    max_episode_steps=40,
)
gymnasium.register(id="mldenv/Shift-v0", entry_point="mldenv.envs.shift:ShiftEnv")
