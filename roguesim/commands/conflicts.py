"""`roguesim conflicts`: score the look-aheads' conflict warnings against the conflicts that happened."""

from __future__ import annotations

import argparse
import json

from roguesim.predictor.conflict_criterion import DEFAULT_THRESHOLD


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `conflicts`."""
    p = subparsers.add_parser(
        "conflicts",
        help="recall and false alarms of MNN vs constant-velocity conflict warnings",
        description="Run episodes of rogue-highway-v0 with the online MNN (the sequence MNN "
        "synthetic-seq by default); at every step predict conflicts on the events' own criterion "
        "(same lane, bumper gap < 1 m or time to collision < 1.5 s) from the rogues' MNN look-aheads "
        "(a risk: the probability of the modes in conflict) and, on the same steps, from their "
        "constant-velocity paths; score both against the real near-misses and crashes involving a "
        "rogue: recall at 1 s and 2 s lead (with a bootstrap interval), false alarms per simulated "
        "minute, median lead time, at the default threshold and as curves (MNN over the risk "
        "threshold, CV over a scale of both thresholds), and the risk's calibration.",
    )
    p.add_argument("--episodes", type=int, default=20, metavar="N", help="episodes (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first episode's seed (default 0)")
    p.add_argument(
        "--duration", type=float, default=60.0, metavar="S", help="seconds per episode (default 60)"
    )
    p.add_argument(
        "--weights",
        metavar="W",
        default="synthetic-seq",
        help="weights file or packaged name (default: synthetic-seq, the sequence MNN with modes)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=DEFAULT_THRESHOLD,
        metavar="R",
        help=f"risk at which the MNN warns, for the default fields (default {DEFAULT_THRESHOLD:g})",
    )
    p.add_argument(
        "--min-events",
        type=int,
        default=60,
        metavar="N",
        help="run more episodes (up to 4x --episodes) until this many events (default 60)",
    )
    p.add_argument("--plot", default=None, metavar="FILE.png", help="also draw the curves to this PNG")
    p.add_argument(
        "--margin",
        type=float,
        default=1.0,
        metavar="M",
        help="predicted conflict: bumper gap below M metres (or TTC < 1.5 s) (default 1)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


# Library names in error messages -> this command's flags (roguesim.cli swaps them in).
FLAGS = {
    **{
        f"StudySettings.{name}": f"--{name}"
        for name in ("episodes", "seed", "duration", "margin", "threshold")
    },
    "StudySettings.min_events": "--min-events",
}


def run(args: argparse.Namespace) -> int:
    """Run the study and print its table or JSON."""
    from roguesim import progress
    from roguesim.conflict_study import StudySettings, format_study, plot_curves, run_conflict_study
    from roguesim.plots import check_plot_path

    settings = StudySettings(
        episodes=args.episodes,
        seed=args.seed,
        duration=args.duration,
        weights=args.weights,
        margin=args.margin,
        threshold=args.threshold,
        min_events=args.min_events,
    )
    settings.check()
    if args.plot is not None:
        check_plot_path(args.plot)  # before any work
    bar = (
        progress.bar(total=settings.episodes, desc="conflicts", unit="episode")
        if progress.wanted(args.no_progress)
        else None
    )
    try:
        result = run_conflict_study(
            settings, progress=None if bar is None else lambda done, _: bar.update(done - bar.n)
        )
    finally:
        if bar is not None:
            bar.close()
    if args.plot is not None:
        plot_curves(result, args.plot)
    print(json.dumps(result, allow_nan=False) if args.json else format_study(result))
    return 0
