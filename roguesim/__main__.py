"""`python -m roguesim` runs the command line."""

import sys

from roguesim.cli import main

if __name__ == "__main__":  # spawn-started worker processes re-import this module
    sys.exit(main())
