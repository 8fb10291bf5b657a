"""Trajectories for the realism report from freshly simulated episodes or a generated dataset."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from roguesim.errors import RoguesimError
from roguesim.realism import Trajectories
from roguesim.simulator_metrics import simulator_metrics


def simulate(
    episodes: int, seed: int = 0, duration: float = 60.0, rogues: bool = True, **config: Any
) -> tuple[Trajectories, dict[str, Any]]:
    """Run `episodes` default episodes (ego on autopilot); returns (Trajectories, extras)."""
    from roguesim import envs

    cfg = {
        "ego_autopilot": True,
        "terminate_on_ego_crash": False,
        "prediction": False,
        "duration": duration,
        **config,
    }
    if not rogues:
        cfg["rogue_vehicles_count"] = 0
    cols: dict[str, list] = {k: [] for k in ("episode", "time", "id", "x", "y", "speed", "lane", "len")}
    cols.update(cls=[], beh=[], crashed=[], desired=[], acc=[], width=[])
    cutins, cutins_refused = 0, 0
    collisions: list[dict] = []
    cut_in_events: list[tuple] = []
    env = envs.RogueHighwayEnv(config=cfg)
    limit = float(env.config["speed_limit"])
    try:
        for e in range(episodes):
            env.reset(seed=seed + e)
            done = False
            while True:
                snap = envs.traffic_snapshot(env)
                n = len(snap)
                cols["episode"].append(np.full(n, e))
                cols["time"].append(np.full(n, snap.time))
                cols["id"].append(snap.vehicle_id)
                cols["x"].append(snap.x)
                cols["y"].append(snap.y)
                cols["speed"].append(snap.speed)
                cols["lane"].append(snap.lane)
                cols["len"].append(snap.length)
                cols["cls"].append(snap.vehicle_class)
                cols["beh"].append(snap.behaviour)
                cols["crashed"].append(snap.crashed)
                cols["desired"].append(desired_speeds(env))
                cols["acc"].append(snap.acceleration)
                cols["width"].append(snap.width)
                if done:
                    break
                _, _, terminated, truncated, info = env.step(1)
                for event in info["cut_ins"]:
                    cutins += 1
                    cutins_refused += not event["mobil_accepts"]
                    cut_in_events.append((e, float(info["time"]), event["vehicle_id"], event["follower_id"]))
                collisions += [dict(record, episode=e) for record in info["collisions"]]
                done = terminated or truncated
    finally:
        env.close()
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    traj = Trajectories(
        dt=1.0 / cfg.get("simulation_frequency", env.config["simulation_frequency"]),
        speed_limit=limit,
        episode=cat["episode"],
        time=cat["time"],
        vehicle_id=cat["id"],
        x=cat["x"],
        y=cat["y"],
        speed=cat["speed"],
        lane=cat["lane"],
        length=cat["len"],
        vehicle_class=cat["cls"].astype(str),
        behaviour=np.where(cat["beh"].astype(str) == "ego", "normal", cat["beh"].astype(str)),
        crashed=cat["crashed"],
        desired_speed=cat["desired"],
        acceleration=cat["acc"],
        width=cat["width"],
    )
    hours = float(np.sum(traj.behaviour == "cutin") * traj.dt / 3600.0)
    extra: dict[str, Any] = {"cut_ins": cutins, "cut_ins_mobil_refused": cutins_refused}
    extra["cutin_vehicle_hours"] = hours
    extra["rogues"] = bool(rogues and env.config["rogue_vehicles_count"] > 0)
    extra["simulator"] = simulator_metrics(traj, collisions, cut_in_events, int(env.config["lanes_count"]))
    return traj, extra


def from_dataset(directory: str) -> Trajectories:
    """Trajectories of every episode in a `roguesim generate` dataset."""
    from roguesim import dataset

    episodes = dataset.list_episodes(directory)
    table = dataset.read_dataset(directory)
    col = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    need = ("episode", "time", "vehicle_id", "x", "y", "speed", "lane", "length", "crashed")
    missing = [n for n in need + ("vehicle_class", "behaviour") if n not in col]
    if missing:
        raise RoguesimError(f"{directory}: dataset has no column {missing[0]!r}")
    limit = dataset_speed_limit(Path(directory))
    return Trajectories(
        dt=float(episodes[0].dt),
        speed_limit=limit,
        episode=col["episode"].astype(np.int64),
        time=col["time"].astype(float),
        vehicle_id=col["vehicle_id"].astype(np.int64),
        x=col["x"].astype(float),
        y=col["y"].astype(float),
        speed=col["speed"].astype(float),
        lane=col["lane"].astype(np.int64),
        length=col["length"].astype(float),
        vehicle_class=np.asarray(col["vehicle_class"]).astype(str),
        behaviour=np.asarray(col["behaviour"]).astype(str),
        crashed=col["crashed"].astype(bool),
    )


def dataset_speed_limit(directory: Path) -> float:
    """The speed limit the dataset was generated with (the scenario's default when not recorded)."""
    from roguesim.envs.config import scenario_defaults
    from roguesim.generate import MANIFEST_NAME

    try:
        settings = json.loads((directory / MANIFEST_NAME).read_text(encoding="utf-8"))["settings"]
        return float(settings.get("env_config", {}).get("speed_limit", scenario_defaults()["speed_limit"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return float(scenario_defaults()["speed_limit"])


def desired_speeds(env: Any) -> np.ndarray:
    """Every vehicle's desired speed [m/s] in snapshot order (NaN where a vehicle has none)."""
    from roguesim.envs.traffic_arrays import F

    road = env.unwrapped.road
    return road.traffic.f[road.traffic.alive_rows(), F.V0].copy()
