"""NGSIM files and generated datasets as `predictor.seqtrain.Recording`: every vehicle's rows + the tracks.

What the sequence MNN's features are built from (`predictor.features`): the table of every
vehicle of every frame (neighbours included), and the tracks to predict with their rows in it.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from roguesim.errors import RoguesimError


def load_recording(
    ngsim: str | os.PathLike | None = None,
    data: str | os.PathLike | None = None,
    all_vehicles: bool = False,
    min_duration: float | None = None,
):
    """(Recording, [source description]) of an NGSIM file or a dataset directory (rogue tracks by default)."""
    from roguesim.predictor.features import HIGHWAY_ROAD, NGSIM_ROAD, FrameTable
    from roguesim.predictor.seqtrain import Recording

    if ngsim is not None:
        from roguesim.predictor.ngsim import load_ngsim

        md = 0.0 if min_duration is None else float(min_duration)
        loaded = load_ngsim(ngsim, min_duration=md)
        source = dict(loaded.provenance(), kind="ngsim", min_duration=md)
        assert loaded.table is not None  # load_ngsim always builds the rows table
        return Recording(loaded.table, loaded.tracks, NGSIM_ROAD), [source]
    if data is None:
        raise RoguesimError("load_recording: give an NGSIM file or a dataset directory")
    from roguesim.dataset import episode_tracks, list_episodes, read_episode

    names = ("frame", "group", "vehicle", "x", "y", "vx", "vy", "lane", "length")
    parts: dict[str, list] = {k: [] for k in names}
    tracks = []
    offset = 0
    dt = None
    for info in list_episodes(data):
        table = read_episode(info)
        dt = info.dt
        vid = table.column("vehicle_id").to_numpy().astype(np.int64)
        frame = table.column("frame").to_numpy().astype(np.int64)
        order = np.lexsort((frame, vid))  # by vehicle, then frame: each track's rows contiguous
        cols = {
            "frame": frame,
            "vehicle": vid,
            **{c: table.column(c).to_numpy().astype(np.float64) for c in ("x", "y", "vx", "vy", "length")},
            "lane": table.column("lane").to_numpy().astype(np.int64),
        }
        for name, values in cols.items():
            parts[name].append(values[order])
        parts["group"].append(np.full(len(order), info.index, np.int64))
        key = vid[order] * (1 << 32) + frame[order]
        for t in episode_tracks(table, info, rogue_only=not all_vehicles):
            start = offset + int(
                np.searchsorted(key, t.meta["vehicle_id"] * (1 << 32) + t.meta["first_frame"])
            )
            t.meta["rows"] = [start, start + len(t)]
            tracks.append(t)
        offset += len(order)
    if not tracks or dt is None:
        raise RoguesimError(f"{data}: the dataset holds no {'' if all_vehicles else 'rogue '}vehicle tracks")
    ft = FrameTable(**{k: np.concatenate(v) for k, v in parts.items()}, dt=float(dt))
    source = {
        "kind": "dataset",
        "name": Path(data).name,
        "rogue_only": not all_vehicles,
        "tracks": len(tracks),
    }
    return Recording(ft, tracks, HIGHWAY_ROAD), [source]
