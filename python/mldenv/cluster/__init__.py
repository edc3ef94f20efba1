"""Past one machine, on Ray: the experiment's runs as Ray tasks
(:class:`~mldenv.cluster.runtime.RayExecutor`, ``mldenv reproduce --ray``), a sweep of
training runs as Tune trials (:func:`~mldenv.cluster.sweep.sweep`, ``mldenv train
--sweep``), and the two-arm env for RLlib's multi-agent API (:mod:`mldenv.cluster.rllib`).

An optional part: ``pip install "mldenv[ray]"`` brings Ray Core, Tune and RLlib; without
them, using this package raises an ``ImportError`` that says so (``import mldenv`` never
imports it). Ray's modules are imported only when a function here needs them.

Layer 7: imports :mod:`mldenv.learning` (the trainer, the experiment's runs), the envs and
the layers below.
"""

from mldenv.cluster.runtime import RayExecutor, import_ray, ray_session
from mldenv.cluster.sweep import sweep

__all__ = ["RayExecutor", "import_ray", "ray_session", "sweep"]
