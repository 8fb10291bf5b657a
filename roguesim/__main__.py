"""`python -m roguesim` runs the command line."""

import sys

from roguesim.cli import main

sys.exit(main())
