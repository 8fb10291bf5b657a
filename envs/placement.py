"""Where vehicles enter the road: the class mix and behaviours drawn at reset, their start speeds, and
the entry spot of a vehicle recycled to the other end of the traffic stretch."""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import numpy as np

from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import is_heavy

# Room a recycled vehicle needs ahead of and behind it in its new lane, bumper to bumper [m].
_SPAWN_CLEARANCE = 12.0
# Least distance from a recycled vehicle's body to any other body when it enters [m].
SPAWN_BODY_CLEARANCE = 2.0
# Rogue behaviours never drawn for a heavy vehicle (speed limiter; no truck sits on a bumper).
LIGHT_ONLY = frozenset({"speeding", "tailgating"})
_SPAWN_RIGHT_BONUS = 15.0  # [m]
# A recycled vehicle enters up to 40 m from the stretch's edge, leaving its follower a 1 s headway.
_SPAWN_OFFSETS = np.arange(-40.0, 41.0, 5.0)  # [m]
_SPAWN_HEADWAY = 1.0  # [s]
# Lane shares at reset: the shares the traffic settles to (MOBIL's keep-right bias, heavy vehicles
# in the two right-most lanes, the leftmost lane kept for passing), so they hold through an episode:
# each lane further right holds START_RIGHT_RATIO more, the leftmost START_LEFT_SHARE of the next
# one's (4 lanes: 0.17, 0.26, 0.28, 0.30 from the left; measured after 50 s: 0.16-0.19, 0.26,
# 0.26-0.28, 0.29-0.32).
START_RIGHT_RATIO = 1.07
START_LEFT_SHARE = 0.65
START_SLOT_SPARE = 1.25  # slots per lane at reset, as a multiple of the vehicles per lane
# Least front-to-front time headway of a vehicle placed on the road (at reset or recycled) [s].
START_HEADWAY = 1.2
# Hardest a vehicle placed at reset may brake at its first decision [m/s2]: start speeds are lowered
# until no closing speed asks for more (traffic_kernels.settle_start_speeds).
START_LEAST_ACC = -1.0


def capped_start_speeds(x: np.ndarray, lane: np.ndarray, length: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """`speed` capped so every vehicle has a front-to-front time headway of at least START_HEADWAY
    to its leader in the same lane (by lane, then x; equal x keep their order)."""
    order = np.lexsort((-x, lane))
    lead, back = order[:-1], order[1:]
    same = lane[lead] == lane[back]
    lead, back = lead[same], back[same]
    gap = x[lead] - x[back] - (length[lead] + length[back]) / 2
    out = speed.copy()
    out[back] = np.minimum(speed[back], np.maximum(gap + length[lead], 0.0) / START_HEADWAY)
    return out


@functools.lru_cache(maxsize=32)
def class_cdf(mix: tuple[tuple[str, float], ...], heavy: bool) -> tuple[list[str], np.ndarray]:
    """The classes a vehicle can be drawn from (heavy ones too, or not) and their cumulative shares,
    as Generator.choice normalises them."""
    names = [n for n, w in mix if w > 0 and (heavy or not is_heavy(VEHICLE_CLASSES[n]))]
    p = np.array([w for n, w in mix if n in names], dtype=float)
    p = p / p.sum() if names else p
    cdf = p.cumsum()
    if names:
        cdf /= cdf[-1]
    cdf.setflags(write=False)
    return names, cdf


def apportion(weights: Mapping[str, float], total: int) -> list[str]:
    """Split `total` items over names in proportion to `weights` (largest remainders, name order on ties)."""
    names = [n for n in weights if weights[n] > 0]
    if not names or total == 0:
        return []
    s = sum(weights[n] for n in names)
    exact = [total * weights[n] / s for n in names]
    counts = [int(math.floor(e)) for e in exact]
    order = sorted(range(len(names)), key=lambda i: (-(exact[i] - counts[i]), i))
    for i in order[: total - sum(counts)]:
        counts[i] += 1
    return [n for n, c in zip(names, counts) for _ in range(c)]


def start_lane_weights(lanes: int) -> np.ndarray:
    """Relative shares of the traffic placed in each lane at reset, from the left (start_lane_weights
    START_RIGHT_RATIO, START_LEFT_SHARE)."""
    w = START_RIGHT_RATIO ** np.arange(lanes, dtype=float)
    if lanes > 1:
        w[0] = START_LEFT_SHARE * w[1]
    return w


def heavy_lanes_from(lanes: int) -> int:
    """The left-most lane a heavy vehicle is placed in (at reset or recycled): the two right-most
    lanes, never the leftmost (keep-right rules for goods vehicles; 0 on a one-lane road)."""
    return 0 if lanes < 2 else max(1, lanes - 2)


def lane_counts(weights: np.ndarray, total: int, capacity: np.ndarray) -> np.ndarray:
    """`total` vehicles split over lanes in proportion to `weights` (largest remainders, right lanes
    first on ties), none over its lane's `capacity`; what does not fit goes to the right-most lanes
    with room."""
    exact = total * weights / weights.sum()
    counts = np.minimum(np.floor(exact).astype(np.int64), capacity)
    order = sorted(range(len(weights)), key=lambda k: (-(exact[k] - np.floor(exact[k])), -k))
    order += sorted(range(len(weights)), reverse=True)  # then any room left, right lanes first
    for k in order:
        if counts.sum() >= total:
            break
        if counts[k] < capacity[k]:
            counts[k] += 1
    while counts.sum() < total and (counts < capacity).any():
        k = int(np.flatnonzero(counts < capacity)[-1])
        counts[k] += min(capacity[k] - counts[k], total - counts.sum())
    return counts


def spawn_spot(
    table: np.ndarray, x: float, length: float, width: float, heavy: bool, lanes: int, lane_width: float
) -> tuple[int, float | None, float, float] | None:
    """Where a body of `length` and `width` (the lateral room it may take) enters near `x` (`table`:
    ArrayRoad.rows_table): the lane (for a heavy vehicle one of heavy_lanes_from's) and position
    within 40 m of `x` with most room (counting every body reaching into the lane, mid-lane-change
    ones too, and vehicles heading into it; right lanes preferred), with the speed of its nearest
    moving vehicle within 100 m and the front-to-front room ahead. None when no place has
    `_SPAWN_CLEARANCE` of room along the lane, SPAWN_BODY_CLEARANCE to every body and leaves its
    follower a _SPAWN_HEADWAY."""
    best = None
    dy_all = np.abs(table[:, 6, None] - lane_width * np.arange(lanes)[None, :])  # (vehicles, lanes)
    for lane_id in range(heavy_lanes_from(lanes) if heavy else 0, lanes):
        dy = dy_all[:, lane_id]
        reaches = dy < (lane_width + table[:, 7]) / 2  # some of the body is inside the lane's lines
        in_lane = (table[:, 1] == lane_id) | (table[:, 2] == lane_id) | reaches
        side = np.maximum(dy - (table[:, 7] + width) / 2, 0.0)  # lateral gap between the bodies
        for cx in x + _SPAWN_OFFSETS:
            d = table[:, 0] - cx
            room_all = np.abs(d) - (table[:, 3] + length) / 2
            room = float(room_all[in_lane].min()) if in_lane.any() else math.inf
            # Keep right: each lane further right counts as _SPAWN_RIGHT_BONUS more room.
            score = room + _SPAWN_RIGHT_BONUS * lane_id - abs(cx - x)
            if room < _SPAWN_CLEARANCE or (best is not None and score <= best[0]):
                continue
            clearance = np.hypot(np.maximum(room_all, 0.0), side)
            if clearance.size and clearance.min() < SPAWN_BODY_CLEARANCE:
                continue
            behind = in_lane & (d < 0)
            if behind.any():
                k = np.flatnonzero(behind)[np.argmax(d[behind])]
                if room_all[k] + length < _SPAWN_HEADWAY * table[k, 4]:
                    continue
            ahead = in_lane & (d >= 0)
            room_ahead = float((room_all + table[:, 3])[ahead].min()) if ahead.any() else math.inf
            moving = in_lane & (table[:, 5] == 0) & (np.abs(d) < 100.0)
            near = float(table[moving, 4][np.argmin(np.abs(d[moving]))]) if moving.any() else None
            best = (score, lane_id, near, room_ahead, cx)
    return None if best is None else best[1:]


def heavy_right_swaps(x: np.ndarray, movable: np.ndarray, eligible: np.ndarray) -> list[tuple[int, int]]:
    """Which placed vehicles swap classes so heavy ones start in the right lanes: for each `movable`
    vehicle (heavy, left of the heavy lanes), in order, the nearest along the road (`x`) of the
    still `eligible` ones (light, in the heavy lanes, not light-only), ties to the earlier one.
    Returns (movable, chosen) index pairs; each chosen vehicle turns heavy, so it is used once."""
    pool = np.flatnonzero(eligible)
    order = pool[np.lexsort((pool, x[pool]))]  # by x, then by index
    xs = x[order]
    n = len(order)
    # Nearest unused position to the left / right of a sorted position (path-compressed skips).
    left = list(range(-1, n - 1))
    right = list(range(1, n + 1))
    used = [False] * n

    def find(links: list[int], k: int) -> int:
        root = k
        while 0 <= root < n and used[root]:
            root = links[root]
        while 0 <= k < n and used[k] and links[k] != root:
            links[k], k = root, links[k]
        return root

    swaps = []
    for m in np.flatnonzero(movable).tolist():
        at = int(np.searchsorted(xs, x[m]))
        lo, hi = find(left, at - 1), find(right, at)
        candidates = [k for k in (lo, hi) if 0 <= k < n]
        if not candidates:
            break  # no light vehicle left in the heavy lanes
        if lo >= 0:  # among equal x on the left, the earliest vehicle is the leftmost sorted one
            while (k := find(left, lo - 1)) >= 0 and xs[k] == xs[lo]:
                lo = k
            candidates = [k for k in (lo, hi) if 0 <= k < n]
        # Ties in distance go to the earlier vehicle (as min() over the placement order would).
        best = min(candidates, key=lambda k: (abs(xs[k] - x[m]), order[k]))
        used[best] = True
        swaps.append((m, int(order[best])))
    return swaps
