"""Learning the arms: the training options (:mod:`~mldenv.learning.config`), the
lock-step world both learners share (:mod:`~mldenv.learning.lockstep`), the trainer with
its checkpoints (:mod:`~mldenv.learning.trainer`), trained arms and the shipped pair
(:mod:`~mldenv.learning.arms`), episode logs (:mod:`~mldenv.learning.episodes`), the
held-out evaluation (:mod:`~mldenv.learning.evaluation`), learning curves
(:mod:`~mldenv.learning.curves`), the paper's experiment
(:mod:`~mldenv.learning.experiment`), the demo GIF (:mod:`~mldenv.learning.demo`) and a
shift's Rerun recording (:mod:`~mldenv.learning.record`).
The policy network itself is :mod:`mldenv.policies` (saved models name it there).

Layer 6: imports the envs, the world and the layers below, and :mod:`mldenv.policies`.
"""
