"""What the cell's sensors make of it: the overhead depth camera and its two renderers
(:mod:`~mldenv.sensing.camera`, :mod:`~mldenv.sensing.tinyrenderer`,
:mod:`~mldenv.sensing.raycam`, chosen by :func:`~mldenv.sensing.backends.make_camera`),
labelled point clouds (:mod:`~mldenv.sensing.pointcloud`) in the paper's five classes
(:mod:`~mldenv.sensing.labels`), and the segmenter that labels clouds without the mask:
the PointNet network (:mod:`~mldenv.sensing.pointnet`) and its saved model and per-frame
inference (:mod:`~mldenv.sensing.segmenter`).

Layer 2: imports :mod:`mldenv.sim` and :mod:`mldenv.geometry` below it. Training the
segmenter and making its datasets live above, in :mod:`mldenv.perception`.
"""
