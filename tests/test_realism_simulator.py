"""The simulator-only realism figures (roguesim.simulator_metrics) on small hand-made trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.realism import Trajectories
from roguesim.realism_targets import targets
from roguesim.simulator_metrics import simulator_metrics

DT = 0.05


def tracks(rows: list[dict]) -> Trajectories:
    """Trajectories from per-vehicle tracks: each a dict of arrays (x, y, speed, acc) plus scalars."""
    cols: dict[str, list] = {
        k: [] for k in ("episode", "time", "id", "x", "y", "v", "lane", "acc", "cls", "beh")
    }
    for r in rows:
        n = len(r["x"])
        start = r.get("start", 0)
        cols["episode"] += [0] * n
        cols["time"] += list(DT * (start + np.arange(n)))
        cols["id"] += [r["id"]] * n
        cols["x"] += list(r["x"])
        cols["y"] += list(r.get("y", np.zeros(n)))
        cols["v"] += list(r.get("v", np.full(n, 25.0)))
        cols["lane"] += list(np.rint(np.asarray(r.get("y", np.zeros(n))) / 4.0).astype(int))
        cols["acc"] += list(r.get("acc", np.zeros(n)))
        cols["cls"] += [r.get("cls", "car")] * n
        cols["beh"] += [r.get("beh", "normal")] * n
    m = len(cols["x"])
    return Trajectories(
        dt=DT,
        speed_limit=30.0,
        episode=np.array(cols["episode"]),
        time=np.array(cols["time"]),
        vehicle_id=np.array(cols["id"]),
        x=np.array(cols["x"], float),
        y=np.array(cols["y"], float),
        speed=np.array(cols["v"], float),
        lane=np.array(cols["lane"]),
        length=np.full(m, 5.0),
        vehicle_class=np.array(cols["cls"]),
        behaviour=np.array(cols["beh"]),
        crashed=np.zeros(m, bool),
        acceleration=np.array(cols["acc"], float),
        width=np.full(m, 2.0),
    )


def straight(vid: int, x0: float, n: int = 400, **kw) -> dict:
    return {"id": vid, "x": x0 + 25.0 * DT * np.arange(n), **kw}


def test_braking_events_are_onsets_per_normal_kilometre() -> None:
    acc = np.zeros(400)
    acc[100:110] = -8.0  # one event of 10 samples
    acc[200:205] = -5.0  # one hard event, not full braking
    acc[300:302] = -8.0  # a second full-braking event
    t = tracks([straight(1, 0.0, acc=acc), straight(2, 500.0)])
    m = simulator_metrics(t, [], [], 4)
    assert m["braking_full_events"] == 2 and m["braking_hard_events"] == 3
    km = 2 * 25.0 * DT * 399 / 1000.0
    assert m["normal_vehicle_km"] == pytest.approx(km)
    assert m["braking_full_per_1000_km"] == pytest.approx(2000.0 / km)


def test_a_swerve_shows_in_the_lateral_acceleration_and_spawn_clearance() -> None:
    y = np.sin(np.sqrt(3.0) * DT * np.arange(400))  # a weave of 1 m at 3 m/s2 peak
    # A vehicle entering at t = 5 s, 1 m behind the first one's rear bumper in its lane.
    first_x = 25.0 * DT * 100
    t = tracks(
        [straight(1, 0.0, y=y), {"id": 2, "x": first_x - 6.0 + 25.0 * DT * np.arange(100), "start": 100}]
    )
    m = simulator_metrics(t, [], [], 4)
    assert m["normal_lateral_acc_max"] == pytest.approx(3.0, abs=0.01)
    assert 2.9 < m["normal_lateral_acc_p999"] <= m["normal_lateral_acc_max"]
    assert m["spawns"] == 1 and m["spawn_least_clearance"] == pytest.approx(1.0)
    assert m["spawn_overlaps"] == 0


def test_the_targets_table_says_missed_plainly() -> None:
    acc = np.zeros(400)
    acc[10] = -8.0  # hard braking at start-up
    t = tracks([straight(1, 0.0, acc=acc), straight(2, 300.0)])
    m = simulator_metrics(t, [], [], 4)
    rep = {
        "normal_headway_above_15ms": {"median": 1.5, "share_below_1s": 0.15, "share_below_0_5s": 0.02},
        "headway_medians_by_5ms": [
            {"band": [20.0, 25.0], "median": 1.5},
            {"band": [25.0, 30.0], "median": 1.8},
        ],
    }
    rows = {name: ok for name, _, _, ok in targets_only(rep, m)}
    assert rows["start-up: hardest normal braking in 2 s [m/s2]"] is False
    assert rows["headway median rise 20-25 -> 25-30 m/s [s]"] is False  # rises 0.3 s
    assert rows["normal headway > 15 m/s: share < 0.5 s"] is True
    assert rows["spawns overlapping a body"] is True


def targets_only(rep: dict, m: dict) -> list:
    """The simulator targets alone (the report's other sections are not needed for them)."""
    from roguesim.realism_targets import _Rows, _simulator_targets

    rows = _Rows()
    _simulator_targets(rows, rep, m, rogues=False)
    assert callable(targets)
    return list(rows)
