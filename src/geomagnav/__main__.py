"""``python -m geomagnav``: the command line."""

import sys

from geomagnav.cli import main

sys.exit(main())
