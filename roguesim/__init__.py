"""roguesim: the application around `predictor` and `envs` (command line, datasets, rendering).

Sub-commands live in `roguesim.commands`; the library functions they call live in this package.
"""

from pathlib import Path as _Path

# In a source checkout envs/ and predictor/ stand beside roguesim/ and install as roguesim.envs and
# roguesim.predictor. When the checkout's roguesim/ is the one imported (scripts or `python -m
# roguesim` run from the repository root, whatever is installed), it finds them there too.
_checkout = _Path(__file__).resolve().parent.parent
if all(
    (_checkout / part).is_file() for part in ("pyproject.toml", "envs/__init__.py", "predictor/__init__.py")
):
    __path__.append(str(_checkout))

from roguesim.errors import RoguesimError  # noqa: E402  (after the path it may need)

__all__ = ["RoguesimError"]
__version__ = "0.1.0"
