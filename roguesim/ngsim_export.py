"""Export a generated dataset to the NGSIM trajectory CSV layout (the data portal's 25 columns).

NGSIM conventions kept: feet, feet per second, milliseconds, 10 Hz (every second 20 Hz frame),
Local_Y along the road and Local_X across it, both of the vehicle's front centre, Local_X measured
from the left edge of the road, Lane_ID 1 for the leftmost lane, v_Class 1 motorcycle / 2 car /
3 truck, Preceding/Following 0 when there is none, Time_Headway 9999.99 for a stopped vehicle.
The portal's zone, intersection and section columns (O_Zone, D_Zone, Int_ID, Section_ID) and
Direction are 0 (not recorded: one straight freeway section), Movement is 1 (through) and Location
is "roguesim".

Episodes share one file: episode e's frames are numbered in their own block,
Frame_ID = e * FRAME_BLOCK + k + 1 (k = the exported frame within the episode), so consecutive
episodes are separated by a gap of frames, and Vehicle_ID = e * VEHICLE_BLOCK + vehicle_id + 1, so ids
are unique in the file, never 0 (NGSIM's "no vehicle" in Preceding/Following, so the ego of episode 0
is 1) and still say which episode and vehicle each row came from.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from roguesim.dataset import EpisodeInfo, list_episodes, read_episode
from roguesim.errors import RoguesimError
from roguesim.outputs import check_output_file
from roguesim.predictor.atomic_files import atomic_path
from roguesim.predictor.ngsim import FEET, NGSIM_DT
from roguesim.predictor.ngsim import PORTAL_COLUMNS as NGSIM_COLUMNS

# The NGSIM layout (columns, feet, 10 Hz) is the loader's: one definition, read and written.
FEET_PER_METRE = 1.0 / FEET
FRAME_BLOCK = 100_000
VEHICLE_BLOCK = 100_000
# highway-env's straight road: lane 0 centred at y = 0, lanes 4 m wide; used when an episode's
# metadata does not record its road.
DEFAULT_LEFT_EDGE_Y = -2.0
_CLASS_CODES = {"motorcycle": 1, "car": 2, "truck": 3}
_STOPPED_TIME_HEADWAY = 9999.99
LOCATION = "roguesim"
_NOT_RECORDED = ("O_Zone", "D_Zone", "Int_ID", "Section_ID", "Direction")
_MOVEMENT_THROUGH = 1


@dataclass(frozen=True)
class NgsimExport:
    """What an export wrote: the file, its rows, vehicles and episodes."""

    path: Path
    rows: int
    vehicles: int
    episodes: int


def ngsim_vehicle_ids(episode: int, vehicle_ids: np.ndarray) -> np.ndarray:
    """NGSIM Vehicle_ID of dataset vehicle ids in an episode: e * VEHICLE_BLOCK + id + 1 (never 0)."""
    return episode * VEHICLE_BLOCK + np.asarray(vehicle_ids, dtype=np.int64) + 1


def _class_code(name: str) -> int:
    lowered = name.lower()
    for word, code in _CLASS_CODES.items():
        if word in lowered:
            return code
    return _CLASS_CODES["car"]


def _stride(info: EpisodeInfo) -> int:
    ratio = NGSIM_DT / info.dt
    stride = int(round(ratio))
    if stride < 1 or abs(ratio - stride) > 1e-9:
        raise RoguesimError(f"{info.metadata_file}: dt {info.dt} s does not divide NGSIM's 0.1 s frame")
    return stride


def episode_ngsim_table(table: pa.Table, info: EpisodeInfo, rogue_only: bool = False) -> pa.Table:
    """One episode's rows of the 10 Hz frames in the NGSIM layout, sorted by vehicle then frame."""
    stride = _stride(info)
    frame = table.column("frame").to_numpy()
    vid = table.column("vehicle_id").to_numpy().astype(np.int64)
    _check_id_blocks(info, vid, frame, stride)
    col = {
        name: table.column(name).to_numpy()
        for name in (
            "x",
            "y",
            "heading",
            "length",
            "width",
            "speed",
            "acceleration",
            "lane",
            "leader_id",
            "follower_id",
        )
    }
    half = 0.5 * col["length"]
    front_x = col["x"] + half * np.cos(col["heading"])
    front_y = col["y"] + half * np.sin(col["heading"])

    found, space = _space_headways(info, frame, vid, col["leader_id"].astype(np.int64), front_x)

    keep = frame % stride == 0
    if rogue_only:
        keep &= np.asarray(table.column("is_rogue").to_numpy(), dtype=bool)
    rows = np.flatnonzero(keep)
    vel = col["speed"][rows] * FEET_PER_METRE
    space_k = space[rows]
    with np.errstate(divide="ignore", invalid="ignore"):
        time_headway = np.where(found[rows], np.where(vel > 0, space_k / vel, _STOPPED_TIME_HEADWAY), 0.0)
    ngsim_vid = ngsim_vehicle_ids(info.index, vid[rows])
    frame_id = info.index * FRAME_BLOCK + frame[rows] // stride + 1
    # Total_Frames: how many exported rows each vehicle has.
    uniq, inverse, counts = np.unique(ngsim_vid, return_inverse=True, return_counts=True)
    local_x = (front_y[rows] - _left_edge(info)) * FEET_PER_METRE
    local_y = front_x[rows] * FEET_PER_METRE
    classes = table.column("vehicle_class").take(pa.array(rows)).to_pylist()
    codes = {name: _class_code(name) for name in set(classes)}

    def other(ids: np.ndarray) -> np.ndarray:
        ids = ids[rows].astype(np.int64)
        return np.where(ids >= 0, ngsim_vehicle_ids(info.index, ids), 0)

    zeros = np.zeros(len(rows), dtype=np.int64)
    result = pa.table(
        {
            "Vehicle_ID": pa.array(ngsim_vid, pa.int64()),
            "Frame_ID": pa.array(frame_id.astype(np.int64), pa.int64()),
            "Total_Frames": pa.array(counts[inverse].astype(np.int64), pa.int64()),
            "Global_Time": pa.array(frame_id.astype(np.int64) * int(round(NGSIM_DT * 1000)), pa.int64()),
            "Local_X": pa.array(local_x, pa.float64()),
            "Local_Y": pa.array(local_y, pa.float64()),
            "Global_X": pa.array(local_x, pa.float64()),
            "Global_Y": pa.array(local_y, pa.float64()),
            "v_length": pa.array(col["length"][rows] * FEET_PER_METRE, pa.float64()),
            "v_Width": pa.array(col["width"][rows] * FEET_PER_METRE, pa.float64()),
            "v_Class": pa.array(np.array([codes[c] for c in classes], dtype=np.int64), pa.int64()),
            "v_Vel": pa.array(vel, pa.float64()),
            "v_Acc": pa.array(col["acceleration"][rows] * FEET_PER_METRE, pa.float64()),
            "Lane_ID": pa.array(col["lane"][rows].astype(np.int64) + 1, pa.int64()),
            **{name: pa.array(zeros, pa.int64()) for name in _NOT_RECORDED},
            "Movement": pa.array(zeros + _MOVEMENT_THROUGH, pa.int64()),
            "Preceding": pa.array(other(col["leader_id"]), pa.int64()),
            "Following": pa.array(other(col["follower_id"]), pa.int64()),
            "Space_Headway": pa.array(space_k, pa.float64()),
            "Time_Headway": pa.array(time_headway, pa.float64()),
            "Location": pa.array([LOCATION] * len(rows), pa.string()),
        }
    )
    # NGSIM files list each vehicle's rows together, in frame order, in the portal's column order.
    return result.select(list(NGSIM_COLUMNS)).take(pa.array(np.lexsort((frame_id, ngsim_vid))))


def _check_id_blocks(info: EpisodeInfo, vid: np.ndarray, frame: np.ndarray, stride: int) -> None:
    """RoguesimError unless the episode's vehicle ids and 10 Hz frames fit NGSIM's id blocks."""
    if vid.max(initial=0) + 1 >= VEHICLE_BLOCK:
        raise RoguesimError(
            f"{info.data_file}: vehicle_id {int(vid.max())} does not fit the NGSIM id "
            f"block of {VEHICLE_BLOCK}"
        )
    n_frames = int(frame.max()) // stride + 1
    if n_frames > FRAME_BLOCK:
        raise RoguesimError(
            f"{info.data_file}: {n_frames} frames at 10 Hz do not fit the NGSIM frame block of {FRAME_BLOCK}"
        )


def _space_headways(
    info: EpisodeInfo, frame: np.ndarray, vid: np.ndarray, leader: np.ndarray, front_x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(leader found, front-to-front space headway [ft], 0 without a leader) of every row."""
    # Rows are sorted by (frame, vehicle_id), so this key is sorted and a leader's row is found by
    # binary search.
    span = int(vid.max(initial=0)) + 1
    frame64 = frame.astype(np.int64)
    keys = frame64 * span + vid
    has_leader = (leader >= 0) & (leader < span)
    wanted = frame64 * span + np.where(has_leader, leader, 0)
    lead_rows = np.minimum(np.searchsorted(keys, wanted), len(keys) - 1)
    found = has_leader & (keys[lead_rows] == wanted)
    # NGSIM's Preceding 0 means "none", and the ego of episode 0 has Vehicle_ID 0: behind it, no headway.
    found &= ~((info.index == 0) & (leader == 0))
    return found, np.where(found, front_x[lead_rows] - front_x, 0.0) * FEET_PER_METRE


def _left_edge(info: EpisodeInfo) -> float:
    road = info.metadata.get("road")
    if isinstance(road, dict) and isinstance(road.get("left_edge_y"), (int, float)):
        return float(road["left_edge_y"])
    return DEFAULT_LEFT_EDGE_Y


def export_ngsim(
    directory: str | os.PathLike[str], out: str | os.PathLike[str], rogue_only: bool = False
) -> NgsimExport:
    """Write every episode of the dataset in `directory` to one NGSIM-layout CSV file `out` (atomic)."""
    out = Path(out)
    if out.is_dir():
        raise RoguesimError(f"export_ngsim.out = {out}: is a directory; give the NGSIM CSV file name")
    if not out.parent.is_dir():
        raise RoguesimError(f"export_ngsim.out = {out}: no such directory {out.parent}")
    check_output_file(out, "export_ngsim.out", [directory])
    rows = 0
    vehicles = 0
    infos = list_episodes(directory)
    options = pacsv.WriteOptions(include_header=False, quoting_style="none")
    # Episode by episode into the temporary file: memory holds one episode, not the export.
    with atomic_path(out) as tmp, open(tmp, "wb") as sink:
        sink.write((",".join(NGSIM_COLUMNS) + "\n").encode("ascii"))
        for info in infos:
            part = episode_ngsim_table(read_episode(info), info, rogue_only=rogue_only)
            pacsv.write_csv(part, sink, write_options=options)
            rows += part.num_rows
            vehicles += len(np.unique(part.column("Vehicle_ID").to_numpy()))
    return NgsimExport(path=out, rows=rows, vehicles=vehicles, episodes=len(infos))
