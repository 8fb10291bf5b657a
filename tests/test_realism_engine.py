"""The array engine's traffic statistics against the retired object engine's last ones, metric by metric.

tests/data/object_engine_stats.json is the object engine's realism report of the same default
episodes (`roguesim stats --episodes 12 --seed 1000 --engine objects --json`, frozen when it was
retired: its "_provenance" says when and at which commit). The object engine was the calibrated
reference: its figures are the ones the realism issue's targets were met with. A metric passes when
the two differ by no more than its allowance (absolute, or relative to the object engine's value);
the metrics issue 23 changed on purpose (the file's "_departures", with the reason for each) must lie
in their new ranges instead.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

FROZEN = Path(__file__).parent / "data" / "object_engine_stats.json"

# (label, path into the report, allowance, relative?)
METRICS: tuple[tuple[str, tuple[str, ...], float, bool], ...] = (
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


def metric(report: dict, path: tuple[str, ...]) -> float:
    """The value at `path` in a realism report."""
    value: Any = report
    for key in path:
        value = value[key]
    return float(value)


def outside_tolerance(reference: dict, measured: dict) -> list[str]:
    """One line per metric of `measured` further from `reference` than its allowance, or, for a
    metric changed on purpose since (the reference's "_departures"), outside its new range."""
    departures = reference.get("_departures", {})
    out = []
    for label, path, allowance, relative in METRICS:
        a, b = metric(reference, path), metric(measured, path)
        if label in departures:
            lo, hi = departures[label]["range"]
            if not lo <= b <= hi:
                out.append(f"{label}: arrays {b:.3f}, outside its new range [{lo:g}, {hi:g}]")
            continue
        limit = allowance * abs(a) if relative else allowance
        if not abs(b - a) <= limit:
            out.append(f"{label}: objects {a:.3f}, arrays {b:.3f}, allowed {limit:.3f}")
    return out


def test_every_departure_names_a_metric_and_says_why():
    departures = json.loads(FROZEN.read_text())["_departures"]
    labels = {label for label, *_ in METRICS}
    for label, entry in departures.items():
        if label.startswith("_"):
            continue
        assert label in labels
        lo, hi = entry["range"]
        assert lo < hi and entry["why"]


def test_the_comparison_fails_a_metric_outside_its_allowance():
    reference = json.loads(FROZEN.read_text())
    # The object engine's own figures, with the departures at values inside their new ranges.
    moved = json.loads(FROZEN.read_text())
    moved["normal_headway_above_15ms"]["median"] = 1.58
    moved["lane_changes"]["normal"]["per_vehicle_km"] = 0.26
    moved["rogue"]["cutin"]["lane_changes_per_vehicle_hour"] = 69.0
    assert outside_tolerance(reference, moved) == []
    moved["normal_lateral_sd"]["median"] += 0.03  # against an allowance of 0.02
    moved["rogue"]["tailgating"]["headway_median"] += 0.09  # within 0.1
    moved["lane_changes"]["normal"]["per_vehicle_km"] = 0.5  # a departure: outside its new range
    assert [line.split(":")[0] for line in outside_tolerance(reference, moved)] == [
        "normal lane changes / vehicle-km",
        "normal lateral SD [m]",
    ]
    assert outside_tolerance(reference, reference) != []  # the object engine's lane changes departed


@pytest.mark.slow
def test_array_engine_statistics_match_the_object_engines_frozen_ones():
    reference = json.loads(FROZEN.read_text())
    command = reference["_provenance"]["command"].split()
    assert command[:2] == ["roguesim", "stats"] and command[-3:] == ["--engine", "objects", "--json"]
    args = [*command[2:-3], "--json"]  # the same episodes, on the only engine there is now
    done = subprocess.run(
        [sys.executable, "-m", "roguesim", "stats", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "SDL_AUDIODRIVER": "dummy"},
        check=False,
    )
    assert done.returncode == 0, done.stderr
    measured = json.loads(done.stdout)
    assert measured["episodes"] == reference["episodes"] and measured["samples"] > 0
    assert outside_tolerance(reference, measured) == []
