"""The array engine's traffic statistics against the object engine's, metric by metric, with tolerances.

    python benchmarks/engine_realism.py [--episodes 50] [--seed 1000]

Both engines simulate the same default episodes (`roguesim stats --episodes N --seed S --engine E`
computes each column); a metric is within tolerance when the two differ by no more than its
allowance (absolute, or relative to the object engine's value). The object engine is the calibrated
reference: its figures are the ones the realism issue's targets were met with.
"""

from __future__ import annotations

import argparse
import math
import time

from roguesim.realism import report
from roguesim.stopping_test import stopping_margins
from roguesim.traffic_stats import simulate

# (label, path into the report, allowance, relative?)
METRICS: tuple[tuple[str, tuple, float, bool], ...] = (
    ("mean speed [m/s]", ("mean_speed",), 0.03, True),
    ("worst 10 s share below 1 m/s", ("worst_window_share_below_1ms",), 0.02, False),
    ("normal speed / desired", ("normal_speed_over_desired",), 0.02, False),
    ("headway > 15 m/s: median [s]", ("normal_headway_above_15ms", "median"), 0.1, False),
    ("headway > 15 m/s: share < 1 s", ("normal_headway_above_15ms", "share_below_1s"), 0.03, False),
    ("normal lane changes / vehicle-km", ("lane_changes", "normal", "per_vehicle_km"), 0.15, True),
    ("normal lane change: median duration [s]", ("lane_changes", "normal_duration_median"), 0.5, False),
    ("normal lateral SD [m]", ("normal_lateral_sd", "median"), 0.02, False),
    ("heavy share in leftmost lane", ("heavy_leftmost_share",), 0.01, False),
    ("crashed vehicles / episode", ("crashes_per_episode",), 0.1, False),
    ("speeding: free-flow mean / limit", ("rogue", "speeding", "free_flow_mean_over_limit"), 0.03, False),
    ("zigzag: lateral SD [m]", ("rogue", "zigzag", "lateral_sd_median"), 0.05, False),
    ("zigzag: p95 lateral accel [m/s2]", ("rogue", "zigzag", "lateral_accel_p95"), 0.2, False),
    ("tailgating: median headway [s]", ("rogue", "tailgating", "headway_median"), 0.1, False),
    ("tailgating: share under 0.5 s", ("rogue", "tailgating", "share_below_0_5s"), 0.05, False),
    ("cut-in: lane changes / vehicle-hour", ("rogue", "cutin", "lane_changes_per_vehicle_hour"), 0.3, True),
)


def _get(rep: dict, path: tuple) -> float:
    value = rep
    for key in path:
        value = value[key]
    return float(value)


def engine_report(engine: str, episodes: int, seed: int) -> tuple[dict, dict, float]:
    """(report, extras, wall seconds) of `episodes` default episodes on `engine`."""
    start = time.perf_counter()
    traj, extra = simulate(episodes, seed, engine=engine)
    extra["stopping_min_margin"] = min(stopping_margins(engine=engine).values())
    rep = report(traj)
    near = rep["near_misses_made_per_vehicle_km"]
    extra["near_miss_ratio"] = near["rogue"] / near["normal"] if near["normal"] else math.inf
    return rep, extra, time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args(argv)
    ref, ref_extra, ref_wall = engine_report("objects", args.episodes, args.seed)
    new, new_extra, new_wall = engine_report("arrays", args.episodes, args.seed)
    print(
        f"{args.episodes} episodes from seed {args.seed}: objects {ref_wall:.0f} s, arrays {new_wall:.0f} s"
    )
    print(f"{'metric':<42} {'objects':>9} {'arrays':>9} {'allowed':>9}  within")
    failed = 0
    for label, path, allowance, relative in METRICS:
        a, b = _get(ref, path), _get(new, path)
        limit = allowance * abs(a) if relative else allowance
        ok = abs(b - a) <= limit
        failed += not ok
        shown = f"{allowance:.0%}" if relative else f"{allowance:g}"
        print(f"{label:<42} {a:9.3f} {b:9.3f} {shown:>9}  {'yes' if ok else 'NO'}")
    info = (
        ("stopping test: least gap [m]", "stopping_min_margin"),
        ("near-misses rogue/normal", "near_miss_ratio"),
    )
    for label, key in info:
        print(f"{label:<42} {ref_extra[key]:9.3f} {new_extra[key]:9.3f} {'(info)':>9}")
    print(f"{len(METRICS) - failed}/{len(METRICS)} metrics within tolerance")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
