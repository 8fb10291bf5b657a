"""A dataset episode written by `roguesim generate` as a replay source for rogue-highway-v0.

`config["replay"] = {"data": DIR, "episode": K}` reaches this module through the
`roguesim.replay_sources` entry point (envs never imports roguesim): the episode is read and
validated by `roguesim.dataset` and handed to the env as arrays (`envs.replay_source.ArraySource`).
The dataset's own ego (vehicle 0, its autopilot) replays as a recorded vehicle with the id after
the episode's largest, since 0 is the replaying env's ego.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from roguesim.dataset import list_episodes, read_episode
from roguesim.envs.errors import ConfigError
from roguesim.envs.replay_source import ArraySource
from roguesim.errors import RoguesimError

DEFAULT_LANE_WIDTH = 4.0  # [m] highway-env's, when the metadata records no road


def dataset_source(settings: Mapping) -> ArraySource:
    """The episode `settings["episode"]` of the dataset `settings["data"]`, as an ArraySource."""
    directory, episode = Path(settings["data"]), int(settings["episode"])
    try:
        infos = [info for info in list_episodes(directory) if info.index == episode]
        if not infos:
            raise RoguesimError(f"{directory}: episode {episode} not found (config key 'replay.episode')")
        info = infos[0]
        table = read_episode(info)
    except RoguesimError as exc:
        raise ConfigError(str(exc)) from None
    col = {
        name: table.column(name).to_numpy() for name in ("time", "vehicle_id", "x", "y", "length", "width")
    }
    vehicle_class = np.asarray(table.column("vehicle_class").to_pylist())
    vid = col["vehicle_id"].astype(np.int64)
    vid = np.where(vid == 0, vid.max() + 1, vid)
    road = info.metadata.get("road")
    lanes_meta = road.get("lanes") if isinstance(road, dict) else None
    if lanes_meta:
        lanes, lane_width = len(lanes_meta), float(lanes_meta[0]["width"])
    else:
        lanes = int(info.metadata.get("config", {}).get("lanes_count", 4))
        lane_width = DEFAULT_LANE_WIDTH
    return ArraySource(
        name=str(info.data_file),
        time=col["time"],
        vehicle_id=vid,
        x=col["x"],
        y=col["y"],
        length=col["length"],
        width=col["width"],
        vehicle_class=vehicle_class,
        dt=info.dt,
        lanes=lanes,
        lane_width=lane_width,
    )


__all__ = ["dataset_source"]
