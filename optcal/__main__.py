"""``python -m optcal``."""

import sys

from optcal.app.cli import main

sys.exit(main())
