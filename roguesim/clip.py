"""Clips of rogue traffic with MNN look-aheads: frames from a source, drawn, encoded, written atomically.

Two sources feed one pipeline (`draw_clip`): a live env stepped with the online predictor
(`render_video`, `run_demo`, here), and a recorded dataset episode whose rogue positions are fed to
an online predictor frame by frame (`roguesim.recorded_clip.render_recorded`).
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roguesim import progress as progress_bars
from roguesim.drawing import DEFAULT_SIZE, DEFAULT_ZOOM, ROGUE_COLOR, FrameRenderer, RenderSettings
from roguesim.errors import RoguesimError
from roguesim.frames import (
    LOOKAHEAD_SECONDS,
    NEAREST_ROGUE,
    Camera,
    FrameState,
    TrackStore,
    actual_tracks,
    check_follow,
    env_frames,
    frame_from_env,
)

DEMO_START = 3.0  # the predictor's default history: every rogue car on the road has a look-ahead
DEMO_SEED = 3  # a busy view: about 5 rogue cars with look-aheads on screen (seeds 0-9: 1.2 to 5.3)
MAX_CLIP_SECONDS = 24 * 3600.0


@dataclass
class RenderResult:
    """What a clip wrote and measured."""

    path: Path
    frames: int
    fps: float
    width: int
    height: int
    mode: str  # "future" (actual future known) or "live" (actual past)
    simulate_seconds: float  # producing frames: stepping the env (or reading and predicting a recording)
    draw_seconds: float  # drawing frames and encoding them (the encoder's tail included)
    simulated_seconds: float  # scenario time at the end: start + clip (+ the 5 s after it, future mode)
    accuracy: dict  # envs.online accuracy at the end: horizons, mnn, cv, count
    accuracy_table: str  # the same, as the online predictor prints it
    view: FollowView | None = None  # a followed rogue's look-ahead against the frame (None: the ego)


@dataclass
class FollowView:
    """Whether the followed rogue's look-ahead was drawn whole, counted over a clip's frames."""

    vehicle_id: int
    view_ahead: float = 0.0  # metres of road the frame shows ahead of the followed car
    frames: int = 0  # frames in which it had a look-ahead
    cut_frames: int = 0  # ... of which it reached past the frame's edge
    longest_cut: float = 0.0  # metres past the edge, at most

    def add(self, renderer: FrameRenderer, frame: FrameState) -> None:
        """Check the frame `renderer` has just drawn."""
        self.view_ahead = renderer.view_ahead
        over = renderer.lookahead_overrun(frame, self.vehicle_id)
        if over is None:
            return
        self.frames += 1
        if over > 0:
            self.cut_frames += 1
            self.longest_cut = max(self.longest_cut, over)

    def warning(self) -> str | None:
        """One line when the look-ahead did not fit, else None."""
        if not self.cut_frames:
            return None
        return (
            f"rogue:{self.vehicle_id}'s look-ahead reached up to {self.longest_cut:.0f} m past the frame's "
            f"edge in {self.cut_frames} of {self.frames} frames (the frame shows {self.view_ahead:.0f} m "
            "ahead of it): a lower zoom or a wider frame shows it whole"
        )


def parse_follow(value: str | int, where: str = "render_video.follow") -> int:
    """Vehicle id the camera follows: 'ego' -> 0, 'rogue:ID' -> ID, 'rogue' -> NEAREST_ROGUE (the
    rogue nearest ahead of the ego at the start, resolved by check_follow); an int is taken as it is."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    text = str(value).strip()
    if text == "ego":
        return 0
    if text == "rogue":
        return NEAREST_ROGUE
    if text.startswith("rogue:") and text[6:].isdigit() and 0 < int(text[6:]) < 2**31:
        return int(text[6:])
    raise RoguesimError(
        f"{where} = {text!r}: expected 'ego', 'rogue' (the nearest ahead) or 'rogue:ID' "
        f"with a positive vehicle id"
    )


def render_env_config(
    seconds: float, weights: str | os.PathLike[str] | None, scenario: Mapping[str, Any] | None = None
) -> dict:
    """rogue-highway-v0 config for a clip: ego on autopilot, runs through crashes, predictions on.

    `weights` None means the packaged default MNN weights (envs.online's default), or the scenario's.
    `scenario` (e.g. `roguesim.envs.load_config(FILE)`) supplies every other key.
    """
    config = dict(scenario or {})
    given = config.get("prediction")
    prediction: dict = dict(given) if isinstance(given, Mapping) else {}
    prediction.update(enabled=True, horizon=LOOKAHEAD_SECONDS, accuracy=True)
    if weights is not None:
        prediction["weights"] = os.fspath(weights)
    config.update(
        ego_autopilot=True,
        terminate_on_ego_crash=False,
        duration=float(seconds) + LOOKAHEAD_SECONDS + 1.0,
        prediction=prediction,
    )
    return config


def clip_env(
    seed: int,
    seconds: float,
    weights: str | os.PathLike[str] | None = None,
    scenario: Mapping[str, Any] | None = None,
    replay: dict | None = None,
) -> Any:
    """A reset rogue-highway-v0 env for a clip of `seconds`, with the online predictor enabled
    (a scenario's config under the clip's own keys; replaying recorded traffic with `replay`, the
    env's config["replay"])."""
    from roguesim.episode import make_env

    config = render_env_config(seconds, weights, scenario)
    if replay is not None:
        config["replay"] = replay
    return make_env(config, seed=seed)


def rogue_color(env: Any) -> tuple[int, int, int]:
    """The colour the scenario gives rogue vehicles (config "rogue"."color")."""
    color = env.unwrapped.config.get("rogue", {}).get("color", ROGUE_COLOR)
    return (int(color[0]), int(color[1]), int(color[2]))


def draw_clip(
    frames: Iterator[FrameState],
    writer: Any,
    renderer: FrameRenderer,
    count: int,
    fps: float,
    follow: int = 0,
    future: bool = True,
    skip: int = 0,
    progress: bool = False,
    view: FollowView | None = None,
) -> tuple[int, float, float]:
    """Draw frames `skip`..`skip + count` of a frame source into `writer` (`write` takes bytes).

    future: the source is read the look-ahead horizon ahead of the drawing and each frame shows
    the actual future; otherwise each frame is drawn at once with the actual past. `view` counts
    the frames in which the followed rogue's look-ahead did not fit. Returns (frames drawn, seconds
    producing frames, seconds drawing and handing them to the writer).
    """
    horizon = int(round(LOOKAHEAD_SECONDS * fps))
    lag = horizon if future else 0
    label = "actual next 5 s" if future else "actual past 5 s"
    camera = Camera(follow)
    tracks = TrackStore(horizon + 1)
    pending: deque[tuple[int, FrameState]] = deque()
    produce_s = draw_s = 0.0
    drawn = 0
    # The bar counts the video's frames; the simulation ahead of the first one is named, not counted.
    bar = (
        progress_bars.bar(total=count, desc="simulating ahead", unit="frame", leave=False)
        if progress
        else None
    )

    def draw_oldest() -> None:
        nonlocal drawn, draw_s
        t = time.perf_counter()
        index, frame = pending.popleft()
        actual = actual_tracks(tracks, frame, index, horizon, future=future)
        writer.write(renderer.draw(frame, camera.centre(frame), actual, label, index))
        if view is not None:
            view.add(renderer, frame)
        drawn += 1
        draw_s += time.perf_counter() - t
        if bar is not None:
            if drawn == 1:
                bar.set_description("rendering")
                bar.reset(total=count)  # the ETA starts from the first frame drawn, not from the start
            bar.update(1)

    total = skip + count + lag
    source = iter(frames)
    try:
        produce_s = _produce(source, total, skip, count, lag, tracks, pending, draw_oldest)
        while pending:
            draw_oldest()
    finally:
        if bar is not None:
            bar.close()
    return drawn, produce_s, draw_s


def _produce(
    source: Iterator[FrameState],
    total: int,
    skip: int,
    count: int,
    lag: int,
    tracks: TrackStore,
    pending: deque[tuple[int, FrameState]],
    draw_oldest: Callable[[], None],
) -> float:
    """Read up to `total` frames, keep the clip's, draw each once its future is known; seconds reading."""
    produce_s = 0.0
    for k in range(total):
        t = time.perf_counter()
        frame = next(source, None)
        produce_s += time.perf_counter() - t
        if frame is None:
            break  # the episode ended early: the last frames show what future there was
        tracks.add_frame(k, frame)
        if skip <= k < skip + count:
            pending.append((k, frame))  # frames past the clip only serve as the last frames' future
        if k >= skip + lag and pending:
            draw_oldest()
    return produce_s


class _KeepOne:
    """Passes frames on to a writer and keeps a copy of frame number `index`."""

    def __init__(self, writer: Any, index: int) -> None:
        self.writer, self.index, self.count = writer, index, 0
        self.kept: bytes | None = None

    def write(self, data: bytes) -> None:
        if self.count == self.index:
            self.kept = data
        self.count += 1
        self.writer.write(data)


def check_seconds(where: str, value: float, positive: bool) -> float:
    """`value` as a float when finite, positive (or >= 0) and at most a day; RoguesimError otherwise."""
    v = float(value)
    ok = math.isfinite(v) and (v > 0 if positive else v >= 0) and v <= MAX_CLIP_SECONDS
    if not ok:
        need = "positive" if positive else ">= 0"
        raise RoguesimError(f"{where} = {value}: must be {need} seconds (and at most a day, 86400)")
    return v


@dataclass(frozen=True)
class ClipOutputs:
    """A clip's checked output paths: the video, and the optional still of its middle frame."""

    path: Path
    still: Path | None


def clip_outputs(
    out: str | os.PathLike[str],
    gif: bool,
    still: str | os.PathLike[str] | None,
    fn: str,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> ClipOutputs:
    """Check a clip's output names (video format, writable, not an input, .png still) before any work."""
    from roguesim.outputs import check_output_file
    from roguesim.video import video_format

    path = Path(out)
    if path.is_dir():
        raise RoguesimError(f"{fn}.out = {path}: is a directory; give a video file name (.mp4 or .gif)")
    if gif and path.suffix.lower() != ".gif":
        path = path.with_suffix(".gif")
    video_format(path, where=f"{fn}.out")
    check_output_file(path, f"{fn}.out", inputs)
    still_path = None
    if still is not None:
        still_path = Path(still)
        if still_path.suffix.lower() != ".png":
            raise RoguesimError(f"{fn}.still = {os.fspath(still)!r}: expected a .png file name")
        check_output_file(still_path, f"{fn}.still", [*inputs, path])
    return ClipOutputs(path, still_path)


def write_clip(
    outputs: ClipOutputs,
    frames: Iterator[FrameState],
    renderer: FrameRenderer,
    count: int,
    fps: float,
    follow: int,
    live: bool,
    skip: int,
    progress: bool,
    view: FollowView | None = None,
) -> tuple[int, float, float]:
    """Encode a clip to `outputs.path` (and the middle frame to `outputs.still`), under the output lock."""
    from roguesim.outputs import OutputLock
    from roguesim.video import VideoWriter, save_png

    s = renderer.settings
    with OutputLock(outputs.path):
        with VideoWriter(
            outputs.path, s.width, s.height, fps=fps, pixel_format=renderer.pixel_format
        ) as writer:
            tee = _KeepOne(writer, count // 2)
            drawn, produce_s, draw_s = draw_clip(
                frames,
                tee,
                renderer,
                count,
                fps,
                follow,
                future=not live,
                skip=skip,
                progress=progress,
                view=view,
            )
            t_close = time.perf_counter()
        draw_s += time.perf_counter() - t_close  # the encoder finishing the queued frames
        if outputs.still is not None and tee.kept is not None:
            save_png(renderer.to_rgb(tee.kept), outputs.still)
    return drawn, produce_s, draw_s


def render_video(
    out: str | os.PathLike[str],
    seconds: float = 10.0,
    seed: int = 0,
    follow: str | int = "ego",
    weights: str | os.PathLike[str] | None = None,
    size: tuple[int, int] = DEFAULT_SIZE,
    scaling: float = DEFAULT_ZOOM,
    live: bool = False,
    gif: bool = False,
    progress: bool = False,
    start: float = 0.0,
    still: str | os.PathLike[str] | None = None,
    scenario: Mapping[str, Any] | None = None,
    replay: dict | None = None,
) -> RenderResult:
    """Simulate `seconds` of rogue traffic and write a video with MNN look-aheads and actual tracks.

    `scenario`: a scenario's config (`roguesim.envs.load_config(FILE)`: road, traffic, scripted
    events), under the clip's own keys (autopilot ego, duration, predictions).

    The clip begins `start` simulated seconds into the episode (e.g. 3 s, once the predictor has
    the history it needs for a look-ahead). `still`: also save the clip's middle frame, lossless, as
    a PNG there. `replay`: the env's config["replay"] (docs/replay.md), to draw recorded traffic
    (the clip ends with the recording).

    Default (future) mode: the simulation runs 5 s ahead of the drawing, so each frame shows every
    rogue vehicle's actual next 5 s (red) against the look-ahead the online predictor made at that
    moment (green); memory holds only those 5 s. `live` draws each step as it is simulated and shows
    the actual past 5 s instead.
    """
    seconds = check_seconds("render_video.seconds", seconds, positive=True)
    start = check_seconds("render_video.start", start, positive=False)
    _check_seed("render_video.seed", seed)
    outputs = clip_outputs(out, gif, still, "render_video")
    follow_id = parse_follow(follow)
    settings = RenderSettings(width=size[0], height=size[1], scaling=scaling)
    env = clip_env(seed, start + seconds, weights, scenario, replay)
    try:
        base = env.unwrapped
        fps = float(base.config["policy_frequency"])
        n = max(int(round(seconds * fps)), 1)
        skip = int(round(start * fps))
        follow_id = check_follow(frame_from_env(base), follow_id, "render_video.follow")
        renderer = FrameRenderer(base.road, settings, rogue_color=rogue_color(base))
        lag = 0 if live else int(round(LOOKAHEAD_SECONDS * fps))
        frames = env_frames(env, skip + n + lag)
        view = FollowView(follow_id) if follow_id else None
        drawn, sim_s, draw_s = write_clip(
            outputs, frames, renderer, n, fps, follow_id, live, skip, progress, view
        )
        op = base.online_predictor
        accuracy, table = op.accuracy(), op.accuracy_table()
        simulated = float(base.time)
    finally:
        env.close()
    return RenderResult(
        outputs.path,
        drawn,
        fps,
        settings.width,
        settings.height,
        "live" if live else "future",
        sim_s,
        draw_s,
        simulated,
        accuracy,
        table,
        view,
    )


def _check_seed(where: str, seed: int) -> None:
    """Refuse a seed that is not an integer in [0, 2**63)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not (0 <= seed < 2**63):
        raise RoguesimError(f"{where} = {seed!r}: must be an integer in [0, 2**63)")


def run_demo(out: str | os.PathLike[str] = "videos/demo.mp4", progress: bool = False) -> RenderResult:
    """The packaged demo: 20 s of rogue traffic (from 3 s in), seed 3, default weights, camera on the ego."""
    return render_video(out, seconds=20.0, seed=DEMO_SEED, start=DEMO_START, progress=progress)


def format_rmse_table(result: RenderResult) -> str:
    """The live RMSE table of a rendered clip (MNN and constant velocity, per horizon)."""
    return (
        f"live accuracy of the look-ahead over {result.simulated_seconds:.1f} simulated seconds "
        f"(rogue vehicles; field RMSE):\n{result.accuracy_table}"
    )
