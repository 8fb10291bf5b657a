"""One-call, array-per-field view of every vehicle on the road (NumPy only, no pandas)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roguesim.envs.array_road import ArrayRoad
from roguesim.envs.traffic_arrays import CLASSES, KIND_CODE, KINDS, F, I, gather

# Row codes to names, as arrays (one take per frame instead of a list of strings).
CLASS_NAMES = np.array(CLASSES)
KIND_NAMES = np.array([*KINDS, "ego"])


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


def _neighbour_ids(
    ids: np.ndarray, x: np.ndarray, lane: np.ndarray, group: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Leader and follower ids by lane id and x (-1: none) within each `group` (e.g. frame); ties
    keep road order."""
    n = ids.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    follower = np.full(n, -1, dtype=np.int64)
    if n > 1:
        order = np.lexsort((x, lane) if group is None else (x, lane, group))
        same = lane[order][1:] == lane[order][:-1]
        if group is not None:
            same &= group[order][1:] == group[order][:-1]
        leader[order[:-1][same]] = ids[order[1:][same]]
        follower[order[1:][same]] = ids[order[:-1][same]]
    return leader, follower


# The array engine's columns a snapshot is made of (gather_rows), in this order.
ROW_FLOATS = (F.X, F.Y, F.HEADING, F.SPEED, F.ACC, F.LENGTH, F.WIDTH)
ROW_INTS = (I.VID, I.LANE, I.KIND, I.VCLASS, I.CRASHED)


def gather_rows(road: ArrayRoad) -> tuple[np.ndarray, np.ndarray]:
    """One frame of the array engine as it is stored: (floats (n, 7): ROW_FLOATS, ints (n, 6):
    ROW_INTS and the row index), the ego first; `row_fields` turns frames of these into snapshot
    fields, so a logger can keep raw rows per frame and convert a whole chunk at once."""
    t = road.traffic
    rows = t.alive_rows()
    ints = np.empty((rows.size, len(ROW_INTS) + 1), dtype=np.int64)
    ints[:, :-1] = gather(t.i, rows, ROW_INTS)
    ints[:, -1] = rows
    return gather(t.f, rows, ROW_FLOATS), ints


def row_fields(
    floats: np.ndarray, ints: np.ndarray, group: np.ndarray | None = None, codes: bool = False
) -> dict[str, np.ndarray]:
    """TrafficSnapshot's per-vehicle fields of gathered rows (`group`: the frame of each row, for
    leader and follower; None: one frame). With `codes`, vehicle_class and behaviour are int codes
    into CLASS_NAMES and KIND_NAMES instead of strings (for a logger that keeps them coded)."""
    f, i = floats.T.copy(), ints.T.copy()
    x, heading, speed, lane = f[0], f[2], f[3], i[1]
    behaviour = i[2].copy()
    behaviour[i[5] == 0] = len(KINDS)  # row 0: "ego"
    if not codes:
        behaviour = KIND_NAMES[behaviour]
    leader, follower = _neighbour_ids(i[0], x, lane, group)
    return {
        "vehicle_id": i[0],
        "x": x,
        "y": f[1],
        "vx": speed * np.cos(heading),
        "vy": speed * np.sin(heading),
        "heading": heading,
        "speed": speed,
        "acceleration": f[4],
        "lane": lane,
        "length": f[5],
        "width": f[6],
        "vehicle_class": i[3] if codes else CLASS_NAMES[i[3]],
        "is_rogue": (i[2] != KIND_CODE["normal"]) & (i[5] != 0),
        "behaviour": behaviour,
        "crashed": i[4] != 0,
        "leader_id": leader,
        "follower_id": follower,
    }


def traffic_snapshot(env) -> TrafficSnapshot:
    """Snapshot every vehicle of `env` (wrapped or not); leader/follower by lane id and x."""
    base = env.unwrapped
    return TrafficSnapshot(time=float(base.time), **row_fields(*gather_rows(base.road)))
