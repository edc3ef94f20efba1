"""The shared workspace that every environment, the trainer and the evaluation step: its
options (:mod:`~mldenv.world.config`), the world that steps with its obstacle sources
(:mod:`~mldenv.world.workspace`, :mod:`~mldenv.world.obstacles`), what an arm perceives
of it (:mod:`~mldenv.world.observation`), the task with its reward
(:mod:`~mldenv.world.task`) and the controllers that do not learn
(:mod:`~mldenv.world.controllers`).

Layer 3: imports :mod:`mldenv.sensing`, :mod:`mldenv.sim` and :mod:`mldenv.geometry`.
"""
