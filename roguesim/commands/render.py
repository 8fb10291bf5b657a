"""`roguesim render`: a video of rogue traffic with MNN 5 s look-aheads and actual tracks."""

from __future__ import annotations

import argparse
import sys

from roguesim import progress
from roguesim.errors import RoguesimError
from roguesim.predictor.weights_io import packaged_names
from roguesim.render_settings import parse_size

# Library argument names -> this command's flags, for error messages.
FLAGS = {
    f"{fn}.{name}": flag
    for fn in ("render_video", "render_recorded")
    for name, flag in (
        ("out", "--out"),
        ("seconds", "--seconds"),
        ("start", "--start"),
        ("seed", "--seed"),
        ("follow", "--follow"),
        ("still", "--still"),
        ("episode", "--episode"),
    )
}
FLAGS.update(
    {
        "RenderSettings.scaling": "--zoom",
        "RenderSettings.width/height": "--size",
        "VideoWriter.width/height": "--size",
    }
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `render` and its options."""
    p = subparsers.add_parser(
        "render",
        help="render a video of rogue traffic with live MNN look-aheads",
        description="Simulate rogue-highway-v0 with the online MNN predictor and write an MP4 (H.264, real "
        "time) showing every rogue vehicle's 5 s look-ahead (green, fading with the horizon) and "
        "its actual trajectory (red dots), and the env's conflict warnings (orange ring on the rogue, "
        "cross where the conflict would be). The camera looks ahead of the followed car so that its "
        "look-ahead fits. Needs no display.",
    )
    p.add_argument("--out", required=True, metavar="FILE", help="output video (.mp4, or .gif)")
    p.add_argument(
        "--data",
        metavar="DIR",
        help="draw a recorded episode of a dataset written by `roguesim generate` instead of simulating",
    )
    p.add_argument(
        "--episode", type=int, default=0, metavar="K", help="with --data: the episode to draw (default 0)"
    )
    p.add_argument(
        "--ngsim",
        metavar="FILE",
        help="replay an NGSIM trajectory file (its first recording window) in the env, look-aheads on "
        "every vehicle (default weights: ngsim); docs/replay.md",
    )
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        metavar="S",
        help="clip length in simulated seconds (default 10; with --data the whole episode)",
    )
    p.add_argument(
        "--start",
        type=float,
        default=0.0,
        metavar="S",
        help="begin the clip S simulated seconds into the episode (default 0; look-aheads "
        "appear once a vehicle has 3 s of history)",
    )
    p.add_argument(
        "--seed", type=int, default=None, metavar="S", help="episode seed (default 0; not with --data)"
    )
    p.add_argument(
        "--follow",
        default="ego",
        metavar="ego|rogue|rogue:ID",
        help="vehicle the camera follows, 20 m from the frame's left edge, looking ahead (default ego); "
        "'rogue' is the rogue nearest ahead of the ego at the start; a rogue vehicle's id is shown "
        "above it; a warning says when its look-ahead did not fit",
    )
    p.add_argument(
        "--weights",
        metavar="W",
        help=f"MNN weights: a .npz path or a packaged name ({packaged_names()}; default: packaged default)",
    )
    p.add_argument(
        "--size",
        default="1920x200",
        metavar="WxH",
        help="frame size in pixels (default 1920x200: 226 m of road, the 4 lanes fill 68 %% of the height)",
    )
    p.add_argument("--zoom", type=float, default=8.5, metavar="PX", help="pixels per metre (default 8.5)")
    p.add_argument(
        "--live",
        action="store_true",
        help="draw while simulating: red shows the actual past 5 s instead of the future",
    )
    p.add_argument(
        "--gif", action="store_true", help="write a GIF instead of an MP4 (FILE's suffix becomes .gif)"
    )
    p.add_argument("--still", metavar="PNG", help="also save the clip's middle frame as a lossless PNG")
    p.add_argument(
        "--config",
        metavar="FILE",
        help="scenario file (TOML or JSON: road, traffic, scripted events; docs/scenario.md); "
        "not with --data",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Render the clip (simulated, or a recorded episode with --data) and print where it went."""
    from roguesim.clip import format_rmse_table, render_video
    from roguesim.recorded_clip import render_recorded

    common = dict(
        follow=args.follow,
        weights=args.weights,
        size=parse_size(args.size),
        scaling=args.zoom,
        live=args.live,
        gif=args.gif,
        progress=progress.wanted(args.no_progress),
        start=args.start,
        still=args.still,
    )
    if args.ngsim is not None:
        if args.data is not None:
            raise RoguesimError("--ngsim: not with --data (one recording at a time)")
        common["weights"] = "ngsim" if args.weights is None else args.weights
        seconds = 10.0 if args.seconds is None else args.seconds
        seed = 0 if args.seed is None else args.seed
        replay = {"ngsim": args.ngsim, "predict": "all"}
        result = render_video(args.out, seconds=seconds, seed=seed, replay=replay, **common)
    elif args.data is not None:
        if args.seed is not None:
            raise RoguesimError(
                "--seed: not with --data (a recorded episode has its own seed; use --episode)"
            )
        if args.config is not None:
            raise RoguesimError("--config: not with --data (a recorded episode has its own scenario)")
        result = render_recorded(args.out, args.data, episode=args.episode, seconds=args.seconds, **common)
    else:
        from roguesim.envs.scenario_file import load_config

        seconds = 10.0 if args.seconds is None else args.seconds
        seed = 0 if args.seed is None else args.seed
        scenario = None if args.config is None else load_config(args.config)
        result = render_video(args.out, seconds=seconds, seed=seed, scenario=scenario, **common)
    print(
        f"{result.path}: {result.frames} frames, {result.width}x{result.height}, {result.fps:g} fps "
        f"({result.mode} mode); simulated in {result.simulate_seconds:.1f} s, drawn and encoded in "
        f"{result.draw_seconds:.1f} s ({result.frames / max(result.draw_seconds, 1e-9):.0f} frames/s)"
    )
    if args.still:
        print(f"{args.still}: middle frame (PNG)")
    warning = result.view.warning() if result.view is not None else None
    if warning:
        print(f"warning: {warning} (--zoom {args.zoom:g}, --size {args.size})", file=sys.stderr)
    print(format_rmse_table(result))
    return 0
