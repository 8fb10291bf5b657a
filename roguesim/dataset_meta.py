"""A dataset directory's episodes and their metadata files: found, parsed with bounded size and
nesting, and checked field by field (the data files are read by `roguesim.dataset`)."""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roguesim.dataset_schema import FORMAT_VERSION, FORMATS, METADATA_PREFIX, METADATA_SUFFIX, data_path
from roguesim.errors import RoguesimError

_STEM_RE = re.compile(r"^_episode_(\d{6,})$")
MAX_METADATA_BYTES = 16 << 20  # a metadata file is a few kB; refuse to parse anything near this
MAX_JSON_DEPTH = 32
MAX_EPISODE_INDEX = 10**7


@dataclass(frozen=True)
class EpisodeInfo:
    """One episode found in a dataset directory: its index, files and parsed metadata."""

    index: int
    metadata_file: Path
    data_file: Path
    metadata: dict[str, Any]

    @property
    def seed(self) -> int | None:
        """The episode's seed, as recorded."""
        return self.metadata.get("seed")

    @property
    def dt(self) -> float:
        """Seconds between frames."""
        return float(self.metadata["dt"])


def _json_depth(value: Any) -> int:
    """Nesting depth of parsed JSON, without recursion."""
    depth, stack = 0, [(value, 1)]
    while stack:
        item, d = stack.pop()
        if isinstance(item, dict):
            item = list(item.values())
        if isinstance(item, list):
            depth = max(depth, d)
            if d > MAX_JSON_DEPTH:
                return d
            stack.extend((v, d + 1) for v in item)
    return depth


def read_json_object(path: Path, what: str) -> dict[str, Any]:
    """A small JSON object file, parsed with bounded size and nesting; RoguesimError naming `path`."""
    try:
        size = path.stat().st_size
        if size > MAX_METADATA_BYTES:
            raise RoguesimError(f"{path}: {what} of {size} bytes; the limit is {MAX_METADATA_BYTES} bytes")
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise RoguesimError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise RoguesimError(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from None
    if not text.strip():
        raise RoguesimError(f"{path}: empty {what} file")
    try:
        value = json.loads(text)
    except RecursionError:
        raise RoguesimError(f"{path}: {what} nested deeper than {MAX_JSON_DEPTH} levels") from None
    except ValueError as exc:
        msg = getattr(exc, "msg", str(exc))
        raise RoguesimError(f"{path}: not valid JSON ({msg} at line {getattr(exc, 'lineno', '?')})") from None
    if not isinstance(value, dict):
        raise RoguesimError(f"{path}: {what} must be a JSON object")
    if _json_depth(value) > MAX_JSON_DEPTH:
        raise RoguesimError(f"{path}: {what} nested deeper than {MAX_JSON_DEPTH} levels")
    return value


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse and check one episode metadata file: every field the readers use, by type and range."""
    path = Path(path)
    meta = read_json_object(path, "metadata")
    _check_format_version(path, meta.get("format_version"))
    for key in ("episode", "dt", "data_file", "data_format", "rows", "data_bytes", "data_sha256"):
        if key not in meta:
            raise RoguesimError(f"{path}: key {key!r} missing")
    _check_episode_fields(path, meta)
    _check_data_fields(path, meta)
    for key in ("road", "config", "generator", "versions", "columns", "units"):
        if key in meta and not isinstance(meta[key], dict):
            raise RoguesimError(f"{path}: key {key!r} must be a JSON object, got {type(meta[key]).__name__}")
    return meta


def _check_format_version(path: Path, version: Any) -> None:
    if not _is_int(version):
        raise RoguesimError(f"{path}: key 'format_version' missing or not an integer")
    if version > FORMAT_VERSION:
        raise RoguesimError(
            f"{path}: format_version {version} is newer than this roguesim "
            f"understands ({FORMAT_VERSION}); upgrade roguesim"
        )
    if version < 1:
        raise RoguesimError(f"{path}: key 'format_version' = {version}: must be >= 1")


def _check_episode_fields(path: Path, meta: dict[str, Any]) -> None:
    """dt, data format and episode index (then the data fields, then the seed, in that order)."""
    dt = meta["dt"]
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not math.isfinite(dt) or not 0 < dt <= 60:
        raise RoguesimError(f"{path}: key 'dt' must be a positive number of seconds (at most 60), got {dt!r}")
    if meta["data_format"] not in FORMATS:
        raise RoguesimError(
            f"{path}: key 'data_format' is {meta['data_format']!r}, expected one of {', '.join(FORMATS)}"
        )
    if not _is_int(meta["episode"]) or not 0 <= meta["episode"] <= MAX_EPISODE_INDEX:
        raise RoguesimError(
            f"{path}: key 'episode' must be an integer in 0..{MAX_EPISODE_INDEX}, got {meta['episode']!r}"
        )


def _check_data_fields(path: Path, meta: dict[str, Any]) -> None:
    """The data file's name, rows, size and hash, and the seed."""
    if not isinstance(meta["data_file"], str) or len(meta["data_file"]) > 255:
        raise RoguesimError(f"{path}: key 'data_file' must be a file name, got {meta['data_file']!r}")
    for key in ("rows", "data_bytes"):
        if not _is_int(meta[key]) or not 0 <= meta[key] < 2**53:
            raise RoguesimError(f"{path}: key {key!r} must be an integer >= 0, got {meta[key]!r}")
    digest = meta["data_sha256"]
    if not (isinstance(digest, str) and re.fullmatch(r"[0-9a-f]{64}", digest)):
        raise RoguesimError(f"{path}: key 'data_sha256' must be 64 hex digits, got {digest!r}")
    seed = meta.get("seed")
    if seed is not None and (not _is_int(seed) or not 0 <= seed < 2**63):
        raise RoguesimError(f"{path}: key 'seed' must be an integer in [0, 2**63) or null, got {seed!r}")


def list_episodes(directory: str | os.PathLike[str]) -> list[EpisodeInfo]:
    """Every complete episode in `directory`, by index; RoguesimError when there is none."""
    directory = Path(directory)
    if not directory.is_dir():
        raise RoguesimError(f"{directory}: not a directory")
    episodes = []
    for meta_file in sorted(directory.glob(f"{METADATA_PREFIX}episode_*{METADATA_SUFFIX}")):
        match = _STEM_RE.match(meta_file.stem)
        if not match:
            continue
        meta = read_metadata(meta_file)
        index = int(match.group(1))
        if meta["episode"] != index:
            raise RoguesimError(
                f"{meta_file}: key 'episode' is {meta['episode']}, but the file name says {index}"
            )
        # Each episode owns exactly its own file: a name edited to point elsewhere (outside the
        # dataset, or at another episode's data, which would then be read twice) is refused.
        expected = data_path(directory, index, meta["data_format"])
        if meta["data_file"] != expected.name:
            raise RoguesimError(
                f"{meta_file}: key 'data_file' is {meta['data_file']!r}, but episode {index}'s data file "
                f"is {expected.name!r}"
            )
        data_file = expected
        try:
            found = data_file.is_file()
        except OSError:  # a name the file system refuses (too long): no such file either
            found = False
        if not found:
            raise RoguesimError(f"{meta_file}: data file {meta['data_file']!r} not found")
        episodes.append(EpisodeInfo(index=index, metadata_file=meta_file, data_file=data_file, metadata=meta))
    if not episodes:
        raise RoguesimError(f"{directory}: no dataset episodes ({METADATA_PREFIX}episode_*.json) found")
    return episodes
