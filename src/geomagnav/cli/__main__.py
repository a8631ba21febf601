"""``python -m geomagnav.cli``: the command line, as ``python -m geomagnav``."""

import sys

from geomagnav.cli import main

sys.exit(main())
