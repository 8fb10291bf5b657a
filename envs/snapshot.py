"""One-call, array-per-field view of every vehicle on the road (NumPy only, no pandas)."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numpy as np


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


def _strings(values: list[str]) -> np.ndarray:
    return np.array(values) if values else np.zeros(0, dtype=str)


def traffic_snapshot(env) -> TrafficSnapshot:
    """Snapshot every vehicle of `env` (wrapped or not); leader/follower by lane id and x."""
    base = env.unwrapped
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
    leader = np.full(n, -1, dtype=np.int64)
    follower = np.full(n, -1, dtype=np.int64)
    if n > 1:
        order = np.lexsort((x, lane))  # by lane, then x; ties keep road order
        same = lane[order][1:] == lane[order][:-1]
        leader[order[:-1][same]] = ids[order[1:][same]]
        follower[order[1:][same]] = ids[order[:-1][same]]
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
