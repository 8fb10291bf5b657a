"""The realism report as aligned text tables or as strict JSON."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from roguesim.realism_targets import TargetRow, is_nan


def _f(value: Any, digits: int = 2) -> str:
    """A table cell: '-' for a missing value, yes/no, an integer, or `digits` decimals."""
    if value is None or is_nan(value):
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{float(value):.{digits}f}"


def format_report(rep: dict, title: str, target_rows: list[TargetRow] | None = None) -> str:
    """The report as aligned text tables."""
    lines = [title, ""]
    lines.append(
        f"{rep['vehicles']} vehicles, {_f(rep['vehicle_km'], 1)} vehicle-km, "
        f"{_f(rep['vehicle_hours'], 2)} vehicle-hours; speed limit {_f(rep['speed_limit'], 1)} m/s; "
        f"mean speed {_f(rep['mean_speed'], 1)} m/s"
    )
    lines += ["", "speeds over time (10 s windows)", f"  {'from [s]':>8} {'mean [m/s]':>10} {'< 1 m/s':>8}"]
    for w in rep["speed_over_time"]:
        lines.append(f"  {w['start']:8.0f} {_f(w['mean_speed'], 1):>10} {_f(w['share_below_1ms'], 3):>8}")
    lines.append(f"  worst 10 s of any episode: {_f(rep['worst_window_share_below_1ms'], 3)} below 1 m/s")
    if "normal_speed_over_desired" in rep:
        lines.append(
            f"  normal drivers' mean speed / desired speed: {_f(rep['normal_speed_over_desired'], 3)}"
        )
    lines += [
        "",
        "time headways of normal cars (front to front) by speed band",
        f"  {'band [m/s]':>10} {'samples':>8} {'median':>7} {'< 1 s':>6} {'< 0.5 s':>7}",
    ]
    for b in rep["headways_normal_cars"]:
        lo, hi = b["band"]
        band = f"{lo:g}-{hi:g}" if hi is not None else f">= {lo:g}"
        lines.append(
            f"  {band:>10} {b['samples']:8d} {_f(b['median']):>7} {_f(b['share_below_1s']):>6} "
            f"{_f(b['share_below_0_5s']):>7}"
        )
    lc = rep["lane_changes"]
    lines += [
        "",
        "lane changes",
        f"  all: {_f(lc['all']['per_vehicle_km'], 3)} per vehicle-km, {_f(lc['all']['per_vehicle_hour'], 1)} "
        f"per vehicle-hour; normal: {_f(lc['normal']['per_vehicle_km'], 3)} per vehicle-km, median "
        f"lateral move {_f(lc['normal_duration_median'], 1)} s",
    ]
    lines += ["", "lane use (share of time; lane 0 = leftmost)"]
    for group, use in rep["lane_use"].items():
        lines.append(f"  {group:>6}: " + "  ".join(f"{lane}: {_f(share)}" for lane, share in use.items()))
    lines.append(f"  heavy vehicles' 99.9th percentile speed: {_f(rep['heavy_max_speed'], 1)} m/s")
    sd = rep["normal_lateral_sd"]
    lines += [
        "",
        f"lane keeping: lateral SD median {_f(sd['median'], 3)} m over {sd['stays']} stays",
        f"start-up: least time headway {_f(rep['startup_min_headway'])} s",
    ]
    lines += [
        "",
        "crashes and near-misses (TTC < 1.5 s) by behaviour",
        f"  {'behaviour':>10} {'vehicles':>8} {'veh-km':>8} {'crashes':>7} {'/veh-h':>7} "
        f"{'near-misses made':>16} {'/veh-km':>8} {'involved /veh-km':>16}",
    ]
    for b, v in rep["by_behaviour"].items():
        lines.append(
            f"  {b:>10} {v['vehicles']:8d} {_f(v['vehicle_km'], 1):>8} {v['crashes']['count']:7d} "
            f"{_f(v['crashes']['per_vehicle_hour'], 3):>7} {v['near_misses_made']['count']:16d} "
            f"{_f(v['near_misses_made']['per_vehicle_km'], 3):>8} "
            f"{_f(v['near_misses_involved']['per_vehicle_km'], 3):>16}"
        )
    lines.append(f"  crashed vehicles per episode: {_f(rep['crashes_per_episode'], 3)}")
    lines += [
        "",
        "surrogate safety measures while following (share of following samples)",
        f"  {'drivers':>10} {'samples':>9} {'TTC<1.5s':>9} {'DRAC>3.35':>10} {'DRAC p99':>9} "
        f"{'PET<1s':>8} {'PET median':>10}",
    ]
    for who, m in rep["surrogate"].items():
        if m is not None:
            lines.append(
                f"  {who:>10} {m['following_samples']:9d} {_f(m['ttc_below_1.5s'], 4):>9} "
                f"{_f(m['drac_above_critical'], 4):>10} {_f(m['drac_p99'], 2):>9} "
                f"{_f(m['pet_below_1s'], 4):>8} {_f(m['pet_median'], 2):>10}"
            )
    if rep["rogue"]:
        lines += ["", "rogue signatures"]
        for name, sig in rep["rogue"].items():
            lines.append(f"  {name}: " + ", ".join(f"{k} {_f(v, 3)}" for k, v in sig.items()))
    if target_rows:
        lines += ["", "targets", f"  {'target':<44} {'measured':>9} {'wanted':>22}  met"]
        for name, value, wanted, ok in target_rows:
            lines.append(f"  {name:<44} {_f(value, 3):>9} {wanted:>22}  {'met' if ok else 'MISSED'}")
    return "\n".join(lines)


def report_json(rep: dict, extra: dict, target_rows: list[TargetRow] | None = None) -> str:
    """The report, the simulator's extra counts and the targets (if any) as indented JSON (NaN: null)."""
    out = dict(rep, extra=extra)
    if target_rows is not None:
        out["targets"] = [{"target": n, "measured": v, "wanted": w, "met": ok} for n, v, w, ok in target_rows]
    return json.dumps(out, indent=1, default=_plain)


def _plain(value: Any) -> Any:
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    number = float(value)
    return None if math.isnan(number) or math.isinf(number) else number
