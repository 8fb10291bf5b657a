"""Loader for NGSIM vehicle-trajectory files (the public CSV layout, or the headerless .txt).

Conversions: feet -> metres; road frame x = Local_Y (along the road, direction of travel),
y = Local_X (across it), as highway-env uses; 10 Hz (dt = 0.1 s). Rows are sorted by
(Location, Vehicle_ID, Frame_ID); repeated (Location, Vehicle_ID, Frame_ID) rows are dropped
(first kept); a vehicle's track is split wherever Frame_ID jumps. Keys look like
"us101-dev.csv:veh=123:part=0" (with ":loc=NAME" after the file name when a file holds several
locations), and meta["vehicle"] = "us101-dev.csv:veh=123" groups a vehicle's parts for splits.
With a Lane_ID column every track carries its traffic context (`predictor.context`), computed
from every vehicle of the same frame.
"""

from __future__ import annotations

import csv
import hashlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roguesim.predictor.context import CONTEXT_NAMES, frames_context, track_speeds
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.features import FrameTable
from roguesim.predictor.tracks import Track

FEET = 0.3048
NGSIM_DT = 0.1
REQUIRED = ("Vehicle_ID", "Frame_ID", "Local_X", "Local_Y")
# Read when present: the sequence MNN's features use the lane and length (predictor.features).
OPTIONAL = ("Location", "Global_Time", "Lane_ID", "v_Length", "v_Class", "v_Vel")
DEFAULT_LENGTH = 4.5  # m, when the file has no v_Length column
# Column order of the original headerless NGSIM .txt files (US-101, I-80).
TXT_COLUMNS = (
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
)
# The 25 columns of the trajectory CSV on the NGSIM data portal (data.transportation.gov), spelled
# as the portal spells them; the loader matches names without regard to case.
PORTAL_COLUMNS = (
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "O_Zone",
    "D_Zone",
    "Int_ID",
    "Section_ID",
    "Direction",
    "Movement",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
    "Location",
)


@dataclass
class NGSIMData:
    """Tracks read from one NGSIM file, with counts of what the loader dropped."""

    path: str
    tracks: list[Track]
    rows: int  # data rows read
    duplicate_rows: int  # repeated (location, vehicle, frame) rows dropped
    skipped_short: int  # track parts shorter than min_duration
    vehicles: int  # distinct vehicles with at least one kept track
    sha256: str = ""
    locations: list[str] = field(default_factory=list)
    # Every kept row (sorted by location, vehicle, frame; a track's meta["rows"] are its rows):
    # positions, velocities, lane and length, for predictor.features.
    table: FrameTable | None = None
    speed: np.ndarray | None = None  # (rows,) v_Vel in m/s (NaN without that column)
    vehicle_class: np.ndarray | None = None  # (rows,) v_Class (1 motorcycle, 2 car, 3 truck; 0 absent)

    def provenance(self) -> dict:
        """What identifies this file in a weights file's provenance."""
        return {
            "name": Path(self.path).name,
            "sha256": self.sha256,
            "rows": self.rows,
            "locations": self.locations,
        }


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _first_line(path: Path) -> tuple[str, int]:
    """The first non-blank line and how many blank lines precede it ("" if the file is blank)."""
    blank = 0
    with open(path, newline="", encoding="utf-8-sig") as fh:
        for line in fh:
            if line.strip():
                return line, blank
            blank += 1
    return "", blank


def _read_columns_arrow(path: Path, skip: int, first: str) -> tuple[dict, int] | None:
    """pyarrow's CSV reader for a comma-separated file with a header; None if it cannot be used.

    Only the fast path: on any problem (a short row, a value that is not a number, ...) None is
    returned and the line-by-line reader runs, so every refusal names its line and value.
    """
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:  # pragma: no cover - pyarrow is a dependency
        return None
    header = [h.strip() for h in next(csv.reader([first]))]
    lookup = {h.lower(): h for h in header}
    if len(lookup) != len(header) or any(name.lower() not in lookup for name in REQUIRED):
        return None
    wanted = list(REQUIRED) + [c for c in OPTIONAL if c.lower() in lookup]
    real = {c: lookup[c.lower()] for c in wanted}
    types = {real[c]: pa.float64() for c in wanted if c != "Location"}
    if "Location" in real:
        types[real["Location"]] = pa.string()
    try:
        table = pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(skip_rows=skip, encoding="utf-8"),
            parse_options=pacsv.ParseOptions(newlines_in_values=False),
            convert_options=pacsv.ConvertOptions(
                include_columns=list(real.values()), column_types=types, strings_can_be_null=False
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError, UnicodeDecodeError, OSError):
        return None
    if table.num_rows == 0:
        return None
    columns: dict = {}
    for c in wanted:
        col = table.column(real[c])
        if col.null_count:
            return None
        columns[c] = col.to_numpy() if c != "Location" else col.to_pylist()
    for c in (
        "Vehicle_ID",
        "Frame_ID",
        "Local_X",
        "Local_Y",
        *(c for c in ("Lane_ID", "v_Length", "v_Class", "v_Vel") if c in columns),
    ):
        arr = columns[c]
        if not np.all(np.isfinite(arr)):
            return None
        if c in ("Vehicle_ID", "Frame_ID", "Lane_ID", "v_Class") and not (
            np.all(arr == np.round(arr)) and np.all(np.abs(arr) < 2.0**53)
        ):
            return None
    return columns, skip + 2


def _read_columns(path: Path) -> tuple[dict[str, list[str]], int]:
    """The needed columns (lists of strings, or arrays from the fast path) and the first data line."""
    first, skip = _first_line(path)
    if not first.strip():
        raise PredictorError(f"{path}: empty file, expected NGSIM trajectory rows")
    tokens = first.replace(",", " ").split()
    if "," in first and tokens and any(ch.isalpha() for ch in tokens[0]):
        fast = _read_columns_arrow(path, skip, first)
        if fast is not None:
            return fast
    with open(path, newline="", encoding="utf-8-sig") as fh:
        for _ in range(skip):
            fh.readline()
        # The first field decides (data rows hold letters too, in Location); a leading empty
        # field, as in a CSV written with its index column, does not count.
        tokens = first.replace(",", " ").split()
        has_header = bool(tokens) and any(ch.isalpha() for ch in tokens[0])
        rows: Iterator[list[str]]
        if "," in first:
            rows = csv.reader(fh)
        else:
            rows = (line.split() for line in fh)
        if has_header:
            header = [h.strip() for h in next(rows)]
            first_line = skip + 2
        else:
            header = list(TXT_COLUMNS)
            first_line = skip + 1
        lookup = {h.lower(): i for i, h in enumerate(header)}
        wanted = list(REQUIRED) + [c for c in OPTIONAL if c.lower() in lookup]
        for name in REQUIRED:
            if name.lower() not in lookup:
                found = ", ".join(" ".join(h.split()) for h in header[:30])  # one line
                raise PredictorError(f"{path}: missing column {name!r} (found: {found})")
        index = [lookup[c.lower()] for c in wanted]
        width = max(index) + 1
        columns: dict[str, list[str]] = {c: [] for c in wanted}
        appenders = [columns[c].append for c in wanted]
        for line_no, row in enumerate(rows, start=first_line):
            if not row:
                continue
            if len(row) < width:
                raise PredictorError(
                    f"{path}: line {line_no}: {len(row)} fields, expected at "
                    f"least {width} (column {wanted[index.index(max(index))]!r})"
                )
            for append, i in zip(appenders, index):
                append(row[i])
    if not columns["Vehicle_ID"]:
        raise PredictorError(f"{path}: no data rows")
    return columns, first_line


def _numbers(path: Path, name: str, values, first_line: int, integer: bool) -> np.ndarray:
    """A column as float64 (or int64) values; PredictorError naming the first bad value's line."""
    if isinstance(values, np.ndarray):  # the fast path: already numbers, already checked
        return values.astype(np.int64) if integer else values.astype(np.float64)
    try:
        arr = np.array(values, dtype=np.float64)
    except ValueError:
        arr = None
    # Integers beyond 2**53 are not exact in float64 and would wrap in int64: refused.
    if (
        arr is not None
        and np.all(np.isfinite(arr))
        and (not integer or (np.all(arr == np.round(arr)) and np.all(np.abs(arr) < 2.0**53)))
    ):
        return arr.astype(np.int64) if integer else arr
    for i, text in enumerate(values):  # find the first offending value to name it
        try:
            value = float(text)
        except ValueError:
            raise PredictorError(
                f"{path}: line {first_line + i}: column {name!r} value {text!r} is not a number"
            ) from None
        if not np.isfinite(value):
            raise PredictorError(
                f"{path}: line {first_line + i}: column {name!r} value {text!r} is not finite"
            )
        if integer and (value != round(value) or abs(value) >= 2.0**53):
            raise PredictorError(
                f"{path}: line {first_line + i}: column {name!r} value {text!r} is not an integer"
            )
    raise PredictorError(f"{path}: column {name!r} could not be read")  # pragma: no cover


def _read_file(path: Path) -> tuple[dict, int]:
    """The file's needed columns and first data line, with read errors as one-line PredictorErrors."""
    if not path.is_file():
        raise PredictorError(f"NGSIM file {path} does not exist")
    try:
        return _read_columns(path)
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start : exc.start + 1]
        raise PredictorError(f"{path}: not a text file (byte {bad!r} is not UTF-8)") from None
    except csv.Error as exc:
        raise PredictorError(f"{path}: malformed CSV ({exc})") from None


def _parse_columns(path: Path, columns: dict, first_line: int) -> dict[str, np.ndarray]:
    """The columns as arrays (feet converted where used later), defaults for absent optional ones."""
    vehicle = _numbers(path, "Vehicle_ID", columns["Vehicle_ID"], first_line, integer=True)
    frame = _numbers(path, "Frame_ID", columns["Frame_ID"], first_line, integer=True)
    local_x = _numbers(path, "Local_X", columns["Local_X"], first_line, integer=False)
    local_y = _numbers(path, "Local_Y", columns["Local_Y"], first_line, integer=False)
    n_rows = len(vehicle)

    def optional(name: str, integer: bool, default: float) -> np.ndarray:
        if name in columns:
            return _numbers(path, name, columns[name], first_line, integer=integer)
        return np.full(n_rows, default, dtype=np.int64 if integer else np.float64)

    lane_id = optional("Lane_ID", True, 0)
    length = optional("v_Length", False, DEFAULT_LENGTH / FEET) * FEET
    vclass = optional("v_Class", True, 0)
    speed = optional("v_Vel", False, np.nan) * FEET  # NaN: no v_Vel column
    loc_names = np.array([s.strip() for s in columns.get("Location", [""] * len(vehicle))])
    return {
        "vehicle": vehicle,
        "frame": frame,
        "local_x": local_x,
        "local_y": local_y,
        "loc": loc_names,
        "lane": lane_id,
        "length": length,
        "vclass": vclass,
        "speed": speed,
    }


def _select_location(path: Path, cols: dict[str, np.ndarray], location: str | None) -> dict[str, np.ndarray]:
    """The rows of one Location (all rows when location is None); refuses a value not in the file."""
    if location is None:
        return cols
    keep = cols["loc"] == location
    if not np.any(keep):
        found = ", ".join(sorted(set(cols["loc"].tolist())))
        raise PredictorError(f"{path}: column 'Location' has no value {location!r} (found: {found})")
    return {k: v[keep] for k, v in cols.items()}


def _sort_rows(
    cols: dict[str, np.ndarray],
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, int]:
    """Rows sorted by (location, vehicle, frame), repeated rows dropped, with positions in metres."""
    locations, loc_code = np.unique(cols["loc"], return_inverse=True)
    order = np.lexsort((cols["frame"], cols["vehicle"], loc_code))
    cols = {k: v[order] for k, v in cols.items()}
    loc_code = loc_code[order]
    vehicle, frame = cols["vehicle"], cols["frame"]
    positions = np.stack([cols["local_y"], cols["local_x"]], axis=1) * FEET
    same = (np.diff(loc_code) == 0) & (np.diff(vehicle) == 0)
    duplicate = np.concatenate([[False], same & (np.diff(frame) == 0)])
    n_duplicates = int(duplicate.sum())
    if n_duplicates:
        keep = ~duplicate
        cols = {k: v[keep] for k, v in cols.items()}
        loc_code, positions = loc_code[keep], positions[keep]
    return cols, locations, loc_code, positions, n_duplicates


def _part_starts(cols: dict[str, np.ndarray], loc_code: np.ndarray) -> np.ndarray:
    """True where a track part starts: a new vehicle (or location) or a Frame_ID not advancing by 1."""
    vehicle, frame = cols["vehicle"], cols["frame"]
    new_vehicle = np.concatenate([[True], (np.diff(loc_code) != 0) | (np.diff(vehicle) != 0)])
    return new_vehicle | np.concatenate([[True], np.diff(frame) != 1])


def _frame_table(
    cols: dict[str, np.ndarray], loc_code: np.ndarray, positions: np.ndarray, new_part: np.ndarray
) -> FrameTable:
    """Every kept row as a FrameTable, velocities from backward position differences."""
    # Backward differences are the own input's quantity, as the context's speeds.
    return FrameTable(
        frame=cols["frame"],
        group=loc_code.astype(np.int64),
        vehicle=cols["vehicle"],
        x=positions[:, 0],
        y=positions[:, 1],
        vx=track_speeds(positions[:, 0], NGSIM_DT, new_part),
        vy=track_speeds(positions[:, 1], NGSIM_DT, new_part),
        lane=cols["lane"],
        length=cols["length"],
        dt=NGSIM_DT,
    )


def _cut_tracks(
    name: str,
    cols: dict[str, np.ndarray],
    locations: np.ndarray,
    loc_code: np.ndarray,
    positions: np.ndarray,
    new_part: np.ndarray,
    context: np.ndarray | None,
    min_samples: int,
) -> tuple[list[Track], int]:
    """One Track per part of at least min_samples rows, and how many shorter parts were skipped."""
    vehicle, frame = cols["vehicle"], cols["frame"]
    bounds = np.flatnonzero(np.concatenate([new_part, [True]]))
    several = len(locations) > 1
    tracks: list[Track] = []
    skipped = 0
    part_of: dict[tuple[int, int], int] = {}
    for start, stop in zip(bounds[:-1], bounds[1:]):
        veh, code = int(vehicle[start]), int(loc_code[start])
        part = part_of.get((code, veh), 0)
        part_of[(code, veh)] = part + 1
        if stop - start < min_samples:
            skipped += 1
            continue
        prefix = f"{name}:loc={locations[code]}" if several else name
        tracks.append(
            Track(
                key=f"{prefix}:veh={veh}:part={part}",
                positions=positions[start:stop],
                dt=NGSIM_DT,
                t0=float(frame[start]) * NGSIM_DT,
                meta={
                    "vehicle": f"{prefix}:veh={veh}",
                    "vehicle_id": veh,
                    "location": str(locations[code]),
                    "first_frame": int(frame[start]),
                    "source": name,
                    "rows": [int(start), int(stop)],  # its rows of NGSIMData.table
                    "vehicle_class": int(cols["vclass"][start]),
                },
                context=None if context is None else context[start:stop],
                context_names=CONTEXT_NAMES if context is not None else (),
            )
        )
    return tracks, skipped


@dataclass(frozen=True)
class NGSIMRows:
    """Every row of an NGSIM file, repeats dropped, sorted by (location, vehicle, frame), SI units.

    `cols`: vehicle, frame, lane (Lane_ID as in the file), length [m], vclass, speed [m/s] (NaN without
    v_Vel), local_x / local_y [ft]; `positions` (rows, 2): (Local_Y, Local_X) in metres, the front
    bumper along and across the road; `loc_code` indexes `locations`.
    """

    path: Path
    columns: frozenset[str]  # the file's columns that were read
    rows: int  # data rows read
    duplicates: int  # repeated (location, vehicle, frame) rows dropped
    locations: np.ndarray
    loc_code: np.ndarray
    cols: dict[str, np.ndarray]
    positions: np.ndarray


def read_ngsim_rows(
    path: str | os.PathLike, *, location: str | None = None, required: tuple[str, ...] = (), purpose: str = ""
) -> NGSIMRows:
    """Read an NGSIM trajectory file's rows (the one NGSIM parser); `required`: optional columns the
    caller cannot do without (refused in one line, naming `purpose`)."""
    path = Path(path)
    columns, first_line = _read_file(path)
    present = {name.lower() for name in columns}  # header names are matched case-insensitively
    missing = [c for c in required if c.lower() not in present]
    if missing:
        why = f" (needed by {purpose})" if purpose else ""
        raise PredictorError(f"{path}: column {missing[0]!r} missing{why}")
    cols = _select_location(path, _parse_columns(path, columns, first_line), location)
    rows = int(cols["vehicle"].size)
    cols, locations, loc_code, positions, n_duplicates = _sort_rows(cols)
    return NGSIMRows(path, frozenset(columns), rows, n_duplicates, locations, loc_code, cols, positions)


def load_ngsim(
    path: str | os.PathLike, *, min_duration: float = 8.0, location: str | None = None
) -> NGSIMData:
    """Read an NGSIM trajectory file into tracks; parts shorter than min_duration s are skipped."""
    read = read_ngsim_rows(path, location=location)
    path, has_lane, rows, n_duplicates = read.path, "Lane_ID" in read.columns, read.rows, read.duplicates
    cols, locations, loc_code, positions = read.cols, read.locations, read.loc_code, read.positions
    new_part = _part_starts(cols, loc_code)
    # Traffic context from the other vehicles of the same frame (the file's Preceding/Following
    # columns are often 0, so neighbours are found from Frame_ID, Lane_ID and position).
    context = None
    if has_lane and len(cols["vehicle"]):
        vx = track_speeds(positions[:, 0], NGSIM_DT, new_part)
        context = frames_context(
            cols["frame"], positions[:, 0], cols["lane"], vx, CONTEXT_NAMES, group=loc_code
        )
    table = _frame_table(cols, loc_code, positions, new_part)
    # A track of N samples counts as N * dt seconds (30 samples = "3 s"), as windows do.
    min_samples = max(int(np.ceil(min_duration / NGSIM_DT - 1e-9)), 2)
    tracks, skipped = _cut_tracks(
        path.name, cols, locations, loc_code, positions, new_part, context, min_samples
    )
    if not tracks:
        raise PredictorError(
            f"{path}: no track is at least {min_duration:g} s long ({skipped} shorter track parts skipped)"
        )
    return NGSIMData(
        path=str(path),
        tracks=tracks,
        rows=rows,
        duplicate_rows=n_duplicates,
        skipped_short=skipped,
        vehicles=len({t.vehicle for t in tracks}),
        sha256=file_sha256(path),
        locations=[str(s) for s in locations],
        table=table,
        speed=cols["speed"],
        vehicle_class=cols["vclass"],
    )
