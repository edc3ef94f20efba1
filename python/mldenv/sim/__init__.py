"""The physical cell's bodies in PyBullet: the simulation that owns the client
(:mod:`~mldenv.sim.simulation`, the only importer of ``pybullet``), the UR10 arm
(:mod:`~mldenv.sim.robot`), the cell's layout with its table, stands, boxes and both arms
(:mod:`~mldenv.sim.cell`), and the people who walk in and out (:mod:`~mldenv.sim.people`).

Layer 1: imports only :mod:`mldenv.geometry` below it. Nothing here knows of cameras,
observations, rewards or learning.
"""
