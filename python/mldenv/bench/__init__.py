"""Benchmarks of mldenv against the peers people would otherwise use, in one process:
``python -m mldenv.bench geometry | env | camera | perception | train | profile`` (one module per
suite; :mod:`~mldenv.bench.timing` holds what they share, :mod:`~mldenv.bench.clouds`
the synthetic cell clouds). Every suite times its contenders on the same data in the same
run and reports ratios; machines here are noisy, so compare ratios, not absolute times,
and every table comes with the host it ran on.

Layer 8: may import every layer below it.
"""
