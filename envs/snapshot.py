"""One-call, array-per-field view of every vehicle on the road (NumPy only, no pandas)."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numpy as np

from roguesim.envs.array_road import ArrayRoad
from roguesim.envs.traffic_arrays import (
    F_ACC,
    F_HEADING,
    F_LENGTH,
    F_SPEED,
    F_WIDTH,
    F_X,
    F_Y,
    I_CRASHED,
    I_LANE,
    I_VID,
)


@dataclass(frozen=True)
class TrafficSnapshot:
    """Per-vehicle arrays in road order (the ego first); ids are -1 where there is no neighbour."""

    time: float
    vehicle_id: np.ndarray  # int64
    x: np.ndarray  # float64 [m], along the road
    y: np.ndarray  # float64 [m], across the road
    vx: np.ndarray  # float64 [m/s]
    vy: np.ndarray  # float64 [m/s]
    heading: np.ndarray  # float64 [rad]
    speed: np.ndarray  # float64 [m/s]
    acceleration: np.ndarray  # float64 [m/s2], last applied (clipped) command
    lane: np.ndarray  # int64, lane id of the closest lane
    length: np.ndarray  # float64 [m]
    width: np.ndarray  # float64 [m]
    vehicle_class: np.ndarray  # str
    is_rogue: np.ndarray  # bool
    behaviour: np.ndarray  # str
    crashed: np.ndarray  # bool
    leader_id: np.ndarray  # int64, nearest vehicle ahead in the same lane
    follower_id: np.ndarray  # int64, nearest vehicle behind in the same lane

    def __len__(self) -> int:
        return int(self.vehicle_id.shape[0])

    @property
    def positions(self) -> np.ndarray:
        """(n, 2) positions [m]."""
        return np.stack([self.x, self.y], axis=1)


def _neighbour_ids(ids: np.ndarray, x: np.ndarray, lane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Leader and follower ids by lane id and x (-1: none); ties keep road order."""
    n = ids.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    follower = np.full(n, -1, dtype=np.int64)
    if n > 1:
        order = np.lexsort((x, lane))
        same = lane[order][1:] == lane[order][:-1]
        leader[order[:-1][same]] = ids[order[1:][same]]
        follower[order[1:][same]] = ids[order[:-1][same]]
    return leader, follower


def _snapshot_of_rows(base) -> TrafficSnapshot:
    """traffic_snapshot of the array engine, read from its tables (row order, the ego first)."""
    t = base.road.traffic
    rows = t.alive_rows()
    f, i = t.f[rows], t.i[rows]
    ids, lane = i[:, I_VID].copy(), i[:, I_LANE].copy()
    x, y, heading, speed = (f[:, c].copy() for c in (F_X, F_Y, F_HEADING, F_SPEED))
    names = [t.names[r] for r in rows]
    behaviour = _strings([b for _, b in names])
    leader, follower = _neighbour_ids(ids, x, lane)
    return TrafficSnapshot(
        time=float(base.time),
        vehicle_id=ids,
        x=x,
        y=y,
        vx=speed * np.cos(heading),
        vy=speed * np.sin(heading),
        heading=heading,
        speed=speed,
        acceleration=f[:, F_ACC].copy(),
        lane=lane,
        length=f[:, F_LENGTH].copy(),
        width=f[:, F_WIDTH].copy(),
        vehicle_class=_strings([c for c, _ in names]),
        is_rogue=(behaviour != "normal") & (behaviour != "ego"),
        behaviour=behaviour,
        crashed=i[:, I_CRASHED] != 0,
        leader_id=leader,
        follower_id=follower,
    )


def _strings(values: list[str]) -> np.ndarray:
    return np.array(values) if values else np.zeros(0, dtype=str)


def traffic_snapshot(env) -> TrafficSnapshot:
    """Snapshot every vehicle of `env` (wrapped or not); leader/follower by lane id and x."""
    base = env.unwrapped
    if isinstance(base.road, ArrayRoad):
        return _snapshot_of_rows(base)
    vehicles = base.road.vehicles
    n = len(vehicles)
    pos = np.array([v.position for v in vehicles], dtype=np.float64).reshape(n, 2)
    x, y = pos[:, 0].copy(), pos[:, 1].copy()
    table = [
        (
            v.heading,
            v.speed,
            v.action["acceleration"],
            v.LENGTH,
            v.WIDTH,
            getattr(v, "vehicle_id", -1),
            v.lane_index[2] if v.lane_index else -1,
            getattr(v, "is_rogue", False),
            v.crashed,
        )
        for v in vehicles
    ]
    rows = np.fromiter(chain.from_iterable(table), dtype=np.float64, count=9 * n).reshape(n, 9)
    heading, speed, accel, length, width = (rows[:, k].copy() for k in range(5))
    ids, lane = rows[:, 5].astype(np.int64), rows[:, 6].astype(np.int64)
    is_rogue, crashed = rows[:, 7] != 0, rows[:, 8] != 0
    leader, follower = _neighbour_ids(ids, x, lane)
    return TrafficSnapshot(
        time=float(base.time),
        vehicle_id=ids,
        x=x,
        y=y,
        vx=speed * np.cos(heading),
        vy=speed * np.sin(heading),
        heading=heading,
        speed=speed,
        acceleration=accel,
        lane=lane,
        length=length,
        width=width,
        vehicle_class=_strings([getattr(v, "vehicle_class", "") for v in vehicles]),
        is_rogue=is_rogue,
        behaviour=_strings([getattr(v, "behaviour", "") for v in vehicles]),
        crashed=crashed,
        leader_id=leader,
        follower_id=follower,
    )
