"""Clips of a recorded dataset episode: its rogue positions fed to an online predictor frame by frame.

Simulate, record, predict, draw: the same pipeline as a live clip (`roguesim.clip`), with the
frames read from the episode's file (`roguesim.frames.recorded_frames`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from roguesim.clip import FollowView, RenderResult, check_seconds, clip_outputs, parse_follow, write_clip
from roguesim.drawing import DEFAULT_SIZE, DEFAULT_ZOOM, ROGUE_COLOR, FrameRenderer, RenderSettings
from roguesim.errors import RoguesimError
from roguesim.frames import LOOKAHEAD_SECONDS, FrameState, check_follow, recorded_frames

if TYPE_CHECKING:
    from roguesim.dataset_meta import EpisodeInfo


def recorded_road(metadata: dict, length: float) -> Any:
    """A straight highway-env road with the recorded episode's lanes, `length` metres long."""
    from highway_env.road.road import Road, RoadNetwork

    road = metadata.get("road")
    lanes = road.get("lanes") if isinstance(road, dict) else None
    count = len(lanes) if isinstance(lanes, list) and 1 <= len(lanes) <= 64 else 4
    return Road(network=RoadNetwork.straight_road_network(count, length=length))


def render_recorded(
    out: str | os.PathLike[str],
    data: str | os.PathLike[str],
    episode: int = 0,
    seconds: float | None = None,
    start: float = 0.0,
    follow: str | int = "ego",
    weights: str | os.PathLike[str] | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    scaling: float = DEFAULT_ZOOM,
    live: bool = False,
    gif: bool = False,
    progress: bool = False,
    still: str | os.PathLike[str] | None = None,
) -> RenderResult:
    """Draw episode `episode` of a generated dataset with MNN look-aheads, as `render_video` draws a live run.

    Each frame's rogue positions are fed to an online predictor (envs.online, the one the env runs)
    at the recording's dt, so the look-aheads equal the live ones for the same traffic. `seconds`
    None: the whole episode from `start`.
    """
    from roguesim.dataset import read_episode
    from roguesim.envs.online import OnlinePredictor
    from roguesim.envs.prediction_settings import load_prediction_weights

    start = check_seconds("render_recorded.start", start, positive=False)
    if seconds is not None:
        seconds = check_seconds("render_recorded.seconds", seconds, positive=True)
    data_dir = Path(data)
    info = _recorded_episode(data_dir, episode)
    outputs = clip_outputs(out, gif, still, "render_recorded", [info.data_file, info.metadata_file, data_dir])
    follow_id = parse_follow(follow, "render_recorded.follow")
    settings = RenderSettings(width=size[0], height=size[1], scaling=scaling)
    t0 = time.perf_counter()
    table = read_episode(info)
    dt = info.dt
    fps = 1.0 / dt
    frames_in_file = int(table.column("frame").to_numpy().max()) + 1
    skip = int(round(start * fps))
    if skip >= frames_in_file:
        raise RoguesimError(
            f"render_recorded.start = {start:g}: the episode is {(frames_in_file - 1) * dt:g} s long"
        )
    n = frames_in_file - skip if seconds is None else max(int(round(seconds * fps)), 1)
    predictor = OnlinePredictor(load_prediction_weights(weights), dt, horizon=LOOKAHEAD_SECONDS)
    source = recorded_frames(table, dt, predictor)
    first = next(source)
    follow_id = check_follow(first, follow_id, "render_recorded.follow")
    x_max = float(table.column("x").to_numpy().max())
    road = recorded_road(info.metadata, max(x_max + 1000.0, 10000.0))
    renderer = FrameRenderer(road, settings, rogue_color=_recorded_rogue_color(info.metadata))
    load_s = time.perf_counter() - t0

    def frames() -> Iterator[FrameState]:
        yield first
        yield from source

    view = FollowView(follow_id) if follow_id else None
    drawn, produce_s, draw_s = write_clip(
        outputs, frames(), renderer, n, fps, follow_id, live, skip, progress, view
    )
    last_time = min(skip + n + (0 if live else int(round(LOOKAHEAD_SECONDS * fps))), frames_in_file) - 1
    return RenderResult(
        outputs.path,
        drawn,
        fps,
        settings.width,
        settings.height,
        "live" if live else "future",
        load_s + produce_s,
        draw_s,
        last_time * dt,
        predictor.accuracy(),
        predictor.accuracy_table(),
        view,
    )


def _recorded_episode(data_dir: Path, episode: int) -> EpisodeInfo:
    """Episode `episode` of the dataset in `data_dir`; RoguesimError naming the episodes it holds."""
    from roguesim.dataset import list_episodes

    if isinstance(episode, bool) or not isinstance(episode, int) or episode < 0:
        raise RoguesimError(f"render_recorded.episode = {episode!r}: must be an integer >= 0")
    infos = {info.index: info for info in list_episodes(data_dir)}
    info = infos.get(episode)
    if info is None:
        have = ", ".join(str(i) for i in sorted(infos)[:12])
        raise RoguesimError(f"render_recorded.episode = {episode}: not in {data_dir} (episodes: {have})")
    return info


def _recorded_rogue_color(metadata: dict) -> tuple[int, int, int]:
    """The rogue colour of the episode's config, or the default when it has none (or a bad one)."""
    config = metadata.get("config")
    color = config.get("rogue", {}).get("color") if isinstance(config, dict) else None
    if (
        isinstance(color, list)
        and len(color) >= 3
        and all(isinstance(c, int) and 0 <= c < 256 for c in color)
    ):
        return (color[0], color[1], color[2])
    return ROGUE_COLOR
