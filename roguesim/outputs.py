"""Output paths checked before any long work, and a lock so two runs never write one output at once."""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from roguesim.errors import RoguesimError


def _pid_in(fd: int) -> int:
    """The pid a lock file holds (0 when it holds none yet)."""
    try:
        return int(os.pread(fd, 32, 0).decode("ascii").strip() or "0")
    except (OSError, ValueError):
        return 0


def _same_inode(fd: int, path: Path) -> bool:
    try:
        return os.fstat(fd).st_ino == os.stat(path).st_ino
    except FileNotFoundError:
        return False


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def _inside(path: Path, directory: Path) -> bool:
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(directory))
        return True
    except ValueError:
        return False


def check_writable_directory(directory: Path, where: str) -> None:
    """`directory`, or the nearest ancestor that exists (the rest is created later), is writable."""
    probe = directory if str(directory) else Path(".")
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise RoguesimError(f"{where} = {directory}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise RoguesimError(f"{where} = {directory}: directory {probe} is not writable")


def check_output_file(
    path: str | os.PathLike[str], where: str, inputs: Sequence[str | os.PathLike[str]] = ()
) -> Path:
    """An output file path: not a directory, not one of `inputs` (nor inside an input directory),
    and in a writable place; RoguesimError naming `where` otherwise."""
    out = Path(path)
    if out.is_dir():
        raise RoguesimError(f"{where} = {out}: is a directory; give a file name")
    for item in inputs:
        src = Path(item)
        if _same(out, src) or _inside(out, src):
            raise RoguesimError(f"{where} = {out}: is an input of this command ({src}); choose another path")
    if out.exists() and not os.access(out, os.W_OK):
        raise RoguesimError(f"{where} = {out}: exists and is not writable")
    check_writable_directory(out.parent, where)
    return out


def check_output_directory(
    path: str | os.PathLike[str], where: str, inputs: Sequence[str | os.PathLike[str]] = ()
) -> Path:
    """An output directory: not a file, not one of `inputs`, writable (or creatable)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise RoguesimError(f"{where} = {out}: exists and is not a directory")
    for item in inputs:
        if _same(out, Path(item)) or _inside(Path(item), out):
            raise RoguesimError(f"{where} = {out}: holds an input of this command ({item}); choose another")
    check_writable_directory(out, where)
    return out


class OutputLock:
    """Held while a run writes `target` (a file, or a directory): a second run is refused at once.

    The lock is an advisory `flock` on a hidden file (`.NAME.lock` beside a file, `.roguesim.lock`
    inside a directory) that also holds the writer's pid for the message. The operating system
    drops the lock when its process ends, however it ends, so a killed run never leaves a lock
    behind that a later run must judge (a pid alone can be reused, or be 1 in every container).
    """

    def __init__(self, target: str | os.PathLike[str], directory: bool = False) -> None:
        self.target = Path(target)
        self.path = (
            self.target / ".roguesim.lock"
            if directory
            else self.target.with_name(f".{self.target.name}.lock")
        )
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or raise RoguesimError naming the run that holds it."""
        if self._fd is not None:
            raise RoguesimError(f"{self.target}: already being written by this process")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(10):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _pid_in(fd)
                os.close(fd)
                raise RoguesimError(self._held_message(holder)) from None
            except OSError as exc:
                os.close(fd)
                raise RoguesimError(
                    f"{self.target}: cannot lock {self.path} ({exc.strerror or exc}); "
                    "its file system may not support locks: choose an output on a local disk"
                ) from None
            # A holder that finished unlinks the file while still holding it; a lock taken on that
            # unlinked file guards nothing, so it is taken again on the file now at the path.
            if _same_inode(fd, self.path):
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode("ascii"))
                self._fd = fd
                return
            os.close(fd)
        raise RoguesimError(f"{self.target}: cannot take the output lock {self.path}")

    def _held_message(self, pid: int) -> str:
        if pid == os.getpid():
            return f"{self.target}: already being written by this process"
        who = f"another roguesim run (pid {pid})" if pid > 0 else "another roguesim run"
        return (
            f"{self.target}: {who} is writing it; wait for it to finish or choose another output "
            f"(the lock {self.path} is released when that run ends, even if it is killed)"
        )

    def release(self) -> None:
        """Drop the lock (idempotent)."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()  # while still held, so no other run locks a file about to vanish
            os.close(fd)

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
