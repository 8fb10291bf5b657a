"""Generated rogue-traffic datasets: the validating reader, `read_dataset` and `load_tracks`.

The schema lives in `roguesim.dataset_schema`, the writers in `roguesim.dataset_write` and the
metadata reader in `roguesim.dataset_meta`; their public names are re-exported here, so
`roguesim.dataset` is the one import a user needs.

A dataset is a directory holding, per episode `i`, a data file `episode_{i:06d}.parquet` (or
`.csv`) with one row per vehicle per simulation frame, and a metadata file `_episode_{i:06d}.json`
(seed, full env config, package versions, dt, units, column descriptions, and the rows, size and
SHA-256 of the data file). Side files start with `_` (and temporaries and locks with `.`), the
prefixes Parquet readers treat as hidden, so `pd.read_parquet(DIR)` and
`pyarrow.dataset.dataset(DIR)` read the data files only. The metadata file is renamed into place
last, so its presence marks a complete episode. Every file is written through
`roguesim.predictor.atomic_files` (a hidden temporary, then a rename), so a reader never sees a
half-written file.
"""

from __future__ import annotations

import csv
import hashlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from roguesim.dataset_meta import (  # noqa: F401  (re-exported)
    MAX_EPISODE_INDEX,
    MAX_JSON_DEPTH,
    MAX_METADATA_BYTES,
    EpisodeInfo,
    list_episodes,
    read_json_object,
    read_metadata,
)
from roguesim.dataset_schema import (  # noqa: F401  (re-exported: the dataset's public names)
    _BOOL_COLUMNS,
    _FLOAT_COLUMNS,
    _INT_COLUMNS,
    COLUMN_NAMES,
    COLUMNS,
    COORDINATE_FRAME,
    FORMAT_NAME,
    FORMAT_VERSION,
    FORMATS,
    METADATA_PREFIX,
    METADATA_SUFFIX,
    RIGHT_HANDED_NEGATED,
    SCHEMA,
    Column,
    column_docs,
    data_path,
    describe_columns,
    episode_stem,
    metadata_path,
    table_from_columns,
    to_right_handed,
    units,
)
from roguesim.dataset_write import (  # noqa: F401  (re-exported)
    PARQUET_OPTIONS,
    ROW_GROUP_SIZE,
    ChunkedEpisodeWriter,
    EncodedEpisode,
    StreamedEpisode,
    commit_streamed_episode,
    encode_episode,
    encode_metadata,
    encode_table,
    episode_is_complete,
    episode_metadata,
    write_encoded_episode,
    write_episode,
)
from roguesim.errors import RoguesimError
from roguesim.predictor.atomic_files import atomic_write_bytes, remove_stale_temporaries  # noqa: F401

if TYPE_CHECKING:
    from roguesim.predictor import Track


def _first_bad_row(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _read_parquet(path: Path) -> pa.Table:
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise RoguesimError(f"{path}: not a readable Parquet file ({_short(exc)})") from None
    missing = [name for name in COLUMN_NAMES if name not in table.column_names]
    if missing:
        raise RoguesimError(f"{path}: missing column {missing[0]!r}")
    arrays = []
    for col in COLUMNS:
        arr = table.column(col.name)
        if arr.null_count:
            row = _first_bad_row(np.asarray(arr.is_null()))
            raise RoguesimError(f"{path}: column {col.name!r} row {row + 1}: missing value")
        if not arr.type.equals(col.type):
            arr = _cast_column(path, col, arr)
        arrays.append(arr)
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


def _cast_column(path: Path, col: Column, arr: pa.ChunkedArray) -> pa.ChunkedArray:
    kind_ok = (
        (
            pa.types.is_string(col.type)
            and (
                pa.types.is_string(arr.type)
                or pa.types.is_large_string(arr.type)
                or pa.types.is_dictionary(arr.type)
            )
        )
        or (
            pa.types.is_floating(col.type)
            and (pa.types.is_floating(arr.type) or pa.types.is_integer(arr.type))
        )
        or (pa.types.is_integer(col.type) and pa.types.is_integer(arr.type))
        or (pa.types.is_boolean(col.type) and pa.types.is_boolean(arr.type))
    )
    if not kind_ok:
        values = arr.to_pylist()
        example = values[0] if values else None
        raise RoguesimError(
            f"{path}: column {col.name!r} has type {arr.type}, expected {col.type} (first value {example!r})"
        )
    try:
        return arr.cast(col.type)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
        raise RoguesimError(
            f"{path}: column {col.name!r}: values do not fit {col.type} ({_short(exc)})"
        ) from None


def _short(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200]


def _read_csv(path: Path) -> pa.Table:
    try:
        with open(path, "rb") as fh:
            head = fh.readline()
    except OSError as exc:
        raise RoguesimError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not head.strip():
        raise RoguesimError(f"{path}: empty file")
    try:
        first = head.decode("utf-8-sig", "replace").splitlines()[0]  # a BOM is not part of a name
        header = [h.strip() for h in next(csv.reader([first]), [])]
    except (csv.Error, IndexError):
        raise RoguesimError(f"{path}: malformed CSV header") from None
    missing = [name for name in COLUMN_NAMES if name not in header]
    if missing:
        raise RoguesimError(f"{path}: missing column {missing[0]!r}")
    # Only empty fields count as missing, so a literal "nan" reaches the NaN check below and is
    # reported as NaN rather than as a missing value.
    convert = pacsv.ConvertOptions(
        column_types={c.name: c.type for c in COLUMNS},
        include_columns=list(COLUMN_NAMES),
        null_values=[""],
        strings_can_be_null=True,
        true_values=["true", "True", "1"],
        false_values=["false", "False", "0"],
    )
    try:
        table = pacsv.read_csv(path, convert_options=convert)
    except pa.ArrowException:
        raise _diagnose_csv(path) from None
    for col in COLUMNS:
        arr = table.column(col.name)
        if arr.null_count:
            row = _first_bad_row(np.asarray(arr.is_null()))
            raise RoguesimError(f"{path}: column {col.name!r} line {row + 2}: missing value")
    return table.select(list(COLUMN_NAMES)).cast(SCHEMA)


def _diagnose_csv(path: Path) -> RoguesimError:
    """Re-read a CSV that failed typed parsing as text; the error names the first bad value."""
    convert = pacsv.ConvertOptions(
        column_types={c.name: pa.string() for c in COLUMNS},
        include_columns=list(COLUMN_NAMES),
        null_values=[""],
        strings_can_be_null=True,
    )
    try:
        table = pacsv.read_csv(path, convert_options=convert)
    except pa.ArrowException as exc:
        return RoguesimError(f"{path}: malformed CSV ({_short(exc)})")
    for col in COLUMNS:
        if pa.types.is_string(col.type):
            continue
        for row, value in enumerate(table.column(col.name).to_pylist()):
            if value is not None and not _parses_as(value, col.type):
                return RoguesimError(
                    f"{path}: column {col.name!r} line {row + 2}: value {value!r} is not {_kind(col.type)}"
                )
    return RoguesimError(f"{path}: malformed CSV (values do not fit the dataset column types)")


def _kind(typ: pa.DataType) -> str:
    if pa.types.is_integer(typ):
        return f"an integer in the range of {typ}"
    if pa.types.is_boolean(typ):
        return "a boolean (true/false)"
    return "a number"


def _parses_as(text: str, typ: pa.DataType) -> bool:
    if pa.types.is_boolean(typ):
        return text in ("true", "True", "1", "false", "False", "0")
    try:
        if pa.types.is_integer(typ):
            value = int(text)
            info = np.iinfo(typ.to_pandas_dtype())
            return info.min <= value <= info.max
        float(text)
        return True
    except ValueError:
        return False


def validate_table(table: pa.Table, source: str, dt: float | None = None, episode: int | None = None) -> None:
    """Check values and row order of an episode table; RoguesimError naming source, column, row."""
    if table.num_rows == 0:
        raise RoguesimError(f"{source}: no rows")
    for name in _FLOAT_COLUMNS:
        values = table.column(name).to_numpy()
        bad = ~np.isfinite(values)
        if bad.any():
            row = _first_bad_row(bad)
            raise RoguesimError(
                f"{source}: column {name!r} row {row + 1}: value {float(values[row])!r} is not finite"
            )
    frame = table.column("frame").to_numpy()
    vid = table.column("vehicle_id").to_numpy()
    if (frame < 0).any():
        row = _first_bad_row(frame < 0)
        raise RoguesimError(f"{source}: column 'frame' row {row + 1}: negative frame {int(frame[row])}")
    dframe = np.diff(frame)
    if (dframe < 0).any():
        row = _first_bad_row(dframe < 0) + 1
        raise RoguesimError(
            f"{source}: column 'frame' row {row + 1}: frames not sorted "
            f"(frame {int(frame[row])} after {int(frame[row - 1])})"
        )
    if (dframe > 1).any():
        row = _first_bad_row(dframe > 1) + 1
        raise RoguesimError(
            f"{source}: column 'frame' row {row + 1}: frames missing between "
            f"{int(frame[row - 1])} and {int(frame[row])}"
        )
    same = dframe == 0
    dvid = np.diff(vid)
    dup = same & (dvid == 0)
    if dup.any():
        row = _first_bad_row(dup) + 1
        raise RoguesimError(
            f"{source}: row {row + 1}: duplicate row for frame {int(frame[row])} vehicle_id {int(vid[row])}"
        )
    unsorted = same & (dvid < 0)
    if unsorted.any():
        row = _first_bad_row(unsorted) + 1
        raise RoguesimError(
            f"{source}: column 'vehicle_id' row {row + 1}: vehicle ids not sorted within "
            f"frame {int(frame[row])}"
        )
    if episode is not None:
        ep = table.column("episode").to_numpy()
        if (ep != episode).any():
            row = _first_bad_row(ep != episode)
            raise RoguesimError(
                f"{source}: column 'episode' row {row + 1}: value {int(ep[row])}, "
                f"metadata says episode {episode}"
            )
    if dt is not None:
        time = table.column("time").to_numpy()
        off = np.abs(time - frame * dt) > 1e-6 * max(1.0, dt)
        if off.any():
            row = _first_bad_row(off)
            raise RoguesimError(
                f"{source}: column 'time' row {row + 1}: value {float(time[row])!r} does not match "
                f"frame {int(frame[row])} x dt {dt}"
            )


def read_episode_file(
    path: str | os.PathLike[str], dt: float | None = None, episode: int | None = None
) -> pa.Table:
    """Read and validate one episode data file (.parquet or .csv) into an Arrow table."""
    path = Path(path)
    if not path.is_file():
        raise RoguesimError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise RoguesimError(f"{path}: empty file")
    suffix = path.suffix.lower().lstrip(".")
    if suffix == "parquet":
        table = _read_parquet(path)
    elif suffix == "csv":
        table = _read_csv(path)
    else:
        raise RoguesimError(f"{path}: unknown data file type {path.suffix!r}; expected .parquet or .csv")
    validate_table(table, str(path), dt=dt, episode=episode)
    return table


def verify_data_file(info: EpisodeInfo) -> None:
    """The data file has the size and SHA-256 its metadata records (an edited or cut file is refused)."""
    meta, path = info.metadata, info.data_file
    size = path.stat().st_size
    if size != meta["data_bytes"]:
        raise RoguesimError(
            f"{path}: {size} bytes, but {info.metadata_file.name} records {meta['data_bytes']}; "
            f"the file was changed after it was written"
        )
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    if digest.hexdigest() != meta["data_sha256"]:
        raise RoguesimError(
            f"{path}: SHA-256 differs from the one {info.metadata_file.name} records; "
            f"the file was changed after it was written"
        )


def read_episode(info: EpisodeInfo) -> pa.Table:
    """Read and validate one listed episode's data against its metadata (size, SHA-256, rows, dt)."""
    verify_data_file(info)
    table = read_episode_file(info.data_file, dt=info.dt, episode=info.index)
    if table.num_rows != info.metadata["rows"]:
        raise RoguesimError(
            f"{info.data_file}: {table.num_rows} rows, but {info.metadata_file.name} records "
            f"{info.metadata['rows']}"
        )
    return table


def read_dataset(directory: str | os.PathLike[str], episodes: Iterable[int] | None = None) -> pa.Table:
    """Every (or the chosen) episode of a dataset as one Arrow table; `.to_pandas()` gives a DataFrame."""
    infos = list_episodes(directory)
    if episodes is not None:
        wanted = set(int(e) for e in episodes)
        infos = [i for i in infos if i.index in wanted]
        absent = sorted(wanted - {i.index for i in infos})
        if absent:
            raise RoguesimError(f"{directory}: episode {absent[0]} not found")
    return pa.concat_tables([read_episode(info) for info in infos])


def track_key(episode: int, seed: int | None, vehicle_id: int, part: int = 0) -> str:
    """The provenance key of one vehicle's track: episode=3:seed=17:veh=42 (":part=k" after a gap)."""
    key = f"episode={episode}:seed={seed}:veh={vehicle_id}"
    return key if part == 0 else f"{key}:part={part}"


def episode_tracks(table: pa.Table, info: EpisodeInfo, rogue_only: bool = True) -> list[Track]:
    """One `roguesim.predictor.Track` per vehicle (rogue vehicles only by default) of one episode's table."""
    from roguesim.predictor import Track

    frame = table.column("frame").to_numpy()
    vid = table.column("vehicle_id").to_numpy()
    time = table.column("time").to_numpy()
    x = table.column("x").to_numpy()
    y = table.column("y").to_numpy()
    rogue = np.asarray(table.column("is_rogue").to_numpy(), dtype=bool)
    crashed = np.asarray(table.column("crashed").to_numpy(), dtype=bool)
    keep = rogue if rogue_only else np.ones(len(vid), dtype=bool)
    idx = np.flatnonzero(keep)
    # Stable sort by vehicle keeps each vehicle's rows in frame order.
    idx = idx[np.argsort(vid[idx], kind="stable")]
    dt = info.dt
    tracks: list[Track] = []
    if idx.size == 0:
        return tracks
    # Traffic context of every kept row among all vehicles of its frame (predictor.context).
    from roguesim.predictor.context import CONTEXT_NAMES, frames_context

    lane = table.column("lane").to_numpy().astype(np.int64)
    vx = table.column("vx").to_numpy()
    context = np.zeros((len(vid), len(CONTEXT_NAMES)))
    context[idx] = frames_context(frame, x, lane, vx, CONTEXT_NAMES)[idx]
    # A new piece starts at each new vehicle and, should a vehicle leave and re-enter the road, at
    # each gap in its frames, so every track keeps a fixed dt.
    new_vehicle = np.r_[True, np.diff(vid[idx]) != 0]
    starts = np.flatnonzero(new_vehicle | np.r_[True, np.diff(frame[idx]) != 1])
    ends = np.r_[starts[1:], idx.size]
    first_rows = idx[starts]
    behaviour = table.column("behaviour").take(pa.array(first_rows)).to_pylist()
    vclass = table.column("vehicle_class").take(pa.array(first_rows)).to_pylist()
    part = 0
    for n, (s, e) in enumerate(zip(starts, ends)):
        piece = idx[s:e]
        part = 0 if new_vehicle[s] else part + 1
        v = int(vid[piece[0]])
        tracks.append(
            Track(
                key=track_key(info.index, info.seed, v, part),
                positions=np.column_stack([x[piece], y[piece]]).astype(np.float64),
                dt=dt,
                t0=float(time[piece[0]]),
                meta={
                    # The split unit: every part of one vehicle's trajectory stays on one side.
                    "vehicle": track_key(info.index, info.seed, v),
                    "source": str(info.data_file),
                    "episode": info.index,
                    "seed": info.seed,
                    "vehicle_id": v,
                    "part": part,
                    "first_frame": int(frame[piece[0]]),
                    "is_rogue": bool(rogue[piece[0]]),
                    "behaviour": str(behaviour[n]),
                    "vehicle_class": str(vclass[n]),
                    "crashed": bool(crashed[piece].any()),
                },
                context=context[piece],
                context_names=CONTEXT_NAMES,
            )
        )
    return tracks


def load_tracks(directory: str | os.PathLike[str], rogue_only: bool = True) -> list[Track]:
    """Every vehicle trajectory of a dataset as `roguesim.predictor.Track`s (rogue vehicles only by default).

    Keys name the episode, its seed and the vehicle id ("episode=3:seed=17:veh=42"); positions are
    (x, y) in metres in the road frame at the dataset's dt. RoguesimError when no track is found.
    """
    tracks: list[Track] = []
    for info in list_episodes(directory):
        tracks.extend(episode_tracks(read_episode(info), info, rogue_only=rogue_only))
    if not tracks:
        which = "rogue vehicle" if rogue_only else "vehicle"
        raise RoguesimError(f"{directory}: no {which} tracks in the dataset")
    return tracks


def synthetic_table(
    episode: int = 0,
    n_vehicles: int = 20,
    frames: int = 200,
    dt: float = 0.05,
    n_rogues: int = 4,
    seed: int = 0,
) -> pa.Table:
    """A simulator-free episode table (vehicles on sinusoidal paths) for tests and format benchmarks."""
    rng = np.random.default_rng(seed)
    lanes = 4
    vid = np.arange(1, n_vehicles + 1, dtype=np.int32)
    lane = rng.integers(0, lanes, n_vehicles).astype(np.int16)
    speed0 = rng.uniform(20.0, 30.0, n_vehicles)
    x0 = np.sort(rng.uniform(0.0, 10.0 * n_vehicles, n_vehicles))
    amp = np.where(vid <= n_rogues, 1.0, 0.0)
    t = np.arange(frames) / (1.0 / dt)
    tt = np.repeat(t, n_vehicles)
    frame = np.repeat(np.arange(frames, dtype=np.int32), n_vehicles)
    v = np.tile(np.arange(n_vehicles), frames)
    omega = 1.0
    x = x0[v] + speed0[v] * tt
    y = lane[v] * 4.0 + amp[v] * np.sin(omega * tt)
    vx = speed0[v]
    vy = amp[v] * omega * np.cos(omega * tt)
    heading = np.arctan2(vy, vx)
    speed = np.hypot(vx, vy)
    behaviour = np.where(vid <= n_rogues, "zigzag", "normal").astype(object)
    return table_from_columns(
        {
            "episode": np.full(frame.shape, episode),
            "frame": frame,
            "time": tt,
            "vehicle_id": vid[v],
            "x": x,
            "y": y,
            "vx": vx,
            "vy": vy,
            "heading": heading,
            "speed": speed,
            "acceleration": np.zeros(frame.shape),
            "lane": lane[v],
            "length": np.full(frame.shape, 5.0),
            "width": np.full(frame.shape, 2.0),
            "vehicle_class": np.full(frame.shape, "car", dtype=object),
            "is_rogue": (vid <= n_rogues)[v],
            "behaviour": behaviour[v],
            "crashed": np.zeros(frame.shape, bool),
            "leader_id": np.full(frame.shape, -1),
            "follower_id": np.full(frame.shape, -1),
        }
    )
