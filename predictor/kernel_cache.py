"""Where compiled numba kernels are cached: a user cache directory, never beside the package.

`$ROGUESIM_CACHE_DIR`, else `$XDG_CACHE_HOME/roguesim`, else `~/.cache/roguesim`; numba's files
go to its `numba/` subdirectory. A `NUMBA_CACHE_DIR` the user set is left as it is. Files there
are keyed by the source file's path and time stamp, so an upgraded or moved install compiles
afresh instead of loading a stale kernel; deleting the directory is always safe.

Shared by every package's kernels (predictor's and envs'); it lives in predictor, the lowest layer, so
no importer reaches upward. Standard library only (numba is imported when a kernel needs it).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def cache_root() -> Path:
    """The roguesim user cache directory (not created)."""
    explicit = os.environ.get("ROGUESIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "roguesim"


def numba_cache_dir() -> str:
    """Point numba's on-disk cache at the user cache directory; the directory used.

    Called before a kernel with `cache=True` is compiled. If that directory cannot be created,
    a per-user directory under the system's temporary directory is used instead.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    import numba

    target = cache_root() / "numba"
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:
        target = Path(tempfile.gettempdir()) / f"roguesim-numba-{os.getuid() if hasattr(os, 'getuid') else 0}"
        target.mkdir(parents=True, exist_ok=True)
    numba.config.CACHE_DIR = str(target)
    return str(target)
