"""Recycled vehicles enter clear of every body: vehicles mid-lane-change that reach into the entry lane
count, the entry keeps SPAWN_BODY_CLEARANCE to every body, and a spawn is in its tick's collision check."""

from __future__ import annotations

import math

import numpy as np

from roguesim import envs
from roguesim.envs.placement import SPAWN_BODY_CLEARANCE, spawn_spot
from roguesim.envs.traffic_arrays import F, I

LANE_WIDTH = 4.0


def body(x: float, y: float, lane: int, target: int, length: float = 5.0, width: float = 2.0) -> list:
    """One row of ArrayRoad.rows_table: x, lane, target, length, speed, crashed, y, width."""
    return [x, lane, target, length, 25.0, 0, y, width]


def clearance(table: np.ndarray, x: float, y: float, length: float, width: float) -> float:
    """Least distance from a body at (x, y) to every body of `table` (headings along the road)."""
    along = np.maximum(np.abs(table[:, 0] - x) - (table[:, 3] + length) / 2, 0.0)
    across = np.maximum(np.abs(table[:, 6] - y) - (table[:, 7] + width) / 2, 0.0)
    return float(np.hypot(along, across).min())


def test_a_body_mid_lane_change_from_the_next_lane_keeps_the_entry_away() -> None:
    # Lanes 0, 2 and 3 are full around x = 0; lane 1 is free but for a car halfway back from an
    # aborted change: nearest lane 2, heading for lane 2, its body over lane 1's line.
    rows = [body(x, k * LANE_WIDTH, k, k) for k in (0, 2, 3) for x in np.arange(-80.0, 81.0, 10.0)]
    rows.append(body(0.0, 6.2, 2, 2))
    table = np.array(rows, dtype=float)
    spot = spawn_spot(table, 0.0, 5.0, 2.0, False, 4, LANE_WIDTH)
    assert spot is not None
    lane, _, _, x = spot
    assert lane == 1
    assert abs(x) >= 12.0 + 5.0  # the lane's room counts the car reaching into it
    assert clearance(table, x, lane * LANE_WIDTH, 5.0, 2.0) >= SPAWN_BODY_CLEARANCE


def test_no_entry_closer_than_the_body_clearance_to_a_body_in_the_next_lane() -> None:
    # A wide truck in lane 2 side by side with the only free spot in lane 1: 4 m between the lane
    # centres leave 1.7 m between the bodies, so the entry moves along until the distance is 2 m.
    table = np.array(
        [body(x, k * LANE_WIDTH, k, k) for k in (0, 3) for x in np.arange(-80.0, 81.0, 10.0)]
        + [body(0.0, 2 * LANE_WIDTH, 2, 2, 16.0, 2.6)]
        + [body(x, 2 * LANE_WIDTH, 2, 2) for x in (-60.0, -40.0, -20.0, 20.0, 40.0, 60.0)],
        dtype=float,
    )
    spot = spawn_spot(table, 0.0, 5.0, 2.0, False, 4, LANE_WIDTH)
    assert spot is not None and spot[0] == 1
    assert clearance(table, spot[3], LANE_WIDTH, 5.0, 2.0) >= SPAWN_BODY_CLEARANCE


def test_many_spawns_none_overlapping_none_crashing() -> None:
    # A short, dense stretch with cut-in rogues: vehicles recycle often and many are mid-change.
    env = envs.RogueHighwayEnv(
        config={
            "prediction": False,
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
            "traffic_length": 500.0,
            "normal_vehicles_count": 50,
            "rogue_vehicles_count": 20,
            "rogue": {"behaviours": {"cutin": 1.0, "speeding": 1.0}, "cutin": {"rate": 0.2}},
            "duration": 40,
        }
    )
    least, spawned, born = math.inf, 0, {}
    recycle = env._recycle

    def checked_recycle() -> None:
        nonlocal least, spawned
        t = env.road.traffic
        before = t.i[:, I.VID].copy()
        recycle()
        rows = t.alive_rows()
        _, table = env.road.rows_table()
        for k, r in enumerate(rows):
            if r < before.size and t.i[r, I.VID] != before[r]:
                spawned += 1
                born[int(t.i[r, I.VID])] = env.steps * env.sim_dt
                others = np.delete(table, k, axis=0)
                f = t.f[r]
                least = min(least, clearance(others, f[F.X], f[F.Y], f[F.LENGTH], f[F.WIDTH]))

    env._recycle = checked_recycle
    for seed in range(6):
        env.reset(seed=seed)
        done = False
        while not done:
            terminated, truncated, _ = env.advance(1)
            done = terminated or truncated
        # A vehicle that crashed within a second of entering: a spawn-caused collision.
        young = [c for c in env.collisions if c["time"] - born.get(c["vehicle_id"], -math.inf) < 1.0]
        assert young == [], f"seed {seed}: vehicles crashed just after entering: {young}"
    env.close()
    assert spawned >= 150
    assert least >= SPAWN_BODY_CLEARANCE
