"""``python -m mldenv``: the ``mldenv`` command line."""

import sys

from mldenv.cli import main

sys.exit(main())
