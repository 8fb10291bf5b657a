"""The stopping test: the gap at which a normal driver comes to rest behind a standing vehicle."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def stopping_margins(
    speeds: tuple[float, ...] = (20.0, 25.0, 30.0),
) -> dict[tuple[str, str, float], float]:
    """For every (follower class, standing class) pair and arrival speed: the bumper gap [m] at which
    a normal driver comes to rest behind a standing vehicle (negative: it hit it)."""
    from roguesim import envs
    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.drivers import HEAVY_MAX_SPEED, is_heavy

    env = envs.RogueHighwayEnv(
        config={
            "normal_vehicles_count": 1,
            "rogue_vehicles_count": 0,
            "ego_autopilot": True,
            "prediction": False,
            "lanes_count": 1,
            "duration": 1000,
        }
    )
    out = {}
    names = list(VEHICLE_CLASSES)
    try:
        for follower in names:
            for standing in names:
                for speed in speeds:
                    if is_heavy(VEHICLE_CLASSES[follower]) and speed > HEAVY_MAX_SPEED:
                        continue  # limited to 25 m/s
                    out[(follower, standing, speed)] = _stop_behind(env, follower, standing, speed)
    finally:
        env.close()
    return out


def _stop_behind(env: Any, follower: str, standing: str, speed: float) -> float:
    """The bumper gap at which a `follower` arriving at `speed` comes to rest behind a standing
    `standing` (the ego); -1 if either crashed."""
    env.reset(seed=0)
    state = _place_rows(env, follower, standing, speed)
    for _ in range(int(60 / env.sim_dt)):
        env.road.act()
        env.road.step(env.sim_dt)
        distance, gap, other_speed, crashed = state()
        if crashed:
            return -1.0
        if other_speed < 0.01 and distance < 100:
            break
    return gap


def _place_rows(env: Any, follower: str, standing: str, speed: float) -> Callable[[], tuple]:
    """The two vehicles placed for _stop_behind: row 0 (the autopilot ego) stands, the other row
    arrives; a reader of (centre distance, bumper gap, follower speed, any crash)."""
    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.drivers import driver_row
    from roguesim.envs.traffic_arrays import F, I

    road = env.road
    f, i = road.traffic.f, road.traffic.i
    other = int(road.traffic.alive_rows()[1])
    c = VEHICLE_CLASSES[standing]
    f[0, F.LENGTH], f[0, F.WIDTH], f[0, F.DIAG] = c.length, c.width, math.hypot(c.length, c.width)
    f[0, F.SPEED] = f[0, F.V0] = 0.0
    params = driver_row(
        np.random.default_rng(0),
        VEHICLE_CLASSES[follower],
        "normal",
        speed,
        env.config["rogue"],
        env.config["speed_limit"],
        road.geometry.lane_width,
    )
    road.add_vehicle(
        int(i[other, I.VID]), "normal", follower, 0, float(f[0, F.X]) - 400.0, speed, params, row=other
    )

    def state() -> tuple:
        distance = f[0, F.X] - f[other, F.X]
        gap = float(distance - (f[0, F.LENGTH] + f[other, F.LENGTH]) / 2)
        return distance, gap, f[other, F.SPEED], bool(i[0, I.CRASHED] or i[other, I.CRASHED])

    return state
