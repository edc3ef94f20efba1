"""The environments: one arm of the shared cell as a Gymnasium env
(:mod:`~mldenv.envs.shared_workspace`, registered as ``mldenv/SharedWorkspace-v0``) and
both arms at once as a PettingZoo ``ParallelEnv`` (:mod:`~mldenv.envs.parallel`), and N
copies of the one-arm env in one batch as a Gymnasium ``VectorEnv``
(:mod:`~mldenv.envs.vector`, the kinematic mode); a segregation shift, one arm
(``mldenv/Shift-v0``) or both (:mod:`~mldenv.envs.shift`).

Layer 4: thin shells over :mod:`mldenv.world`; they import it and the layers below.
"""
