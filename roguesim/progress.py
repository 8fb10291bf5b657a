"""Progress bars on stderr: shown on a terminal, off with --no-progress or when stderr is not one."""

from __future__ import annotations

import sys
from typing import Any


def wanted(no_progress: bool = False) -> bool:
    """Whether a command shows progress bars: not asked off, and stderr is a terminal."""
    if no_progress:
        return False
    try:
        return bool(sys.stderr is not None and sys.stderr.isatty())
    except (ValueError, OSError):  # a closed stderr
        return False


def bar(**kwargs: Any) -> Any:
    """A tqdm bar on stderr (tqdm's keyword arguments)."""
    from tqdm import tqdm

    kwargs.setdefault("dynamic_ncols", True)
    kwargs.setdefault("file", sys.stderr)
    return tqdm(**kwargs)
