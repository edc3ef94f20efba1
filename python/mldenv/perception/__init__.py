"""Data and training of the point-cloud segmenter: the dataset format
(:mod:`~mldenv.perception.dataset`) and its generation from the cell
(:mod:`~mldenv.perception.generation`), the segmentation metrics
(:mod:`~mldenv.perception.metrics`), training (:mod:`~mldenv.perception.training`) and
held-out evaluation (:mod:`~mldenv.perception.evaluation`). The network and the trained
model's per-frame use live below, in :mod:`mldenv.sensing`.

Layer 5: imports the world (to build the cell it renders), sensing and the layers below.
"""
