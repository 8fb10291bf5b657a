"""Writing dataset episodes: deterministic encoding, chunked streaming, and the two renames
(data file, then the metadata file that marks the episode complete) through
`roguesim.predictor.atomic_files`."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from roguesim.dataset_schema import (
    COLUMN_NAMES,
    COORDINATE_FRAME,
    FORMAT_NAME,
    FORMAT_VERSION,
    SCHEMA,
    _check_format,
    column_docs,
    data_path,
    metadata_path,
    units,
)
from roguesim.errors import RoguesimError
from roguesim.predictor.atomic_files import atomic_path, atomic_write_bytes, temporary_path

# Parquet writer settings are fixed so the bytes depend on the data only (no timestamps, no
# writer-chosen defaults that could change between calls).
PARQUET_OPTIONS: dict[str, Any] = {
    "compression": "zstd",
    "compression_level": 3,
    # Dictionary encoding for the few-valued columns only: on the float columns it only costs time
    # (each page falls back to plain encoding) - with it on every column, writing took 2.8x longer
    # and files were 20 % larger.
    "use_dictionary": [
        "episode",
        "lane",
        "length",
        "width",
        "vehicle_class",
        "is_rogue",
        "behaviour",
        "crashed",
    ],
    "write_statistics": True,
    "version": "2.6",
    "data_page_version": "1.0",
}
ROW_GROUP_SIZE = 1 << 20


def encode_table(table: pa.Table, fmt: str) -> bytes:
    """The bytes of `table` in format `fmt`; deterministic: equal tables give equal bytes."""
    _check_format(fmt)
    if not table.schema.equals(SCHEMA):
        table = table.select(list(COLUMN_NAMES)).cast(SCHEMA)
    sink = io.BytesIO()
    if fmt == "parquet":
        # The schema metadata is dropped so only the column layout (no pandas index, no
        # environment-dependent key-value pairs) reaches the file.
        pq.write_table(
            table.replace_schema_metadata(None), sink, row_group_size=ROW_GROUP_SIZE, **PARQUET_OPTIONS
        )
    else:
        pacsv.write_csv(table, sink, write_options=pacsv.WriteOptions(include_header=True))
    return sink.getvalue()


def encode_metadata(metadata: Mapping[str, Any]) -> bytes:
    """Metadata as deterministic JSON bytes (sorted keys, no NaN)."""
    try:
        text = json.dumps(metadata, sort_keys=True, indent=2, allow_nan=False, ensure_ascii=True)
    except (TypeError, ValueError) as exc:
        raise RoguesimError(f"episode metadata is not plain JSON: {exc}") from None
    return (text + "\n").encode("ascii")


@dataclass(frozen=True)
class EncodedEpisode:
    """One episode ready to be written: its index, format and the bytes of both files."""

    index: int
    fmt: str
    data: bytes
    metadata: bytes
    rows: int

    @property
    def data_bytes(self) -> int:
        """Size of the data file."""
        return len(self.data)


def episode_metadata(
    index: int, metadata: Mapping[str, Any], fmt: str, rows: int, data_bytes: int, sha256: str
) -> bytes:
    """An episode's metadata file: `metadata` plus the format, the data file's name, rows, size and hash."""
    meta = dict(metadata)
    meta.update(
        {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "episode": int(index),
            "rows": int(rows),
            "data_file": data_path(".", index, fmt).name,
            "data_format": fmt,
            "data_bytes": int(data_bytes),
            "data_sha256": sha256,
        }
    )
    meta.setdefault("columns", column_docs())
    meta.setdefault("units", units())
    meta.setdefault("coordinate_frame", COORDINATE_FRAME)
    return encode_metadata(meta)


def encode_episode(index: int, table: pa.Table, metadata: Mapping[str, Any], fmt: str) -> EncodedEpisode:
    """Encode an episode's table and metadata; the metadata gains the data file's name, size and hash."""
    data = encode_table(table, fmt)
    meta = episode_metadata(index, metadata, fmt, table.num_rows, len(data), hashlib.sha256(data).hexdigest())
    return EncodedEpisode(index=int(index), fmt=fmt, data=data, metadata=meta, rows=int(table.num_rows))


@dataclass(frozen=True)
class StreamedEpisode:
    """One episode whose data file was written in chunks to a hidden temporary, ready to commit."""

    index: int
    fmt: str
    data_tmp: Path
    metadata: bytes
    rows: int
    data_bytes: int


class ChunkedEpisodeWriter:
    """Writes an episode's data file chunk by chunk (Parquet row groups, or CSV rows) to a hidden
    temporary beside `path`; the bytes equal `encode_table` of the whole table when it fits one
    chunk, and depend on the data and the chunking only."""

    def __init__(self, path: str | os.PathLike[str], fmt: str) -> None:
        _check_format(fmt)
        self.path, self.fmt = Path(path), fmt
        self.tmp = temporary_path(self.path)
        self.rows = 0
        self._writer: Any = None
        self._closed = False

    def write(self, table: pa.Table) -> None:
        """Append rows (in the dataset schema and order)."""
        if not table.schema.equals(SCHEMA):
            table = table.select(list(COLUMN_NAMES)).cast(SCHEMA)
        table = table.replace_schema_metadata(None)
        if self._writer is None:
            if self.fmt == "parquet":
                self._writer = pq.ParquetWriter(self.tmp, table.schema, **PARQUET_OPTIONS)
            else:
                options = pacsv.WriteOptions(include_header=True)
                self._writer = pacsv.CSVWriter(str(self.tmp), table.schema, write_options=options)
        if self.fmt == "parquet":
            self._writer.write_table(table, row_group_size=ROW_GROUP_SIZE)
        else:
            self._writer.write_table(table)
        self.rows += table.num_rows

    def finish(self, index: int, metadata: Mapping[str, Any]) -> StreamedEpisode:
        """The written episode with its metadata (size and SHA-256 of the finished temporary)."""
        if self._writer is None:
            raise RoguesimError(f"{self.path}: no rows written")
        digest = hashlib.sha256()
        with open(self.tmp, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                digest.update(block)
        size = self.tmp.stat().st_size
        meta = episode_metadata(index, metadata, self.fmt, self.rows, size, digest.hexdigest())
        return StreamedEpisode(int(index), self.fmt, self.tmp, meta, self.rows, size)

    def __enter__(self) -> ChunkedEpisodeWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if self._writer is not None and not self._closed:
            self._closed = True
            self._writer.close()
        if exc_type is not None:
            self.tmp.unlink(missing_ok=True)


def commit_streamed_episode(directory: str | os.PathLike[str], episode: StreamedEpisode) -> None:
    """Rename a streamed episode's data into place, then write its metadata (as `write_encoded_episode`)."""
    data_file = data_path(directory, episode.index, episode.fmt)
    with _interrupts_deferred():
        with atomic_path(data_file) as tmp:
            os.replace(episode.data_tmp, tmp)
        _commit_metadata(directory, episode.index, episode.metadata, data_file)


@contextlib.contextmanager
def _interrupts_deferred() -> Iterator[None]:
    """Ctrl-C (SIGINT) waits until the block is done (main thread); elsewhere a no-op.

    The handler is swapped for one that only notes the signal, then restored and the signal raised
    again after the block. Blocking SIGINT at the OS level alone is not enough: a SIGINT that came
    just before the block has already been caught by the C-level handler, and Python would raise its
    KeyboardInterrupt at some bytecode inside the block (between the data and the metadata)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if caught:
            signal.raise_signal(signal.SIGINT)  # delivered now, to the handler the caller had


def write_encoded_episode(directory: str | os.PathLike[str], episode: EncodedEpisode) -> None:
    """Write an encoded episode: data file first, then the metadata file that marks it complete.

    Ctrl-C is held off while the pair is written, so an interrupted run leaves an episode whole or
    absent; should the metadata write fail, the data file is taken back only if the metadata did
    not reach its place.
    """
    data_file = data_path(directory, episode.index, episode.fmt)
    with _interrupts_deferred():
        atomic_write_bytes(data_file, episode.data)
        _commit_metadata(directory, episode.index, episode.metadata, data_file)


def _commit_metadata(directory: str | os.PathLike[str], index: int, metadata: bytes, data_file: Path) -> None:
    """Write the metadata that marks an episode complete; on failure take the data file back only
    if the metadata did not reach its place."""
    meta_file = metadata_path(directory, index)
    try:
        atomic_write_bytes(meta_file, metadata)
    except BaseException:
        try:
            in_place = meta_file.read_bytes() == metadata
        except OSError:
            in_place = False
        if not in_place:
            data_file.unlink(missing_ok=True)
        raise


def write_episode(
    directory: str | os.PathLike[str],
    index: int,
    table: pa.Table,
    metadata: Mapping[str, Any],
    fmt: str = "parquet",
) -> EncodedEpisode:
    """Write one episode (data + metadata) atomically into `directory`; returns what was written."""
    episode = encode_episode(index, table, metadata, fmt)
    write_encoded_episode(directory, episode)
    return episode


def episode_is_complete(directory: str | os.PathLike[str], index: int, fmt: str) -> bool:
    """True when episode `index` has its metadata and a data file of the recorded size."""
    meta_file = metadata_path(directory, index)
    if not meta_file.is_file():
        return False
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(meta, dict) or meta.get("data_format") != fmt:
        return False
    data_file = data_path(directory, index, fmt)
    if meta.get("data_file") != data_file.name:  # edited to point elsewhere: not this episode's data
        return False
    try:
        return data_file.stat().st_size == meta.get("data_bytes")
    except OSError:
        return False
