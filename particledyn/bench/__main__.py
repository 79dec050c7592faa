"""``python -m particledyn.bench KIND ...``: the same as ``particledyn bench KIND ...``."""

import sys

from . import main

sys.exit(main())
