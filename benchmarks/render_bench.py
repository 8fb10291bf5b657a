"""Frames per second of drawing rogue-traffic video frames, side by side on the same recorded frames.

    python benchmarks/render_bench.py [--frames 200] [--size 1920x200] [--zoom 8.5] [--seed 0] [--weights W]

Simulates the scenario once (with the online MNN predictor) and records the frames, then times,
on those same frames: highway-env's stock `env.render()` (rgb_array, for reference), our frame
without overlays, with overlays and HUD (camera on the ego; and zoomed out so that every rogue
vehicle's overlays are drawn), the same plus a point-by-point `pos2pix` conversion of the overlay
points (what the vectorised conversion saves), and with overlays plus H.264 encoding (background
ffmpeg, until the file is closed) for three x264 presets, with the CPU time of Python and ffmpeg
together. Last, the same drawing and encoding in the view `roguesim render` had before its default
became 1920x200 at 8.5 px/m (1280x320 at 5.5 px/m, the followed car at 0.3 of the width), for
comparison. Simulation time is not included in any figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np


def main() -> int:
    """Run the benchmark and print one line per stage."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--size", default="1920x200")
    ap.add_argument("--zoom", type=float, default=8.5, help="pixels per metre")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--weights", default=None, help="MNN weights (default: the packaged default)")
    args = ap.parse_args()

    from roguesim.render_settings import parse_size

    width, height = parse_size(args.size)
    env, frames, centres, actual = record(args.seed, args.frames, args.weights, width, height)
    bench_views(env, frames, centres, actual, width, height, args.zoom)
    env.close()
    return 0


def record(seed: int, n: int, weights: str | None, width: int, height: int):  # type: ignore[no-untyped-def]
    """A clip env's `n` frames with their camera centres and actual tracks; prints the scenario line."""
    from roguesim.clip import clip_env
    from roguesim.frames import Camera, TrackStore, actual_tracks, env_frames

    env = clip_env(seed, n / 20 + 5.0, weights)
    steps = recording_horizon(env)
    t = time.perf_counter()
    recorded = list(env_frames(env, n + steps))
    tracks = TrackStore(len(recorded))
    for k, f in enumerate(recorded):
        tracks.add_frame(k, f)
    sim = time.perf_counter() - t
    frames = recorded[:n]
    actual = [actual_tracks(tracks, f, k, steps, future=True) for k, f in enumerate(frames)]
    camera = Camera(0)
    centres = [camera.centre(f) for f in frames]
    rogue = [int(np.count_nonzero(f.kinds == 1)) for f in frames]
    preds = [int(f.pred_ids.size) for f in frames]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(
        f"scenario: {len(frames[0].ids)} vehicles, {np.mean(rogue):.0f} rogue ({np.mean(preds):.0f} with "
        f"look-aheads) per frame on average; {len(frames)} frames {width}x{height}; "
        f"simulation {len(recorded) / sim:.0f} steps/s (not counted below)"
    )
    return env, frames, centres, actual


def bench(label: str, fn, n_frames: int, reps: int = 1) -> None:  # type: ignore[no-untyped-def]
    """Time `fn(k)` over every frame index k; print frames per second and ms per frame."""
    fn(0)  # warm-up: fonts, caches, first-touch allocations
    t0 = time.perf_counter()
    for _ in range(reps):
        for k in range(n_frames):
            fn(k)
    dt = (time.perf_counter() - t0) / (reps * n_frames)
    print(f"{label:<50s} {1 / dt:6.0f} frames/s  {dt * 1e3:6.2f} ms/frame")


def bench_views(env, frames, centres, actual, width: int, height: int, zoom: float) -> None:  # type: ignore[no-untyped-def]
    """Stock highway-env rendering, then this project's renderer with and without overlays and encoding."""
    from roguesim.clip import rogue_color
    from roguesim.drawing import FrameRenderer, RenderSettings

    n = len(frames)
    # Stock highway-env frame of the live env's final state: road, vehicles, surfarray capture.
    env.unwrapped.config.update(screen_width=width, screen_height=height)
    env.unwrapped.render_mode = "rgb_array"
    bench("highway-env env.render() (stock, reference)", lambda k: env.unwrapped.render(), n)

    bare = FrameRenderer(
        env.unwrapped.road,
        RenderSettings(
            width=width,
            height=height,
            scaling=zoom,
            hud=False,
            labels=False,
            lookahead=False,
            actual=False,
        ),
        rogue_color=rogue_color(env),
    )
    bench("render only (road, vehicles, capture)", lambda k: bare.draw(frames[k], centres[k]), n)

    full = FrameRenderer(
        env.unwrapped.road,
        RenderSettings(width=width, height=height, scaling=zoom),
        rogue_color=rogue_color(env),
    )
    bench("render + overlays + HUD", lambda k: full.draw(frames[k], centres[k], actual[k], "actual"), n)

    # Worst case for the overlays: zoomed out to 1 px/m, the whole traffic stretch and every rogue
    # vehicle's look-ahead and actual track are in view.
    wide = FrameRenderer(
        env.unwrapped.road,
        RenderSettings(width=width, height=height, scaling=1.0),
        rogue_color=rogue_color(env),
    )
    visible = np.mean([len(f.pred_ids) for f in frames])
    bench(
        f"  (zoomed out: all {visible:.0f} look-aheads in view)",
        lambda k: wide.draw(frames[k], centres[k], actual[k]),
        n,
    )

    def pointwise(k: int) -> None:
        # The overlays' world->pixel conversion done one point at a time with highway-env's pos2pix.
        full.draw(frames[k], centres[k], actual[k], "actual")
        surf = full.surface
        for pts in [*actual[k].values(), *frames[k].pred_positions]:
            [surf.pos2pix(x, y) for x, y in pts]

    bench("  (+ overlay points through pos2pix, 1 by 1)", pointwise, n)

    for preset in ("ultrafast", "superfast", "veryfast"):
        encode(preset, full, frames, centres, actual, 20.0, width, height)

    # The view before the default changed: 1280x320 at 5.5 px/m, the followed car at 0.3 of the width.
    old = FrameRenderer(
        env.unwrapped.road,
        RenderSettings(width=1280, height=320, scaling=5.5, behind=0.3 * 1280 / 5.5),
        rogue_color=rogue_color(env),
    )
    bench(
        "old view 1280x320 @ 5.5: render + overlays + HUD",
        lambda k: old.draw(frames[k], centres[k], actual[k]),
        n,
    )
    encode("ultrafast", old, frames, centres, actual, 20.0, 1280, 320, "old view 1280x320 @ 5.5: + H.264")


def encode(
    preset: str, renderer, frames, centres, actual, fps: float, width: int, height: int, label: str = ""
) -> None:  # type: ignore[no-untyped-def]
    """Time drawing plus H.264 encoding with one x264 preset, until the file is closed."""
    from roguesim.video import VideoWriter

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mp4")
        cpu0 = cpu_seconds()
        t0 = time.perf_counter()
        with VideoWriter(
            path, width, height, fps=fps, preset=preset, pixel_format=renderer.pixel_format
        ) as writer:
            for k in range(len(frames)):
                writer.write(renderer.draw(frames[k], centres[k], actual[k], "actual", k))
        dt = (time.perf_counter() - t0) / len(frames)
        # CPU time of this process and ffmpeg together: what the frames cost whatever else runs.
        cpu = (cpu_seconds() - cpu0) / len(frames)
        size = os.path.getsize(path)
    default = " (default)" if preset == VideoWriter.DEFAULT_PRESET else ""
    label = f"{label or 'render + overlays + HUD + H.264'} {preset}{default}"
    print(
        f"{label:<50s} {1 / dt:6.0f} frames/s  {dt * 1e3:6.2f} ms/frame  CPU {cpu * 1e3:5.2f} ms/frame, "
        f"{size / 1e3 / (len(frames) / fps):.0f} kB/s of video"
    )


def cpu_seconds() -> float:
    """User + system CPU seconds of this process and its finished children (ffmpeg)."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def recording_horizon(env) -> int:  # type: ignore[no-untyped-def]
    """Frames of the 5 s look-ahead at the env's frame rate."""
    from roguesim.frames import LOOKAHEAD_SECONDS

    return int(round(LOOKAHEAD_SECONDS * env.unwrapped.config["policy_frequency"]))


if __name__ == "__main__":
    sys.exit(main())
