"""`roguesim stats`: the realism report of a dataset, an NGSIM file or freshly simulated episodes."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from roguesim.errors import RoguesimError

if TYPE_CHECKING:
    from roguesim.realism import Trajectories


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `stats` and its options."""
    p = subparsers.add_parser(
        "stats",
        help="realism report: speeds, headways, lane changes, lateral noise, conflicts, rogue signatures",
        description="Print the realism report of traffic: speeds over time, headways by speed band, "
        "lane-change rates, lane use by class, lateral noise, crash and near-miss rates by behaviour and "
        "each rogue behaviour's signature. The source is a generated dataset (--data), an NGSIM "
        "trajectory file (--ngsim), or N episodes simulated on the spot (--episodes), which also "
        "checks the scenario's realism targets (met/missed).",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="DIR", help="a dataset written by `roguesim generate`")
    src.add_argument("--ngsim", metavar="FILE", help="an NGSIM trajectory CSV (e.g. US-101)")
    src.add_argument(
        "--episodes", type=int, metavar="N", help="simulate N default episodes (ego on autopilot)"
    )
    p.add_argument(
        "--seed", type=int, default=None, metavar="S", help="first episode seed with --episodes (0)"
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="episode length with --episodes (60 s)"
    )
    p.add_argument("--rogues-off", action="store_true", help="with --episodes: no rogue vehicles")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plot", metavar="FILE.png", help="also draw speeds over time and headway histograms")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    """Print the realism report of the chosen source (and the targets of simulated traffic)."""
    from roguesim.plots import check_plot_path, plot_report
    from roguesim.realism import report
    from roguesim.realism_format import format_report, report_json
    from roguesim.realism_targets import targets

    if args.plot:
        check_plot_path(args.plot)
    traj, extra, title = _source(args)
    rep = report(traj)
    rows = targets(rep, extra) if args.ngsim is None else None
    print(report_json(rep, extra, rows) if args.json else format_report(rep, title, rows))
    if args.plot:
        plot_report(rep, traj, args.plot)


# Bounds on a simulated report: the trajectories are held in memory while it is measured.
MAX_EPISODES = 1000
MAX_DURATION = 3600.0  # [s]


def _source(args: argparse.Namespace) -> tuple[Trajectories, dict, str]:
    """(trajectories, the simulator's extra counts, report title) of --episodes, --data or --ngsim."""
    if args.episodes is None:
        # Options of simulated episodes mean nothing for a dataset or a file: say so, not ignore them.
        given = [f for f, v in (("--seed", args.seed), ("--duration", args.duration)) if v is not None]
        given += ["--rogues-off"] if args.rogues_off else []
        if given:
            raise RoguesimError(f"{given[0]}: only with --episodes (a dataset or an NGSIM file has its own)")
    if args.episodes is not None:
        from roguesim.stopping_test import stopping_margins
        from roguesim.traffic_stats import simulate

        args.seed = 0 if args.seed is None else args.seed
        args.duration = 60.0 if args.duration is None else args.duration
        if not 1 <= args.episodes <= MAX_EPISODES:
            raise RoguesimError(f"--episodes {args.episodes}: expected 1..{MAX_EPISODES}")
        if not 0 < args.duration <= MAX_DURATION:
            raise RoguesimError(
                f"--duration {args.duration:g}: expected a number of seconds in (0, {MAX_DURATION:g}]"
            )
        traj, extra = simulate(args.episodes, args.seed, args.duration, rogues=not args.rogues_off)
        extra["stopping_min_margin"] = min(stopping_margins().values())
        title = (
            f"realism report: {args.episodes} simulated episodes x {args.duration:g} s from seed {args.seed}"
            + (", rogues off" if args.rogues_off else "")
        )
        return traj, extra, title
    if args.data is not None:
        from roguesim.traffic_stats import from_dataset

        return from_dataset(args.data), {}, f"realism report: dataset {args.data}"
    from roguesim.ngsim_trajectories import from_ngsim

    return from_ngsim(args.ngsim), {}, f"realism report: NGSIM file {args.ngsim}"
