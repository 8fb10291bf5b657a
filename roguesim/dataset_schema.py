"""The dataset schema: columns with their types, SI units and meanings; file names; tables in the schema.

`roguesim.dataset` (reading) and `roguesim.dataset_write` (writing) share it; `roguesim.dataset`
re-exports every public name, so `from roguesim.dataset import COLUMNS` keeps working.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute  # loads the pa.compute namespace used below

from roguesim.errors import RoguesimError

FORMAT_NAME = "roguesim-episode"
FORMAT_VERSION = 1
FORMATS = ("parquet", "csv")
METADATA_SUFFIX = ".json"
METADATA_PREFIX = "_"  # hidden from Parquet dataset readers (pandas, pyarrow, Spark)


@dataclass(frozen=True)
class Column:
    """One dataset column: its name, Arrow type, SI unit ("" for labels and ids) and meaning."""

    name: str
    type: pa.DataType
    unit: str
    description: str


COLUMNS: tuple[Column, ...] = (
    Column("episode", pa.int32(), "", "Episode index within the dataset (0-based)."),
    Column(
        "frame",
        pa.int32(),
        "",
        "Simulation frame within the episode (0 = state right after reset; "
        "frame k is k simulation steps later).",
    ),
    Column("time", pa.float64(), "s", "Simulated time since reset: frame / simulation_frequency."),
    Column(
        "vehicle_id",
        pa.int32(),
        "",
        "Vehicle id, unique within an episode and never reused (0 = ego vehicle, driven by the autopilot).",
    ),
    Column("x", pa.float64(), "m", "Position of the vehicle centre along the road (road frame)."),
    Column(
        "y",
        pa.float64(),
        "m",
        "Position of the vehicle centre across the road (road frame; lane 0 "
        "centre at y = 0, y grows towards higher lane indices, i.e. to the right of travel).",
    ),
    Column(
        "vx",
        pa.float64(),
        "m/s",
        "speed * cos(heading), highway-env's Vehicle.velocity along x. The "
        "kinematic bicycle model moves the centre along heading + slip angle, so the displacement to "
        "the next frame equals (vx, vy) * dt only while the vehicle is not steering.",
    ),
    Column("vy", pa.float64(), "m/s", "speed * sin(heading), highway-env's Vehicle.velocity along y."),
    Column("heading", pa.float64(), "rad", "Heading angle from the +x axis (positive towards +y)."),
    Column(
        "speed",
        pa.float64(),
        "m/s",
        "Speed; the centre moves exactly speed * dt between this frame "
        "and the next (unless a collision displaces it).",
    ),
    Column(
        "acceleration",
        pa.float64(),
        "m/s^2",
        "Longitudinal acceleration command applied during the "
        "step that led to this frame: speed[frame] = speed[frame - 1] + acceleration[frame] * dt.",
    ),
    Column("lane", pa.int16(), "", "Index of the lane closest to the vehicle (0 = leftmost)."),
    Column("length", pa.float64(), "m", "Vehicle length."),
    Column("width", pa.float64(), "m", "Vehicle width."),
    Column(
        "vehicle_class", pa.string(), "", "Vehicle class name (small_car, car, suv, van, truck, heavy_truck)."
    ),
    Column("is_rogue", pa.bool_(), "", "True for rogue vehicles."),
    Column(
        "behaviour",
        pa.string(),
        "",
        "Behaviour label: 'normal', 'ego', or the rogue behaviour (zigzag, cutin, speeding, tailgating).",
    ),
    Column(
        "crashed",
        pa.bool_(),
        "",
        "True once the vehicle has collided (highway-env then brakes it to a stop).",
    ),
    Column(
        "leader_id", pa.int32(), "", "vehicle_id of the nearest vehicle ahead in the same lane, -1 when none."
    ),
    Column(
        "follower_id",
        pa.int32(),
        "",
        "vehicle_id of the nearest vehicle behind in the same lane, -1 when none.",
    ),
)
COLUMN_NAMES: tuple[str, ...] = tuple(c.name for c in COLUMNS)
# Units and descriptions travel with the data: Parquet field metadata (b"unit", b"description").
SCHEMA = pa.schema(
    [
        pa.field(
            c.name,
            c.type,
            nullable=False,
            metadata={b"unit": c.unit.encode(), b"description": c.description.encode()},
        )
        for c in COLUMNS
    ]
)
_FLOAT_COLUMNS = tuple(c.name for c in COLUMNS if pa.types.is_floating(c.type))
_INT_COLUMNS = tuple(c.name for c in COLUMNS if pa.types.is_integer(c.type))
_BOOL_COLUMNS = tuple(c.name for c in COLUMNS if pa.types.is_boolean(c.type))
COORDINATE_FRAME = (
    "highway-env road frame: x along the road in the direction of travel, y across it, "
    "lane 0 leftmost at y = 0, y increasing to the right of travel; positions are vehicle centres"
)


def column_docs() -> dict[str, dict[str, str]]:
    """Per column: its type, unit and description, as stored in each episode's metadata."""
    return {c.name: {"dtype": str(c.type), "unit": c.unit, "description": c.description} for c in COLUMNS}


def units() -> dict[str, str]:
    """Per physical column: its SI unit."""
    return {c.name: c.unit for c in COLUMNS if c.unit}


def episode_stem(index: int) -> str:
    """The file name stem of episode `index`: episode_000042."""
    if index < 0:
        raise RoguesimError(f"episode index must be >= 0, got {index}")
    return f"episode_{index:06d}"


def data_path(directory: str | os.PathLike[str], index: int, fmt: str) -> Path:
    """Path of episode `index`'s data file in format `fmt`."""
    _check_format(fmt)
    return Path(directory) / f"{episode_stem(index)}.{fmt}"


def metadata_path(directory: str | os.PathLike[str], index: int) -> Path:
    """Path of episode `index`'s metadata file: _episode_000042.json (hidden from Parquet readers)."""
    return Path(directory) / f"{METADATA_PREFIX}{episode_stem(index)}{METADATA_SUFFIX}"


def _check_format(fmt: str) -> None:
    if fmt not in FORMATS:
        raise RoguesimError(f"unknown dataset format {fmt!r}; choose one of {', '.join(FORMATS)}")


def table_from_columns(columns: Mapping[str, Any]) -> pa.Table:
    """An Arrow table in the dataset schema from a mapping of column name -> array-like."""
    missing = [name for name in COLUMN_NAMES if name not in columns]
    if missing:
        raise RoguesimError(f"episode table: missing column {missing[0]!r}")
    extra = sorted(set(columns) - set(COLUMN_NAMES))
    if extra:
        raise RoguesimError(f"episode table: unknown column {extra[0]!r}")
    arrays = []
    for col in COLUMNS:
        values = columns[col.name]
        if pa.types.is_string(col.type):
            arrays.append(_string_array(values))
        else:
            arrays.append(pa.array(np.asarray(values).astype(col.type.to_pandas_dtype(), copy=False)))
    return pa.Table.from_arrays(arrays, schema=SCHEMA)


class Labels:
    """A column of labels kept as int codes into a small array of names (rows are reordered and
    encoded as codes; strings are only made for the names)."""

    def __init__(self, codes: np.ndarray, names: np.ndarray) -> None:
        self.codes, self.names = np.asarray(codes), np.asarray(names)

    def __len__(self) -> int:
        return int(self.codes.shape[0])

    def __getitem__(self, index: Any) -> Labels:
        return Labels(self.codes[index], self.names)

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        values = self.names[self.codes]
        return values if dtype is None else values.astype(dtype)


def _string_array(values: Any) -> pa.Array:
    """Labels as an Arrow string array, built from the few distinct values (no Python str per row)."""
    if isinstance(values, (pa.Array, pa.ChunkedArray)):
        return values.cast(pa.string())
    labels, codes = label_codes(values)
    return pa.DictionaryArray.from_arrays(pa.array(codes), pa.array(labels, type=pa.string())).cast(
        pa.string()
    )


def label_codes(values: Any, most: int = 64) -> tuple[list[str], np.ndarray]:
    """(distinct labels in order of first appearance, int32 code of every value).

    One vectorised comparison per distinct label: a few times faster than sorting the strings
    (np.unique) for the handful of class and behaviour names a dataset holds; more than `most`
    distinct values fall back to np.unique."""
    if isinstance(values, Labels):
        used = np.flatnonzero(np.bincount(values.codes, minlength=len(values.names)))
        remap = np.full(len(values.names), -1, dtype=np.int32)
        remap[used] = np.arange(used.size, dtype=np.int32)
        return [str(n) for n in values.names[used]], remap[values.codes]
    arr = np.asarray(values)
    if arr.dtype.kind not in "US":
        arr = arr.astype(str)
    codes = np.empty(arr.shape, dtype=np.int32)
    labels: list[str] = []
    rest = np.arange(arr.size)
    while rest.size:
        if len(labels) == most:
            uniq, inverse = np.unique(arr, return_inverse=True)
            return [str(u) for u in uniq], inverse.astype(np.int32).reshape(arr.shape)
        label = arr.flat[rest[0]]
        hit = arr.flat[rest] == label
        codes.flat[rest[hit]] = len(labels)
        labels.append(str(label))
        rest = rest[~hit]
    return labels, codes


RIGHT_HANDED_NEGATED = ("y", "vy", "heading")


def to_right_handed(data: Any) -> Any:
    """The same rows in a right-handed frame, y to the left of travel (as INTERACTION and Argoverse 2).

    The road frame is highway-env's: x along travel, y to the right. Negating y, vy and heading
    turns it into x forward, y left, headings counter-clockwise; x, vx and every other column stay.
    Takes and returns a pyarrow Table or a pandas DataFrame (a copy; the input is left alone).
    """
    if isinstance(data, pa.Table):
        for name in RIGHT_HANDED_NEGATED:
            i = data.schema.get_field_index(name)
            if i >= 0:
                field = data.schema.field(i)
                data = data.set_column(i, field, pa.compute.negate(data.column(i)))
        return data
    out = data.copy()
    for name in RIGHT_HANDED_NEGATED:
        if name in out.columns:
            out[name] = -out[name]
    return out


def describe_columns(columns: Sequence[Column] = COLUMNS) -> str:
    """The column table as Markdown (name, type, unit, description)."""
    lines = ["| column | type | unit | description |", "| --- | --- | --- | --- |"]
    for c in columns:
        lines.append(f"| `{c.name}` | {c.type} | {c.unit or '-'} | {c.description} |")
    return "\n".join(lines)
