"""roguesim: the application around `predictor` and `envs` (command line, datasets, rendering).

Sub-commands live in `roguesim.commands`; the library functions they call live in this package.
"""

from roguesim.errors import RoguesimError

__all__ = ["RoguesimError"]
__version__ = "0.1.0"
