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
    return list(rows)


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
