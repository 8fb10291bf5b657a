"""The scenario's realism targets, checked against a realism report (met or missed)."""

from __future__ import annotations

import math
from typing import Any

# One checked target: (name, measured value, wanted range as text, met).
TargetRow = tuple[str, float, str, bool]


class _Rows(list):
    """Target rows in the order they are added; a NaN measurement is never met."""

    def add(self, name: str, value: float, wanted: str, ok: bool) -> None:
        self.append((name, value, wanted, bool(ok) if not is_nan(value) else False))


def targets(rep: dict, extra: dict) -> list[TargetRow]:
    """(target, measured value, wanted, met) for the scenario's realism targets."""
    rows = _Rows()
    _traffic_targets(rows, rep, extra)
    _rogue_targets(rows, rep["rogue"], extra)
    _safety_targets(rows, rep)
    if "simulator" in extra:
        _simulator_targets(rows, rep, extra["simulator"], bool(extra.get("rogues", True)))
    return list(rows)


def _simulator_targets(rows: _Rows, rep: dict, m: dict, rogues: bool) -> None:
    """Issue 23's targets on the figures only simulated traffic gives (simulator_metrics)."""
    full, full_max = m["braking_full_per_1000_km"], (5.0 if rogues else 0.5)
    rows.add("braking at -8 m/s2 per 1000 normal veh-km", full, "<= 5 (rogues off: 0.5)", full <= full_max)
    if not rogues:
        hard = m["braking_hard_per_km"]
        rows.add("braking below -4 m/s2 per normal veh-km", hard, "<= 0.005", hard <= 0.005)
    rows.add("spawns overlapping a body", m["spawn_overlaps"], "0", m["spawn_overlaps"] == 0)
    c = m["spawn_least_clearance"]
    rows.add("spawns: least clearance to a body [m]", c, ">= 2", c >= 2.0 or m["spawns"] == 0)
    rows.add("spawn-caused crashes", m["spawn_caused_crashes"], "0", m["spawn_caused_crashes"] == 0)
    if not rogues:
        lc = m["normal_lane_changes_per_km_settled"]
        rows.add("normal lane changes per veh-km after 10 s", lc, "0.15-0.35", 0.15 <= lc <= 0.35)
    a = m["startup_least_acceleration"]
    rows.add("start-up: hardest normal braking in 2 s [m/s2]", a, ">= -3", a >= -3.0)
    d = m["lane_share_largest_change"]
    rows.add("lane shares 0-10 s vs 50-60 s: largest change", d, "<= 0.02", d <= 0.02)
    hw = rep["normal_headway_above_15ms"]
    h05 = hw.get("share_below_0_5s", float("nan"))
    rows.add("normal headway > 15 m/s: share < 0.5 s", h05, "0.01-0.04", 0.01 <= h05 <= 0.04)
    h1 = hw["share_below_1s"]
    rows.add("normal headway > 15 m/s: share < 1 s (issue 23)", h1, "0.12-0.20", 0.12 <= h1 <= 0.20)
    rise = _median_rise(rep)
    rows.add("headway median rise 20-25 -> 25-30 m/s [s]", rise, "<= 0.1", rise <= 0.1)
    if rogues:
        share = m["cut_in_follower_share_below_-4"]
        rows.add("cut-ins: follower brakes below -4 m/s2", share, "<= 0.20", share <= 0.20)
        p95 = m["cut_in_lateral_acc_p95"]
        rows.add("cut-ins: p95 lateral accel [m/s2]", p95, "<= 4", p95 <= 4.0)
    lat_max, lat_p = m["normal_lateral_acc_max"], m["normal_lateral_acc_p999"]
    rows.add("normal lateral accel: max [m/s2]", lat_max, "<= 4", lat_max <= 4.0)
    rows.add("normal lateral accel: p99.9 [m/s2]", lat_p, "<= 2", lat_p <= 2.0)
    if rogues:
        above, mean = m["speeding_share_above_limit"], m["speeding_mean_over_limit"]
        rows.add("speeding: share of time above limit", above, ">= 0.60", above >= 0.60)
        rows.add("speeding: mean speed / limit", mean, ">= 1.10", mean >= 1.10)
    free = m["normal_free_flow_share_above_limit"]
    rows.add("normal cars in free flow: share above limit", free, "0.35-0.55", 0.35 <= free <= 0.55)
    col = m["collisions_per_episode"]
    rows.add("collisions per episode", col, "<= 0.05 (rogues off: 0)", col <= (0.05 if rogues else 0.0))
    nn = m["collisions_between_normal_vehicles"]
    rows.add("collisions between two normal vehicles", nn, "0", nn == 0)
    second = m["heavy_second_lane_share"]
    rows.add("heavy vehicles: share in lane 2 of 4", second, "<= 0.10", is_nan(second) or second <= 0.10)
    rows.add("least speed [m/s]", m["least_speed"], ">= 0", m["least_speed"] >= 0.0)


def _median_rise(rep: dict) -> float:
    """How much the normal cars' median headway rises from the 20-25 to the 25-30 m/s band [s]."""
    bands = {tuple(b["band"]): b["median"] for b in rep.get("headway_medians_by_5ms", [])}
    return float(bands.get((25.0, 30.0), float("nan")) - bands.get((20.0, 25.0), float("nan")))


def _traffic_targets(rows: _Rows, rep: dict, extra: dict) -> None:
    """Normal traffic: headways, stopping, heavy vehicles, lane changes, start-up, lane keeping."""
    hw = rep["normal_headway_above_15ms"]
    rows.add("normal headway > 15 m/s: median [s]", hw["median"], "1.1-1.8", 1.1 <= hw["median"] <= 1.8)
    rows.add(
        "normal headway > 15 m/s: share < 1 s",
        hw["share_below_1s"],
        "0.05-0.35",
        0.05 <= hw["share_below_1s"] <= 0.35,
    )
    if "stopping_min_margin" in extra:
        m = extra["stopping_min_margin"]
        rows.add("stopping test: least gap at rest [m]", m, ">= 1", m >= 1.0)
    rows.add(
        "heavy vehicles: share in leftmost lane",
        rep["heavy_leftmost_share"],
        "0",
        rep["heavy_leftmost_share"] == 0,
    )
    rows.add(
        "heavy vehicles: 99.9th pct speed [m/s]",
        rep["heavy_max_speed"],
        "<= 25",
        rep["heavy_max_speed"] <= 25.01,
    )
    d = rep["lane_changes"]["normal_duration_median"]
    rows.add("normal lane change: median duration [s]", d, "3-8", 3.0 <= d <= 8.0)
    rows.add(
        "start-up: least headway [s]", rep["startup_min_headway"], ">= 1", rep["startup_min_headway"] >= 1.0
    )
    sd = rep["normal_lateral_sd"]["median"]
    rows.add("normal lane keeping: lateral SD [m]", sd, "0.10-0.20", 0.10 <= sd <= 0.20)


def _rogue_targets(rows: _Rows, r: dict, extra: dict) -> None:
    """Each rogue behaviour's signature (only the behaviours present in the traffic)."""
    if "speeding" in r:
        sp = r["speeding"]
        rows.add(
            "speeding: free-flow share above limit",
            sp["free_flow_share_above_limit"],
            ">= 0.80",
            sp["free_flow_share_above_limit"] >= 0.8,
        )
        rows.add(
            "speeding: free-flow mean / limit",
            sp["free_flow_mean_over_limit"],
            ">= 1.15",
            sp["free_flow_mean_over_limit"] >= 1.15,
        )
        rows.add("speeding: heavy speeders", sp["heavy_speeders"], "0", sp["heavy_speeders"] == 0)
    if "zigzag" in r:
        z = r["zigzag"]
        rows.add("zigzag: lateral SD [m]", z["lateral_sd_median"], ">= 0.3", z["lateral_sd_median"] >= 0.3)
        rows.add(
            "zigzag: p95 lateral accel [m/s2]", z["lateral_accel_p95"], "<= 2", z["lateral_accel_p95"] <= 2.0
        )
    if "cutin" in r:
        _cutin_targets(rows, extra)
    if "tailgating" in r:
        t = r["tailgating"]
        rows.add("tailgating: median headway [s]", t["headway_median"], "<= 0.9", t["headway_median"] <= 0.9)
        rows.add(
            "tailgating: share under 0.5 s", t["share_below_0_5s"], ">= 0.10", t["share_below_0_5s"] >= 0.1
        )


def _cutin_targets(rows: _Rows, extra: dict) -> None:
    """Cut-in rate and the share of cut-ins into gaps MOBIL refuses (counted by the simulator)."""
    if "cut_ins" in extra and extra.get("cutin_vehicle_hours"):
        rate = extra["cut_ins"] / extra["cutin_vehicle_hours"]
        rows.add("cut-in: cut-ins per cut-in vehicle-hour", rate, "<= 60", rate <= 60)
    if extra.get("cut_ins"):
        share = extra["cut_ins_mobil_refused"] / extra["cut_ins"]
        rows.add("cut-in: share into gaps MOBIL refuses", share, "1", share == 1.0)


def _safety_targets(rows: _Rows, rep: dict) -> None:
    """Near-misses, crashes, standstill and normal drivers' speed."""
    nm = rep["near_misses_made_per_vehicle_km"]
    if not is_nan(nm["rogue"]):
        ratio = nm["rogue"] / nm["normal"] if nm["normal"] > 0 else float("inf")
        rows.add("near-misses per vehicle-km: rogue / normal", ratio, ">= 5", ratio >= 5)
    rows.add(
        "crashed vehicles per episode",
        rep["crashes_per_episode"],
        "<= 0.2 (rogues off: 0)",
        rep["crashes_per_episode"] <= (0.2 if not is_nan(nm["rogue"]) else 0.0),
    )
    w = rep["worst_window_share_below_1ms"]
    rows.add("worst 10 s: share of vehicles below 1 m/s", w, "<= 0.03", w <= 0.03)
    if "normal_speed_over_desired" in rep:
        v = rep["normal_speed_over_desired"]
        rows.add("normal drivers: mean speed / desired", v, ">= 0.90", v >= 0.9)


def is_nan(value: Any) -> bool:
    """A float NaN (a measurement with no samples)."""
    return isinstance(value, float) and math.isnan(value)
