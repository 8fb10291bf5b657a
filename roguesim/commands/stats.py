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
    p.add_argument("--seed", type=int, default=0, metavar="S", help="first episode seed with --episodes")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="episode length with --episodes")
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


def _source(args: argparse.Namespace) -> tuple[Trajectories, dict, str]:
    """(trajectories, the simulator's extra counts, report title) of --episodes, --data or --ngsim."""
    if args.episodes is not None:
        from roguesim.stopping_test import stopping_margins
        from roguesim.traffic_stats import simulate

        if args.episodes < 1:
            raise RoguesimError(f"--episodes {args.episodes}: expected at least 1")
        if not args.duration > 0:
            raise RoguesimError(f"--duration {args.duration}: expected a positive number of seconds")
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
