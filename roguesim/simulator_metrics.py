"""Realism figures only simulated traffic gives: hard braking, start-up, spawns, lateral accelerations,
cut-in followers, speeds against the limit, heavy vehicles' lanes and collisions (issue 23's targets).

Computed with NumPy from `Trajectories` that carry the applied acceleration and body width
(`traffic_stats.simulate` records them every tick), plus the simulator's crash records and cut-in
events. Definitions (docs/realism.md):
- a hard-braking event is the onset of an applied acceleration at or below the threshold (-8 m/s2:
  at full braking, -7.95 allowing for rounding; -4 m/s2) by a normal vehicle that has not crashed;
- a lane change counts when both lanes are held LANE_CHANGE_HOLD around it (realism.lane_changes);
- a spawn is the first sample of a vehicle that enters after the start; its clearance is the least
  distance from its body to any other body then (headings along the road);
- a cut-in's follower braking is its hardest applied acceleration from the cut-in to 5 s after it;
  its lateral acceleration the peak |d2y/dt2| of the cutter over the next 3.5 s (p95 over cut-ins).
"""

from __future__ import annotations

import numpy as np

from roguesim.realism import (
    CAR_CLASSES,
    HEAVY_CLASSES,
    Trajectories,
    free_flow,
    lane_changes,
    lateral_acceleration,
    leaders,
)

FULL_BRAKING = -7.95  # [m/s2] "at -8 m/s2" (the cars' full braking)
HARD_BRAKING = -4.0  # [m/s2]
STARTUP = 2.0  # [s] the start-up window of the braking target
SHARE_WINDOWS = ((0.0, 10.0), (50.0, 60.0))  # [s] lane shares compared between these
SETTLED = 10.0  # [s] lane changes are counted after this
CUT_IN_FOLLOWER_WINDOW = 5.0  # [s]
CUT_IN_MOVE_WINDOW = 3.5  # [s]
SPAWN_CAUSED = 1.0  # [s] a crash this soon after entering is the spawn's


def _per(count: float, of: float) -> float:
    return float(count / of) if of > 0 else float("nan")


def _quantile(values: np.ndarray, q: float) -> float:
    return float(np.quantile(values, q)) if values.size else float("nan")


def _onsets(t: Trajectories, mask: np.ndarray) -> np.ndarray:
    """Samples where `mask` turns on within a track (or is on at its first sample)."""
    return mask & ~t.shifted(mask, -1, False)


def simulator_metrics(t: Trajectories, collisions: list[dict], cut_ins: list[tuple], lanes: int) -> dict:
    """The figures of issue 23's targets; `collisions` are the env's crash records (with "episode"),
    `cut_ins` (episode, time, cutter id, follower id) tuples."""
    if t.acceleration is None or t.width is None:
        raise ValueError("simulator_metrics needs trajectories with acceleration and width")
    normal = t.behaviour == "normal"
    heavy = np.isin(t.vehicle_class, list(HEAVY_CLASSES))
    cars = np.isin(t.vehicle_class, list(CAR_CLASSES))
    step = np.maximum(t.shifted(t.x, 1, np.nan) - t.x, 0.0)
    km = float(np.nansum(step[normal])) / 1000.0
    ok = ~t.crashed
    out: dict = {"normal_vehicle_km": km}
    for name, threshold in (("full", FULL_BRAKING), ("hard", HARD_BRAKING)):
        events = _onsets(t, ok & (t.acceleration <= threshold)) & normal
        out[f"braking_{name}_events"] = int(events.sum())
    out["braking_full_per_1000_km"] = _per(1000.0 * out["braking_full_events"], km)
    out["braking_hard_per_km"] = _per(out["braking_hard_events"], km)
    early = normal & (t.time < STARTUP)
    out["startup_least_acceleration"] = float(t.acceleration[early].min()) if early.any() else float("nan")
    out.update(_lane_figures(t, normal, heavy, lanes))
    out.update(_lateral_figures(t, t.acceleration, normal, cut_ins))
    out.update(_speed_figures(t, normal & cars))
    out.update(_spawn_figures(t, t.width, collisions))
    out.update(_collision_figures(t, collisions))
    out["least_speed"] = float(t.speed.min()) if len(t) else float("nan")
    return out


def _lane_figures(t: Trajectories, normal: np.ndarray, heavy: np.ndarray, lanes: int) -> dict:
    """Lane changes after SETTLED, lane shares early and late, heavy vehicles' lanes."""
    changes = lane_changes(t)
    settled = normal & (t.time >= SETTLED)
    step = np.maximum(t.shifted(t.x, 1, np.nan) - t.x, 0.0)
    km = float(np.nansum(step[settled])) / 1000.0
    (a0, a1), (b0, b1) = SHARE_WINDOWS
    early, late = (t.time >= a0) & (t.time < a1), (t.time >= b0) & (t.time < b1)
    shares = [
        [float(np.mean(t.lane[w] == k)) if w.any() else float("nan") for k in range(lanes)]
        for w in (early, late)
    ]
    change = np.abs(np.array(shares[0]) - np.array(shares[1]))
    hv = heavy & ~t.crashed
    return {
        "normal_lane_changes_per_km_settled": _per(int(np.sum(changes[settled])), km),
        "lane_shares_early": shares[0],
        "lane_shares_late": shares[1],
        "lane_share_largest_change": float(np.nanmax(change)) if np.isfinite(change).any() else float("nan"),
        "heavy_second_lane_share": float(np.mean(t.lane[hv] == 1))
        if hv.any() and lanes >= 4
        else float("nan"),
    }


def _lateral_figures(t: Trajectories, acc: np.ndarray, normal: np.ndarray, cut_ins: list[tuple]) -> dict:
    """Normal vehicles' lateral acceleration, cut-in moves' and cut-in followers' braking."""
    lat = np.abs(lateral_acceleration(t))
    wrecked = t.crashed | t.shifted(t.crashed, 1, False) | t.shifted(t.crashed, -1, False)
    lat[wrecked] = np.nan
    ln = lat[normal & np.isfinite(lat)]
    out = {
        "normal_lateral_acc_max": float(ln.max()) if ln.size else float("nan"),
        "normal_lateral_acc_p999": _quantile(ln, 0.999),
    }
    key = t.episode.astype(np.int64) * 2**32 + t.vehicle_id.astype(np.int64)
    braking, peaks = [], []
    for episode, time, cutter, follower in cut_ins:
        after = t.time >= time - t.dt / 2
        if follower >= 0:
            rows = (key == episode * 2**32 + follower) & after & (t.time <= time + CUT_IN_FOLLOWER_WINDOW)
            if rows.any():
                braking.append(float(acc[rows].min()))
        rows = (key == episode * 2**32 + cutter) & after & (t.time <= time + CUT_IN_MOVE_WINDOW)
        move = lat[rows]
        move = move[np.isfinite(move)]
        if move.size:
            peaks.append(float(move.max()))
    b = np.array(braking)
    out["cut_in_followers"] = int(b.size)
    out["cut_in_follower_share_below_-4"] = float(np.mean(b < HARD_BRAKING)) if b.size else float("nan")
    out["cut_in_lateral_acc_p95"] = _quantile(np.array(peaks), 0.95)
    return out


def _speed_figures(t: Trajectories, normal_cars: np.ndarray) -> dict:
    """Speeders' whole-time speed and normal cars in free flow against the limit."""
    limit = t.speed_limit
    speeding = (t.behaviour == "speeding") & ~t.crashed
    free = free_flow(t, leaders(t)) & normal_cars & ~t.crashed
    return {
        "speeding_share_above_limit": float(np.mean(t.speed[speeding] > limit))
        if speeding.any()
        else float("nan"),
        "speeding_mean_over_limit": float(np.mean(t.speed[speeding]) / limit)
        if speeding.any()
        else float("nan"),
        "normal_free_flow_share_above_limit": float(np.mean(t.speed[free] > limit))
        if free.any()
        else float("nan"),
    }


def _spawn_figures(t: Trajectories, width: np.ndarray, collisions: list[dict]) -> dict:
    """Clearance of every vehicle entering after the start to every body, and crashes right after."""
    first = t.track_start & (t.frame > 0)
    frame_key = t.episode.astype(np.int64) * 2**32 + t.frame
    order = np.argsort(frame_key, kind="stable")
    sorted_keys = frame_key[order]
    clearances = []
    entered: dict[tuple[int, int], float] = {}
    for k in np.flatnonzero(first):
        lo, hi = (
            np.searchsorted(sorted_keys, frame_key[k]),
            np.searchsorted(sorted_keys, frame_key[k], "right"),
        )
        others = order[lo:hi]
        others = others[others != k]
        if others.size:
            along = np.maximum(np.abs(t.x[others] - t.x[k]) - (t.length[others] + t.length[k]) / 2, 0.0)
            across = np.maximum(np.abs(t.y[others] - t.y[k]) - (width[others] + width[k]) / 2, 0.0)
            clearances.append(float(np.hypot(along, across).min()))
        entered[(int(t.episode[k]), int(t.vehicle_id[k]))] = float(t.time[k])
    c = np.array(clearances)
    caused = sum(
        1
        for r in collisions
        if r["time"] - entered.get((r["episode"], r["vehicle_id"]), -np.inf) <= SPAWN_CAUSED
    )
    return {
        "spawns": int(c.size),
        "spawn_overlaps": int(np.sum(c <= 0.0)),
        "spawn_least_clearance": float(c.min()) if c.size else float("nan"),
        "spawn_caused_crashes": int(caused),
    }


def _collision_figures(t: Trajectories, collisions: list[dict]) -> dict:
    """Collisions (pairs of crash records) per episode, those between two normal vehicles, wrecks' y."""
    episodes = max(1, int(np.unique(t.episode).size))
    by_id = {(r["episode"], r["vehicle_id"]): r for r in collisions}
    pairs = {tuple(sorted((r["vehicle_id"], r["other_id"]))) + (r["episode"],) for r in collisions}
    normal_pairs = sum(
        1
        for a, b, e in pairs
        if all(by_id.get((e, v), {}).get("behaviour") in ("normal", "ego") for v in (a, b))
    )
    return {
        "collisions_per_episode": len(pairs) / episodes,
        "collisions_between_normal_vehicles": int(normal_pairs),
        "wreck_lateral_extent": [float(t.y[t.crashed].min()), float(t.y[t.crashed].max())]
        if t.crashed.any()
        else [],
    }
