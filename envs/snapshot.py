"""One-call, array-per-field view of every vehicle on the road (NumPy only, no pandas)."""

from __future__ import annotations

from dataclasses import dataclass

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


def traffic_snapshot(env) -> TrafficSnapshot:
    """Snapshot every vehicle of `env` (wrapped or not); leader/follower by lane id and x."""
    base = env.unwrapped
    vehicles = base.road.vehicles
    n = len(vehicles)
    state = np.array([(*v.position, v.heading, v.speed, v.action["acceleration"], v.LENGTH, v.WIDTH) for v in vehicles],
                     dtype=np.float64).reshape(n, 7)
    x, y, heading, speed, accel, length, width = state.T
    ids = np.fromiter((getattr(v, "vehicle_id", -1) for v in vehicles), dtype=np.int64, count=n)
    lane = np.fromiter((v.lane_index[2] if v.lane_index else -1 for v in vehicles), dtype=np.int64, count=n)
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
        x=x.copy(),
        y=y.copy(),
        vx=speed * np.cos(heading),
        vy=speed * np.sin(heading),
        heading=heading.copy(),
        speed=speed.copy(),
        acceleration=accel.copy(),
        lane=lane,
        length=length.copy(),
        width=width.copy(),
        vehicle_class=np.array([getattr(v, "vehicle_class", "") for v in vehicles], dtype=str),
        is_rogue=np.fromiter((bool(getattr(v, "is_rogue", False)) for v in vehicles), dtype=bool, count=n),
        behaviour=np.array([getattr(v, "behaviour", "") for v in vehicles], dtype=str),
        crashed=np.fromiter((bool(v.crashed) for v in vehicles), dtype=bool, count=n),
        leader_id=leader,
        follower_id=follower,
    )
