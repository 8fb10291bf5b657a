"""Realism metrics of highway traffic (speeds, headways, lane changes, lateral noise, conflicts, rogues).

Computed with NumPy from a `Trajectories` table, the same way for simulated episodes and NGSIM files:
one row per vehicle and sample, the vehicle centre in the road frame (x along the road, y across it).
Definitions (used in the report and docs/realism.md):
- time headway: front-to-front time to the leader in the same lane, (gap + leader length) / speed;
- time to collision (TTC): bumper gap / closing speed, only while closing; a near-miss is one entry of
  a follower-leader pair into TTC < 1.5 s. It is "made" by the follower (closing in), or by the
  leader when that one entered the lane less than 3 s before (a cut-in); "involved" counts both;
- free flow: no leader within a 4 s time headway;
- lane keeping: samples of a stay in one lane, 2 s away from its lane changes, in stays of >= 6 s;
  lateral SD is the SD of y within each stay (median over stays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roguesim.predictor.conflict_criterion import DRAC_CRITICAL, TTC_MAX, drac, gap_and_ttc, pet

NEAR_MISS_TTC = TTC_MAX  # [s] the conflict criterion's (predictor.conflict_criterion)
FREE_FLOW_HEADWAY = 4.0  # [s]
HEADWAY_BANDS = ((0.0, 5.0), (5.0, 15.0), (15.0, 25.0), (25.0, np.inf))  # [m/s]
LANE_KEEP_TRIM = 2.0  # [s] left out on both sides of a lane change
LANE_KEEP_MIN = 6.0  # [s] shortest stay in a lane counted for lateral SD
LANE_CHANGE_HOLD = 1.0  # [s] a lane change counts when both lanes are held this long around it
CUT_IN_WINDOW = 3.0  # [s] a leader that entered the lane this recently made the conflict
LATERAL_MOVE_SPEED = 0.3  # [m/s] lateral speed that counts as moving across lanes
HEAVY_CLASSES = frozenset({"truck", "heavy_truck"})  # over 3.5 t
CAR_CLASSES = frozenset({"small_car", "car", "suv", "van", "auto"})


@dataclass
class Trajectories:
    """Samples of many vehicles; `episode` separates runs (vehicle ids repeat across episodes)."""

    dt: float  # [s] sample period
    speed_limit: float  # [m/s]
    episode: np.ndarray  # int
    time: np.ndarray  # [s]
    vehicle_id: np.ndarray  # int
    x: np.ndarray  # [m] centre, along the road
    y: np.ndarray  # [m] centre, across the road
    speed: np.ndarray  # [m/s]
    lane: np.ndarray  # int, 0 = leftmost
    length: np.ndarray  # [m]
    vehicle_class: np.ndarray  # str
    behaviour: np.ndarray  # str ("normal", a rogue behaviour, "ego"; NGSIM: "ngsim")
    crashed: np.ndarray  # bool
    desired_speed: np.ndarray | None = None  # [m/s], when the source knows it
    acceleration: np.ndarray | None = None  # [m/s2] applied command, simulated traffic only
    width: np.ndarray | None = None  # [m] body width, simulated traffic only

    def __post_init__(self) -> None:
        order = np.lexsort((self.time, self.vehicle_id, self.episode))
        for name in (
            "episode",
            "time",
            "vehicle_id",
            "x",
            "y",
            "speed",
            "lane",
            "length",
            "vehicle_class",
            "behaviour",
            "crashed",
            "desired_speed",
            "acceleration",
            "width",
        ):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, np.asarray(value)[order])
        self.frame = np.rint(self.time / self.dt).astype(np.int64)
        same = (np.diff(self.episode) == 0) & (np.diff(self.vehicle_id) == 0) & (np.diff(self.frame) == 1)
        self.track_start = np.concatenate([[True], ~same])  # first sample of each continuous track
        self.track = np.cumsum(self.track_start) - 1

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def shifted(self, values: np.ndarray, k: int, fill) -> np.ndarray:
        """values k samples later (k < 0: earlier) in the same track, `fill` where there is none."""
        out = np.full(values.shape, fill, dtype=np.result_type(values, np.asarray(fill)))
        n = len(values)
        if abs(k) >= n:
            return out
        if k > 0:
            ok = self.track[k:] == self.track[:-k]
            out[:-k][ok] = values[k:][ok]
        elif k < 0:
            ok = self.track[:k] == self.track[-k:]
            out[-k:][ok] = values[:k][ok]
        else:
            out[:] = values
        return out


@dataclass
class Leaders:
    """Per sample: the leader in the same lane (row index, -1 when none), bumper gap and headways."""

    row: np.ndarray
    gap: np.ndarray  # [m] bumper to bumper
    headway: np.ndarray  # [s] front to front
    ttc: np.ndarray  # [s], inf when not closing
    drac: np.ndarray  # [m/s^2] deceleration rate to avoid a crash, 0 when not closing
    pet: np.ndarray  # [s] post-encroachment time (gap / own speed), inf without a leader


def leaders(t: Trajectories) -> Leaders:
    """The nearest vehicle ahead in the same lane at the same sample, for every sample."""
    n = len(t)
    order = np.lexsort((t.x, t.lane, t.frame, t.episode))
    same = (
        (t.episode[order][1:] == t.episode[order][:-1])
        & (t.frame[order][1:] == t.frame[order][:-1])
        & (t.lane[order][1:] == t.lane[order][:-1])
    )
    row = np.full(n, -1, dtype=np.int64)
    row[order[:-1][same]] = order[1:][same]
    has = row >= 0
    lead = np.where(has, row, 0)
    gap, ttc = gap_and_ttc(t.x, t.length, t.speed, t.x[lead], t.length[lead], t.speed[lead])
    gap = np.where(has, gap, np.inf)
    ttc = np.where(has, ttc, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        headway = np.where(has & (t.speed > 0.1), (gap + t.length[lead]) / np.maximum(t.speed, 0.1), np.inf)
    rate = np.where(has, drac(gap, t.speed - t.speed[lead]), 0.0)
    encroach = np.where(has, pet(gap, t.speed), np.inf)
    return Leaders(row=row, gap=gap, headway=headway, ttc=ttc, drac=rate, pet=encroach)


def free_flow(t: Trajectories, lead: Leaders) -> np.ndarray:
    """Rows with no leader within a FREE_FLOW_HEADWAY time gap (and at least 50 m)."""
    return lead.gap > np.maximum(FREE_FLOW_HEADWAY * t.speed, 50.0)


def _share(mask: np.ndarray, of: np.ndarray | None = None) -> float:
    of = np.ones(mask.shape, bool) if of is None else of
    total = int(of.sum())
    return float((mask & of).sum() / total) if total else float("nan")


def _median(values: np.ndarray) -> float:
    return float(np.median(values)) if values.size else float("nan")


def lane_changes(t: Trajectories) -> np.ndarray:
    """Rows where a lane change completes: the lane differs from the previous sample and both lanes
    are held `LANE_CHANGE_HOLD` around it (filters flicker at a lane line)."""
    k = max(1, int(round(LANE_CHANGE_HOLD / t.dt)))
    prev = t.shifted(t.lane, -1, -99)
    changed = (prev != t.lane) & (prev != -99)
    before = t.shifted(t.lane, -k, -99)
    after = t.shifted(t.lane, k - 1, -99)
    return changed & (before == prev) & (after == t.lane)


def lane_stays(t: Trajectories) -> tuple[np.ndarray, np.ndarray]:
    """(stay id per row, lane-keeping mask): stays are runs in one lane; the mask keeps rows
    `LANE_KEEP_TRIM` away from lane changes in stays of at least `LANE_KEEP_MIN` after trimming."""
    prev = t.shifted(t.lane, -1, -99)
    new = t.track_start | (prev != t.lane)
    stay = np.cumsum(new) - 1
    start_row = np.flatnonzero(new)
    count = np.bincount(stay)
    pos = np.arange(len(t)) - start_row[stay]  # sample index within the stay
    trim = int(round(LANE_KEEP_TRIM / t.dt))
    # Trim only at lane changes, not where a track begins or ends.
    begins_at_change = ~t.track_start[start_row]
    end_row = start_row + count - 1
    nxt = t.shifted(t.lane, 1, -99)
    ends_at_change = (nxt[end_row] != -99) & (nxt[end_row] != t.lane[end_row])
    lo = np.where(begins_at_change, trim, 0)[stay]
    hi = (count - np.where(ends_at_change, trim, 0))[stay]
    keep = (pos >= lo) & (pos < hi)
    kept = np.bincount(stay, weights=keep, minlength=len(count))
    keep &= kept[stay] * t.dt >= LANE_KEEP_MIN
    return stay, keep


def lateral_sd(t: Trajectories, rows: np.ndarray) -> np.ndarray:
    """SD of y within each lane-keeping stay, for stays whose rows are selected by `rows`."""
    stay, keep = lane_stays(t)
    sel = keep & rows
    if not sel.any():
        return np.zeros(0)
    ids, inv = np.unique(stay[sel], return_inverse=True)
    n = np.bincount(inv)
    mean = np.bincount(inv, weights=t.y[sel]) / n
    var = np.bincount(inv, weights=(t.y[sel] - mean[inv]) ** 2) / n
    return np.sqrt(var)


def lateral_acceleration(t: Trajectories) -> np.ndarray:
    """Second difference of y [m/s2] (NaN at track ends); NGSIM data is smoothed first by the caller."""
    before, after = t.shifted(t.y, -1, np.nan), t.shifted(t.y, 1, np.nan)
    return (after - 2 * t.y + before) / t.dt**2


def lane_change_durations(t: Trajectories, changes: np.ndarray) -> np.ndarray:
    """Per completed lane change: how long the lateral speed (central difference over 1 s) stays
    above LATERAL_MOVE_SPEED around the lane-line crossing [s]."""
    k = max(1, int(round(0.5 / t.dt)))
    vy = (t.shifted(t.y, k, np.nan) - t.shifted(t.y, -k, np.nan)) / (2 * k * t.dt)
    moving = np.abs(vy) > LATERAL_MOVE_SPEED
    start = moving & ~(t.shifted(moving.astype(np.int8), -1, 0).astype(bool))
    run = np.cumsum(start)
    length = np.bincount(run, weights=moving)
    rows = np.flatnonzero(changes & moving)
    return length[run[rows]] * t.dt


def startup_headway(t: Trajectories, lead: Leaders) -> float:
    """The shortest front-to-front time headway at the first sample of each episode [s]."""
    first = np.zeros(len(t), dtype=bool)
    for e in np.unique(t.episode):
        sel = t.episode == e
        first |= sel & (t.frame == t.frame[sel].min())
    h = lead.headway[first & np.isfinite(lead.headway)]
    return float(h.min()) if h.size else float("nan")


def _near_miss_events(t: Trajectories, lead: Leaders) -> np.ndarray:
    """Per row: 1 where a follower-leader pair enters TTC < NEAR_MISS_TTC (counted at the follower)."""
    flag = lead.ttc < NEAR_MISS_TTC
    rows = np.flatnonzero(flag)
    events = np.zeros(len(t), dtype=bool)
    if rows.size == 0:
        return events
    pair_lead = t.vehicle_id[lead.row[rows]]
    order = np.lexsort((t.frame[rows], pair_lead, t.vehicle_id[rows], t.episode[rows]))
    r = rows[order]
    pl = pair_lead[order]
    cont = np.zeros(r.size, dtype=bool)
    cont[1:] = (
        (t.episode[r][1:] == t.episode[r][:-1])
        & (t.vehicle_id[r][1:] == t.vehicle_id[r][:-1])
        & (pl[1:] == pl[:-1])
        & (t.frame[r][1:] - t.frame[r][:-1] <= 1)
    )
    events[r[~cont]] = True
    return events


def _per(values: float, denominator: float) -> float:
    return float(values / denominator) if denominator > 0 else float("nan")


def _group_rates(t: Trajectories, rows: np.ndarray, counts: np.ndarray) -> dict:
    km = float(t.speed[rows].sum() * t.dt / 1000.0)
    hours = float(rows.sum() * t.dt / 3600.0)
    c = float(counts[rows].sum())
    return {"count": int(c), "per_vehicle_km": _per(c, km), "per_vehicle_hour": _per(c, hours)}


@dataclass(frozen=True)
class _Groups:
    """Row masks the report's sections share."""

    road: np.ndarray  # traffic (not the driven ego)
    normal: np.ndarray  # normal drivers (and NGSIM's)
    cars: np.ndarray
    heavy: np.ndarray
    moving: np.ndarray  # not crashed


def report(t: Trajectories, window: float = 10.0) -> dict:
    """Every realism metric of `t`, as a nested dict of plain numbers (NaN where undefined)."""
    lead = leaders(t)
    g = _Groups(
        road=t.behaviour != "ego",  # the driven ego is not part of the traffic's statistics
        normal=(t.behaviour == np.array(["normal", "ngsim"])[:, None]).any(axis=0),
        cars=np.isin(t.vehicle_class, list(CAR_CLASSES)),
        heavy=np.isin(t.vehicle_class, list(HEAVY_CLASSES)),
        moving=~t.crashed,
    )
    out: dict = {
        "samples": len(t),
        "vehicles": int(len(np.unique(np.stack([t.episode, t.vehicle_id]), axis=1).T)) if len(t) else 0,
        "episodes": int(len(np.unique(t.episode))),
        "vehicle_km": float(t.speed[g.road].sum() * t.dt / 1000.0),
        "vehicle_hours": float(g.road.sum() * t.dt / 3600.0),
        "speed_limit": t.speed_limit,
    }
    out.update(_speed_metrics(t, g, window))
    out.update(_headway_metrics(t, g, lead))
    changes = lane_changes(t)
    out.update(_lane_metrics(t, g, lead, changes))
    out.update(_safety_metrics(t, g, lead, out["episodes"]))
    out["rogue"] = _rogue_signatures(t, lead, changes)
    return out


def _speed_metrics(t: Trajectories, g: _Groups, window: float) -> dict:
    """Speeds over time, in windows of `window` seconds, and against the desired speed."""
    win = np.floor(t.time / window).astype(np.int64)
    windows = []
    for w in np.unique(win):
        sel = (win == w) & g.road
        windows.append(
            {
                "start": float(w * window),
                "mean_speed": float(t.speed[sel].mean()),
                "share_below_1ms": _share(t.speed[sel] < 1.0),
            }
        )
    out: dict = {"speed_over_time": windows}
    per_episode_window = []
    for e in np.unique(t.episode):
        for w in np.unique(win[t.episode == e]):
            sel = (win == w) & (t.episode == e) & g.road
            per_episode_window.append(_share(t.speed[sel] < 1.0))
    out["worst_window_share_below_1ms"] = (
        float(max(per_episode_window)) if per_episode_window else float("nan")
    )
    out["mean_speed"] = float(t.speed[g.road].mean()) if g.road.any() else float("nan")
    if t.desired_speed is not None:
        sel = g.normal & g.moving & np.isfinite(t.desired_speed) & (t.desired_speed > 0)
        out["normal_speed_over_desired"] = float(np.mean(t.speed[sel] / t.desired_speed[sel]))
    return out


def _headway_metrics(t: Trajectories, g: _Groups, lead: Leaders) -> dict:
    """Time headways of normal cars by speed band, and above 15 m/s."""
    bands = []
    valid = np.isfinite(lead.headway) & g.moving
    for lo, hi in HEADWAY_BANDS:
        band = valid & (t.speed >= lo) & (t.speed < hi)
        h = lead.headway[band & g.normal & g.cars]
        bands.append(
            {
                "band": [lo, hi if np.isfinite(hi) else None],
                "samples": int(h.size),
                "median": _median(h),
                "share_below_1s": _share(h < 1.0) if h.size else float("nan"),
                "share_below_0_5s": _share(h < 0.5) if h.size else float("nan"),
            }
        )
    fast_normal = valid & (t.speed >= 15.0) & g.normal & g.cars
    by_5 = []  # does the median rise with speed? (real traffic: it falls)
    for lo in (20.0, 25.0):
        h = lead.headway[valid & (t.speed >= lo) & (t.speed < lo + 5.0) & g.normal & g.cars]
        by_5.append({"band": [lo, lo + 5.0], "samples": int(h.size), "median": _median(h)})
    return {
        "headways_normal_cars": bands,
        "normal_headway_above_15ms": {
            "median": _median(lead.headway[fast_normal]),
            "share_below_1s": _share(lead.headway[fast_normal] < 1.0),
            "share_below_0_5s": _share(lead.headway[fast_normal] < 0.5),
        },
        "headway_medians_by_5ms": by_5,
    }


def _lane_metrics(t: Trajectories, g: _Groups, lead: Leaders, changes: np.ndarray) -> dict:
    """Lane changes, start-up headway, lane use by class, heavy vehicles' lanes and speed, lateral noise."""
    road, normal, heavy = g.road, g.normal, g.heavy
    durations = lane_change_durations(t, changes & road & normal)
    out: dict = {
        "lane_changes": {
            "all": _group_rates(t, road, changes),
            "normal": _group_rates(t, road & normal, changes),
            "normal_duration_median": _median(durations),
        },
        "startup_min_headway": startup_headway(t, lead),
    }
    lanes = np.unique(t.lane[road])
    use = {}
    for group, sel in (("cars", road & g.cars), ("heavy", road & heavy), ("all", road)):
        if sel.any():
            use[group] = {int(lane): _share(t.lane[sel] == lane) for lane in lanes}
    out["lane_use"] = use
    out["heavy_leftmost_share"] = _share(t.lane == lanes.min(), road & heavy) if heavy.any() else float("nan")
    out["heavy_max_speed"] = float(np.quantile(t.speed[road & heavy], 0.999)) if heavy.any() else float("nan")
    # Lateral noise in lane keeping.
    sd = lateral_sd(t, road & normal & g.moving)
    out["normal_lateral_sd"] = {"median": _median(sd), "stays": int(sd.size)}
    return out


def _safety_metrics(t: Trajectories, g: _Groups, lead: Leaders, episodes: int) -> dict:
    """Crashes and near-misses by behaviour; near-misses made by rogue and normal drivers."""
    road, normal = g.road, g.normal
    was = t.shifted(t.crashed.astype(np.int8), -1, 0).astype(bool)
    crashes = t.crashed & ~was & ~t.track_start
    near = _near_miss_events(t, lead)
    rows = np.flatnonzero(near)
    leader_rows = lead.row[rows]
    k = int(round(CUT_IN_WINDOW / t.dt))
    entered = t.shifted(t.lane, -k, -99)[leader_rows] != t.lane[leader_rows]
    made = np.zeros(len(t), dtype=np.int64)
    np.add.at(made, np.where(entered, leader_rows, rows), 1)
    involved = near.astype(np.int64)
    np.add.at(involved, leader_rows, 1)
    by = {}
    for b in sorted(set(np.unique(t.behaviour).tolist())):
        sel = t.behaviour == b
        by[b] = {
            "vehicles": int(len(np.unique(t.vehicle_id[sel] + 10**7 * t.episode[sel]))),
            "vehicle_km": float(t.speed[sel].sum() * t.dt / 1000.0),
            "crashes": _group_rates(t, sel, crashes),
            "near_misses_made": _group_rates(t, sel, made),
            "near_misses_involved": _group_rates(t, sel, involved),
        }
    rogue = road & ~normal
    return {
        "by_behaviour": by,
        "near_misses_made_per_vehicle_km": {
            "normal": _group_rates(t, road & normal, made)["per_vehicle_km"],
            "rogue": _group_rates(t, rogue, made)["per_vehicle_km"] if rogue.any() else float("nan"),
        },
        "crashes_per_episode": _per(float(crashes[road].sum()), episodes),
        "surrogate": {
            "normal": _surrogate(t, lead, road & normal),
            "rogue": _surrogate(t, lead, rogue) if rogue.any() else None,
        },
    }


def _surrogate(t: Trajectories, lead: Leaders, rows: np.ndarray) -> dict:
    """Surrogate safety measures beside TTC over the following samples of `rows`: DRAC and PET."""
    following = rows & (lead.row >= 0)
    n = int(following.sum())
    rate, encroach, ttc = lead.drac[following], lead.pet[following], lead.ttc[following]
    return {
        "following_samples": n,
        "ttc_below_1.5s": _share(ttc < TTC_MAX) if n else float("nan"),
        "drac_above_critical": _share(rate > DRAC_CRITICAL) if n else float("nan"),
        "drac_p99": float(np.percentile(rate, 99)) if n else float("nan"),
        "pet_below_1s": _share(encroach < 1.0) if n else float("nan"),
        "pet_median": _median(encroach),
    }


def _rogue_signatures(t: Trajectories, lead: Leaders, changes: np.ndarray) -> dict:
    out = {}
    moving = ~t.crashed
    s = (t.behaviour == "speeding") & moving
    if s.any():
        free = s & free_flow(t, lead)
        out["speeding"] = {
            "free_flow_share_above_limit": _share(t.speed[free] > t.speed_limit),
            "free_flow_mean_over_limit": float(t.speed[free].mean() / t.speed_limit)
            if free.any()
            else np.nan,
            "heavy_speeders": int(
                len(np.unique(t.vehicle_id[s & np.isin(t.vehicle_class, list(HEAVY_CLASSES))]))
            ),
        }
    z = (t.behaviour == "zigzag") & moving
    if z.any():
        stay, keep = lane_stays(t)
        acc = np.abs(lateral_acceleration(t))
        sel = z & keep & np.isfinite(acc)
        out["zigzag"] = {
            "lateral_sd_median": _median(lateral_sd(t, z)),
            "lateral_accel_p95": float(np.quantile(acc[sel], 0.95)) if sel.any() else float("nan"),
        }
    c = (t.behaviour == "cutin") & moving
    if c.any():
        out["cutin"] = {"lane_changes_per_vehicle_hour": _group_rates(t, c, changes)["per_vehicle_hour"]}
    g = (t.behaviour == "tailgating") & moving & (t.speed >= 15.0) & np.isfinite(lead.headway)
    if g.any():
        out["tailgating"] = {
            "headway_median": _median(lead.headway[g]),
            "share_below_0_5s": _share(lead.headway[g] < 0.5),
        }
    return out
