"""Output paths checked before any long work, and a lock so two runs never write one output at once."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from roguesim.errors import RoguesimError
from roguesim.predictor.atomic_files import process_alive, temporary_path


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

    The lock is a hidden file holding the writer's pid (`.NAME.lock` beside a file, `.roguesim.lock`
    inside a directory), created exclusively; one left by a killed run (its pid gone) is taken over.
    """

    def __init__(self, target: str | os.PathLike[str], directory: bool = False) -> None:
        self.target = Path(target)
        self.path = (
            self.target / ".roguesim.lock"
            if directory
            else self.target.with_name(f".{self.target.name}.lock")
        )
        self._held = False

    def acquire(self) -> None:
        """Take the lock, or raise RoguesimError naming the run that holds it."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # The pid is written first and the lock linked into place whole, so another run never
        # reads a lock file that exists but is still empty.
        tmp = temporary_path(self.path)
        tmp.write_text(f"{os.getpid()}\n", encoding="ascii")
        try:
            for _ in range(3):
                try:
                    os.link(tmp, self.path)
                except FileExistsError:
                    try:
                        pid = int(self.path.read_text(encoding="ascii").strip() or "0")
                    except (OSError, ValueError):
                        pid = 0
                    if pid == os.getpid():
                        raise RoguesimError(f"{self.target}: already being written by this process") from None
                    if pid > 0 and process_alive(pid):
                        raise RoguesimError(
                            f"{self.target}: another roguesim run (pid {pid}) is writing it; wait for it "
                            f"to finish or choose another output"
                        ) from None
                    with contextlib.suppress(FileNotFoundError):
                        self.path.unlink()  # left by a run that was killed
                    continue
                self._held = True
                return
        finally:
            tmp.unlink(missing_ok=True)
        raise RoguesimError(f"{self.target}: cannot take the output lock {self.path}")

    def release(self) -> None:
        """Drop the lock (idempotent)."""
        if self._held:
            self._held = False
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()
