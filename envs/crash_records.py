"""Crash records: one per vehicle whose crashed flag went up, with the nearest other wreck."""

from __future__ import annotations

import numpy as np

from roguesim.envs.traffic_arrays import F, I, TrafficArrays, gather


def crash_records(
    ids: np.ndarray,
    classes: list,
    behaviours: list,
    rogue: list,
    xy: np.ndarray,
    speed: np.ndarray,
    crashed: np.ndarray,
    crash_times: dict[int, float],
    time: float,
) -> list[dict]:
    """Records of the newly crashed among these vehicles (those not in `crash_times`, which gets them
    at `time`), each with the nearest other crashed vehicle."""
    wrecks = np.flatnonzero(crashed)
    new = [int(k) for k in wrecks if int(ids[k]) not in crash_times]
    records = []
    for k in new:
        d = np.hypot(*(xy[wrecks] - xy[k]).T)
        d[wrecks == k] = np.inf
        record = {
            "time": time,
            "vehicle_id": int(ids[k]),
            "vehicle_class": classes[k],
            "behaviour": behaviours[k],
            "is_rogue": bool(rogue[k]),
            "x": float(xy[k, 0]),
            "y": float(xy[k, 1]),
            "speed": float(speed[k]),
            "other_id": int(ids[wrecks[np.argmin(d)]]) if wrecks.size > 1 else -1,
        }
        crash_times[record["vehicle_id"]] = time
        records.append(record)
    return records


def traffic_crash_records(traffic: TrafficArrays, crash_times: dict[int, float], time: float) -> list[dict]:
    """crash_records of every row whose crashed flag is up (none when no flag is)."""
    t = traffic
    if not t.i[:, I.CRASHED].any():
        return []
    rows = t.alive_rows()
    classes, behaviours = t.labels(rows)
    return crash_records(
        t.i[rows, I.VID],
        classes,
        behaviours,
        [b not in ("normal", "ego") for b in behaviours],
        gather(t.f, rows, (F.X, F.Y)),
        t.f[rows, F.SPEED],
        t.i[rows, I.CRASHED] == 1,
        crash_times,
        time,
    )
