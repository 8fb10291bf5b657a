"""Where compiled numba kernels are cached: a private user directory, keyed on what they compile in.

`$ROGUESIM_CACHE_DIR`, else `$XDG_CACHE_HOME/roguesim`, else `~/.cache/roguesim`; numba's files go to
`numba/<digest>/` below it. The digest covers the source of every module of roguesim.envs and
roguesim.predictor (a kernel compiles in other modules' functions and constants, which numba's own
per-file time stamp does not see) and the versions of Python, NumPy, numba, llvmlite and highway-env,
so an edited or upgraded install never runs a stale kernel. A `NUMBA_CACHE_DIR` the user set is left
as it is. Deleting the directory is always safe.

Numba unpickles what it finds there, so the directory must be the user's own: it is created
owner-only, and one that another user owns or can write to is refused. Entries damaged on disk are
found before numba reads them, removed, and compiled again (one warning). With no usable directory
(read-only home, foreign directory) the kernels compile into a private temporary directory for the
run, with one warning.

Shared by every package's kernels (predictor's and envs'); it lives in predictor, the lowest layer, so
no importer reaches upward. Standard library only (numba is imported when a kernel needs it).
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import json
import os
import pickletools
import re
import shutil
import stat
import sys
import tempfile
import time
import warnings
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

# What a kernel's machine code depends on besides roguesim's own source.
_VERSIONED = ("numpy", "numba", "llvmlite", "highway-env")
_CHECKED = "checked.json"
_DIGEST_NAME = re.compile(r"[0-9a-f]{20}")  # entries already read back once: {file name: [size, mtime_ns]}


class KernelCacheWarning(UserWarning):
    """The kernel cache could not be used as configured (the run goes on, maybe slower)."""


def cache_root() -> Path:
    """The roguesim user cache directory (not created)."""
    explicit = os.environ.get("ROGUESIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "roguesim"


def source_digest(files: Iterable[Path], versions: Iterable[str]) -> str:
    """sha256 over the files' names and bytes and the version strings, in a stable order."""
    h = hashlib.sha256()
    for version in versions:
        h.update(version.encode() + b"\0")
    for path in sorted(files, key=lambda p: p.as_posix()):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def _version(dist: str) -> str:
    try:
        return f"{dist}=={metadata.version(dist)}"
    except metadata.PackageNotFoundError:
        return f"{dist}==none"


@functools.lru_cache(maxsize=1)
def kernel_digest() -> str:
    """The digest naming this install's kernel cache (source of envs and predictor, versions)."""
    # envs/ stands beside predictor/ both in the source tree and installed (roguesim/envs).
    here = Path(__file__).resolve().parent
    files = [*here.glob("*.py"), *(here.parent / "envs").glob("*.py")]
    versions = [f"python=={sys.version}", *(_version(d) for d in _VERSIONED)]
    return source_digest(files, versions)[:20]


def private_dir(path: Path) -> str | None:
    """Create `path` owner-only (parents as needed); None when it is fine to use, else why not.

    Fine: a real directory (not a link) owned by this user, writable by this user and by nobody else.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            path.mkdir(mode=0o700)
        except FileExistsError:
            pass
        st = os.lstat(path)
    except OSError as exc:
        return f"cannot create {path}: {exc.strerror or exc}"
    if not stat.S_ISDIR(st.st_mode):
        return f"{path} is not a directory"
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        return f"{path} belongs to another user"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"{path} is writable by other users"
    if not os.access(path, os.W_OK | os.X_OK):
        return f"{path} is not writable"
    return None


def _readable(path: Path) -> bool:
    """Whether a numba cache file is whole: an index is two pickles (version, data), a data file one.

    Checked by walking the pickle opcodes, without building any object: unpickling a data file would
    import the very module whose kernels are being set up.
    """
    try:
        with open(path, "rb") as fh:
            for _ in range(2 if path.suffix == ".nbi" else 1):
                for _op in pickletools.genops(fh):
                    pass
            return fh.read(1) == b""
    except (OSError, ValueError):
        return False


def drop_damaged(directory: Path) -> list[str]:
    """Remove entries of a numba cache directory that do not read back; the names removed.

    Each file is read once: files already read back are listed (size, mtime) in checked.json.
    A damaged data file takes its function's index with it, so numba compiles that function again.
    """
    ledger = directory / _CHECKED
    try:
        checked = json.loads(ledger.read_text(encoding="utf-8"))
        if not isinstance(checked, dict):
            checked = {}
    except (OSError, ValueError):
        checked = {}
    removed: list[str] = []
    seen: dict[str, list[int]] = {}
    for path in sorted(directory.rglob("*.nb[ic]")):
        key = path.relative_to(directory).as_posix()
        try:
            st = path.stat()
        except FileNotFoundError:  # an index already removed with its damaged data file
            continue
        mark = [st.st_size, st.st_mtime_ns]
        if checked.get(key) == mark or _readable(path):
            seen[key] = mark
            continue
        index = path if path.suffix == ".nbi" else path.with_name(path.name.rsplit(".", 2)[0] + ".nbi")
        for victim in {path, index}:
            victim.unlink(missing_ok=True)
            removed.append(victim.relative_to(directory).as_posix())
    seen = {k: v for k, v in seen.items() if k not in removed}
    if seen != checked:
        tmp = ledger.with_name(f"{_CHECKED}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(seen), encoding="utf-8")
            os.replace(tmp, ledger)
        except OSError:
            tmp.unlink(missing_ok=True)
    return removed


def _prune_unused(current: Path, days: float = 30.0) -> None:
    """Mark `current` used now; remove sibling kernel caches (other digests) unused for `days`."""
    os.utime(current)
    horizon = time.time() - days * 86400.0
    for other in current.parent.iterdir():
        if other != current and _DIGEST_NAME.fullmatch(other.name) and other.stat().st_mtime < horizon:
            shutil.rmtree(other, ignore_errors=True)


def _temporary_dir(reason: str) -> Path:
    """A private directory for this run only, removed at exit (after one warning naming `reason`)."""
    target = Path(tempfile.mkdtemp(prefix="roguesim-kernels-"))
    atexit.register(shutil.rmtree, target, ignore_errors=True)
    warnings.warn(
        f"kernel cache not used ({reason}): kernels compile for this run only; "
        "set ROGUESIM_CACHE_DIR to a directory of your own to keep them",
        KernelCacheWarning,
        stacklevel=3,
    )
    return target


@functools.lru_cache(maxsize=1)
def _chosen_dir() -> str:
    root = cache_root()
    problem = private_dir(root)
    target = root / "numba" / kernel_digest()
    if problem is None:
        if not target.is_dir():
            # The kernels of this install compile now, for a minute: say so at once, not after.
            sys.stderr.write(
                "roguesim: compiling the numba kernels (first run of this install only, about a "
                "minute; `roguesim warmup` does it ahead of time)\n"
            )
            sys.stderr.flush()
        target.mkdir(parents=True, exist_ok=True)
        _prune_unused(target)
        removed = drop_damaged(target)
        if removed:
            warnings.warn(
                f"kernel cache {target}: {len(removed)} damaged file(s) removed, compiling again",
                KernelCacheWarning,
                stacklevel=3,
            )
        return str(target)
    return str(_temporary_dir(problem))


def numba_cache_dir() -> str:
    """Point numba's on-disk cache at the private, digest-keyed kernel cache; the directory used.

    Called before a kernel with `cache=True` is compiled (cheap after the first call in a process).
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    import numba

    chosen = _chosen_dir()
    numba.config.CACHE_DIR = chosen  # type: ignore[attr-defined]  # set at run time by numba.config
    return chosen
