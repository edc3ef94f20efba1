"""``python -m mldenv.bench``: the benchmark suites' command line."""

import sys

from mldenv.bench.run import main

sys.exit(main())
