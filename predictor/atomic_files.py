"""Atomic file writes: one temporary-name scheme, one rename into place, one cleanup of stale temporaries.

Every writer of the project (datasets, videos, stills, plots, weights) writes to a hidden
temporary file beside its target and renames it into place only when it is complete, so a reader
never sees half a file and an interrupted writer leaves nothing under the target's name. The
temporary's name carries the writer's process id: `.NAME.partial-PID-TOKEN.SUFFIX` (the target's
suffix kept last, for tools that choose a format from it). `remove_stale_temporaries` deletes the
ones whose process is gone (a killed run) and leaves those of live writers alone.

The project's one home of file writing, used by predictor (weights), envs and the app (datasets,
videos, exports): it lives in predictor, the lowest layer, so no importer reaches upward. Standard
library only; it imports nothing of the project.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from collections.abc import Iterator
from pathlib import Path

MARK = ".partial-"
_TEMPORARY_RE = re.compile(r"^\..+\.partial-(\d+)-[0-9a-f]{8}(\.[^.]*)?$")


def temporary_path(path: str | os.PathLike[str]) -> Path:
    """A fresh hidden temporary name beside `path`: .NAME.partial-PID-TOKEN.SUFFIX."""
    target = Path(path)
    return target.with_name(f".{target.name}{MARK}{os.getpid()}-{secrets.token_hex(4)}{target.suffix}")


def is_temporary(name: str) -> bool:
    """True for a file name made by `temporary_path`."""
    return _TEMPORARY_RE.match(name) is not None


def _fsync_directory(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write `path` through; on success it is renamed into place.

    On any exception (KeyboardInterrupt included) the temporary is deleted and `path` is left as
    it was. The writer may create the file itself (ffmpeg, an image library) or open it.
    """
    target = Path(path)
    tmp = temporary_path(target)
    try:
        yield tmp
        if fsync and tmp.is_file():
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    if fsync:
        _fsync_directory(target.parent if str(target.parent) else Path("."))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write `data` to `path` through a temporary file, fsync and rename: all or nothing."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
    return Path(path)


def process_alive(pid: int) -> bool:
    """Whether process `pid` is running (a zombie, killed but not yet reaped, is not)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # exists (another user's process), or cannot tell: keep its file
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            state = fh.read().rsplit(b")", 1)[-1].split()[0]
        return state not in (b"Z", b"X")
    except (OSError, IndexError):
        return True  # no /proc (not Linux): the signal test above decides


def remove_stale_temporaries(directory: str | os.PathLike[str]) -> int:
    """Delete temporaries in `directory` left by writers that are no longer running; returns how many."""
    removed = 0
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return 0
    for entry in entries:
        match = _TEMPORARY_RE.match(entry.name)
        if match is None or process_alive(int(match.group(1))):
            continue
        with contextlib.suppress(FileNotFoundError, IsADirectoryError, PermissionError):
            os.unlink(entry.path)
            removed += 1
    return removed
