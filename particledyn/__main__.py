"""``python -m particledyn``: the same command line as the ``particledyn`` console script."""

import sys

from .cli import main

sys.exit(main())
