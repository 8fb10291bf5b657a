"""NGSIM trajectory files as a replay source: one recording window of the file, in the road frame.

Rows come from the project's one NGSIM parser (`predictor.ngsim.read_ngsim_rows`: feet to metres,
repeats dropped). The recording clock is the file's: `start` is seconds after the file's first
Frame_ID (0.1 s a frame), and the replay covers the recording window holding it (a run of
consecutive Frame_IDs: the public files are one window, samples such as CommonRoad's hold several,
each in its own block of Frame_IDs). NGSIM gives the front-bumper centre (Local_Y along, Local_X
across the road); the road frame puts the body centre at x = Local_Y - length / 2 and lane 1's
centre (fitted to the lanes' median Local_X) at y = 0. v_Width is not read by the parser: bodies
take their class's width (`envs.replay_source.class_for`, from v_Length and v_Class).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roguesim.envs.config import MAX_LANES, VEHICLE_CLASSES
from roguesim.envs.errors import ConfigError
from roguesim.envs.replay_source import Recording, check_recording, class_for
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.ngsim import FEET, NGSIM_DT, PORTAL_COLUMNS, NGSIMRows, read_ngsim_rows

# Every column of the public US-101 / I-80 trajectory files (the portal's 25, matched
# case-insensitively; the headerless .txt files hold 18 of them, in TXT_COLUMNS' order).
NGSIM_COLUMNS = PORTAL_COLUMNS
DEFAULT_LANE_WIDTH = 12 * FEET  # [m] when the file holds a single lane


def check_header(path: Path) -> None:
    """Refuse a header naming a column that is not an NGSIM trajectory column (headerless .txt pass)."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            first = next((line for line in fh if line.strip()), "")
    except (OSError, UnicodeDecodeError):
        return  # the parser names the problem
    tokens = first.replace(",", " ").split()
    if not tokens or not any(ch.isalpha() for ch in tokens[0]):
        return
    header = next(csv.reader([first])) if "," in first else tokens
    known = {c.lower() for c in NGSIM_COLUMNS}
    for name in header:
        if name.strip() and name.strip().lower() not in known:
            raise ConfigError(f"{path}: unknown column {name.strip()!r} (not an NGSIM trajectory column)")


def read_rows(path: str | Path) -> NGSIMRows:
    """The file's rows through the NGSIM parser, refusals as one-line ConfigErrors."""
    path = Path(path)
    check_header(path)
    try:
        rows = read_ngsim_rows(path, required=("Lane_ID",), purpose="replay")
    except PredictorError as exc:
        raise ConfigError(str(exc)) from None
    if len(rows.locations) > 1:
        names = ", ".join(str(s) for s in rows.locations)
        raise ConfigError(f"{path}: holds several locations ({names}); replay one location per file")
    return rows


def recording_windows(rows: NGSIMRows) -> list[tuple[float, float]]:
    """(first, last) instant [s after the first Frame_ID] of each run of consecutive Frame_IDs."""
    frames = np.unique(rows.cols["frame"])
    cut = np.flatnonzero(np.diff(frames) != 1)
    firsts = np.concatenate([[frames[0]], frames[cut + 1]])
    lasts = np.concatenate([frames[cut], [frames[-1]]])
    return [
        (float((a - frames[0]) * NGSIM_DT), float((b - frames[0]) * NGSIM_DT)) for a, b in zip(firsts, lasts)
    ]


def lane_geometry(rows: NGSIMRows) -> tuple[int, float, float]:
    """(lanes, lane width [m], lateral position [m] of lane 1's centre), fitted to the lanes' median
    Local_X over the whole file (the road is the same in every window); one lane more when
    vehicles drive beyond the highest Lane_ID's lane."""
    lane = rows.cols["lane"]
    y = rows.positions[:, 1]
    ids = np.unique(lane[lane >= 1])
    if ids.size == 0:
        raise ConfigError(f"{rows.path}: no row has a Lane_ID of 1 or more")
    medians = np.array([np.median(y[lane == k]) for k in ids])
    if ids.size == 1:
        return int(ids[-1]), DEFAULT_LANE_WIDTH, float(medians[0] - (ids[0] - 1) * DEFAULT_LANE_WIDTH)
    width, centre0 = np.polyfit(ids - 1.0, medians, 1)
    lanes = int(ids[-1])
    # Vehicles driving beside the outer lane (an auxiliary or merge lane the file labels as its
    # neighbour, as in US-101) get a lane of their own.
    if (np.rint((y - centre0) / width) >= lanes).any():
        lanes += 1
    return lanes, float(width), float(centre0)


@dataclass(frozen=True)
class NGSIMSource:
    """A replay source reading one NGSIM trajectory file."""

    path: str

    @property
    def name(self) -> str:
        return str(self.path)

    def load(self, start: float, vehicles: tuple[int, ...] | None) -> Recording:
        """The window of the file holding `start` [s after its first Frame_ID], from `start` on."""
        rows = read_rows(self.path)
        cols = rows.cols
        frame, vid = cols["frame"], cols["vehicle"]
        first_frame = int(frame.min())
        ticks = start / NGSIM_DT
        if abs(ticks - round(ticks)) > 1e-6:
            raise ConfigError(f"replay.start = {start!r}: not a whole number of the file's 0.1 s frames")
        start_frame = first_frame + int(round(ticks))
        windows = recording_windows(rows)
        window = next(((a, b) for a, b in windows if a - 1e-9 <= start <= b + 1e-9), None)
        if window is None:
            spans = ", ".join(f"{a:g}-{b:g} s" for a, b in windows[:8])
            more = f" and {len(windows) - 8} more" if len(windows) > 8 else ""
            raise ConfigError(
                f"replay.start = {start!r}: {self.path} has no frame then (windows: {spans}{more})"
            )
        last_frame = first_frame + int(round(window[1] / NGSIM_DT))
        keep = (frame >= start_frame) & (frame <= last_frame)
        if vehicles is not None:
            missing = sorted(set(vehicles) - set(vid[keep].tolist()))
            if missing:
                raise ConfigError(f"{self.path}: vehicle {missing[0]} is not recorded in the replayed window")
            keep &= np.isin(vid, np.asarray(vehicles, dtype=np.int64))
        lanes, lane_width, centre0 = lane_geometry(rows)
        idx = np.flatnonzero(keep)  # sorted by (vehicle, frame) by the parser
        if not idx.size:
            raise ConfigError(f"{self.path}: no recorded vehicle from replay.start = {start!r} s")
        v, f, lane_id = vid[idx], frame[idx], cols["lane"][idx]
        first = np.concatenate([[True], v[1:] != v[:-1]])
        gap = ~first & (np.diff(f, prepend=f[:1]) != 1)
        if gap.any():
            s = int(np.argmax(gap))
            raise ConfigError(
                f"{self.path}: vehicle {int(v[s])}: its track has a gap "
                f"(Frame_ID {int(f[s - 1])} -> {int(f[s])})"
            )
        bad_lane = (lane_id < 1) | (lane_id > MAX_LANES)
        if bad_lane.any():
            s = int(np.argmax(bad_lane))
            raise ConfigError(
                f"{self.path}: vehicle {int(v[s])}: Lane_ID {int(lane_id[s])} is not a lane "
                f"the road can hold (1 to {MAX_LANES})"
            )
        starts = np.flatnonzero(first)
        length = cols["length"][idx][starts]
        classes = class_for(length, cols["vclass"][idx][starts])
        track = np.repeat(np.arange(starts.size), np.diff(np.append(starts, idx.size)))
        x = rows.positions[idx, 0] - length[track] / 2  # front bumper -> centre
        y = rows.positions[idx, 1] - centre0
        return check_recording(
            Recording(
                name=str(self.path),
                dt=NGSIM_DT,
                vehicle_id=v[starts].astype(np.int64),
                vehicle_class=classes,
                length=length.astype(float),
                width=np.array([VEHICLE_CLASSES[c].width for c in classes]),
                start_tick=(f[starts] - start_frame).astype(np.int64),
                offsets=np.append(starts, idx.size).astype(np.int64),
                x=x,
                y=y,
                lanes=lanes,
                lane_width=lane_width,
                section=(float(x.min()), float(x.max())),
                y_shift=-centre0,
            )
        )


__all__ = ["NGSIMSource", "check_header", "lane_geometry", "read_rows", "recording_windows"]
