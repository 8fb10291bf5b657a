"""The stopping test: the gap at which a normal driver comes to rest behind a standing vehicle."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def stopping_margins(
    speeds: tuple[float, ...] = (20.0, 25.0, 30.0), fast: bool = True, engine: str | None = None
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
            "fast": fast,
            **({} if engine is None else {"engine": engine}),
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
    `standing` (the ego), on either engine; -1 if either crashed."""
    env.reset(seed=0)
    state = (_place_rows if env.arrays_engine else _place_objects)(env, follower, standing, speed)
    for _ in range(int(60 / env.sim_dt)):
        env.road.act()
        env.road.step(env.sim_dt)
        distance, gap, other_speed, crashed = state()
        if crashed:
            return -1.0
        if other_speed < 0.01 and distance < 100:
            break
    return gap


def _place_objects(env: Any, follower: str, standing: str, speed: float) -> Callable[[], tuple]:
    """The object engine's two vehicles placed for _stop_behind; a reader of (centre distance,
    bumper gap, follower speed, any crash)."""
    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.vehicles import apply_class

    ego, other = env.road.vehicles
    lead_x = float(ego.position[0])
    env.road.vehicles = [ego, other]
    apply_class(ego, VEHICLE_CLASSES[standing])
    ego.speed, ego.target_speed = 0.0, 0.0
    ego.enable_lane_change = False
    apply_class(other, VEHICLE_CLASSES[follower])
    other.setup_driver(np.random.default_rng(0), VEHICLE_CLASSES[follower])
    other.position[:] = (lead_x - 400.0, ego.position[1])
    other.speed = other.target_speed = speed
    other.enable_lane_change = False

    def state() -> tuple:
        distance = ego.position[0] - other.position[0]
        gap = float(distance - (ego.LENGTH + other.LENGTH) / 2)
        return distance, gap, other.speed, other.crashed or ego.crashed

    return state


def _place_rows(env: Any, follower: str, standing: str, speed: float) -> Callable[[], tuple]:
    """_place_objects on the array engine: row 0 (the autopilot ego) stands, the other row arrives."""
    from roguesim.envs.array_road import driver_row
    from roguesim.envs.config import VEHICLE_CLASSES
    from roguesim.envs.traffic_arrays import F_DIAG, F_LENGTH, F_SPEED, F_V0, F_WIDTH, F_X, I_CRASHED, I_VID

    road = env.road
    f, i = road.traffic.f, road.traffic.i
    other = int(road.traffic.alive_rows()[1])
    c = VEHICLE_CLASSES[standing]
    f[0, F_LENGTH], f[0, F_WIDTH], f[0, F_DIAG] = c.length, c.width, math.hypot(c.length, c.width)
    f[0, F_SPEED] = f[0, F_V0] = 0.0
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
        int(i[other, I_VID]), "normal", follower, 0, float(f[0, F_X]) - 400.0, speed, params, row=other
    )

    def state() -> tuple:
        distance = f[0, F_X] - f[other, F_X]
        gap = float(distance - (f[0, F_LENGTH] + f[other, F_LENGTH]) / 2)
        return distance, gap, f[other, F_SPEED], bool(i[0, I_CRASHED] or i[other, I_CRASHED])

    return state
