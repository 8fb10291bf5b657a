"""`roguesim reproduce`: regenerate the datasets, weights and results tables from scratch."""

from __future__ import annotations

import argparse
import sys


def add_parser(subparsers) -> None:
    """Register `reproduce` and its options."""
    p = subparsers.add_parser(
        "reproduce",
        help="regenerate datasets, weights and results tables from scratch",
        description="Run the documented chain: generate the paper, large and held-out datasets, "
        "train every weights file (synthetic default, paper preset with both "
        "schedules, NGSIM, the sequence MNN's synthetic-seq and ngsim-seq), evaluate "
        "each on held-out data against the baselines, "
        "check the live look-ahead in the env, write results.md/results.json and "
        "compare the reproduced weights with the packaged ones. Prints progress and "
        "the total time.",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output directory for datasets, weights, tables and figures",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="tiny datasets and a few epochs: checks the chain in well under a minute",
    )
    p.add_argument(
        "--workers", type=int, default=1, metavar="W", help="generate: parallel worker processes (1)"
    )
    p.add_argument(
        "--ngsim",
        default=None,
        metavar="FILE",
        help="NGSIM trajectory CSV for the NGSIM weights and table (without it they are skipped)",
    )
    p.add_argument("--no-ngsim", action="store_true", help="skip the NGSIM weights and table (the default)")
    p.add_argument(
        "--only",
        default=None,
        metavar="NAME,NAME",
        help="train and evaluate only these weights (e.g. synthetic-seq,ngsim-seq: the sequence MNN "
        "retrained on today's traffic), generating only the datasets they read",
    )
    p.add_argument("--no-online", action="store_true", help="skip the live check in the env")
    p.add_argument("--dry-run", action="store_true", help="print the commands and stop")
    p.add_argument("--progress", action="store_true", help="show the sub-commands' progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the chain (or list it) and print the results document."""
    from pathlib import Path

    from roguesim.reproduce import Plan, reproduce

    ngsim = None if args.no_ngsim else args.ngsim
    only = None if args.only is None else tuple(n.strip() for n in args.only.split(",") if n.strip())
    if args.dry_run:
        plan = Plan(
            Path(args.out),
            quick=args.quick,
            workers=args.workers,
            ngsim=None if ngsim is None else Path(ngsim),
            progress=args.progress,
            only=only,
        )
        for step in plan.steps:
            print(step.command)
        return 0
    results = reproduce(
        args.out,
        quick=args.quick,
        workers=args.workers,
        ngsim=ngsim,
        online=not args.no_online,
        progress=args.progress,
        only=only,
    )
    sys.stdout.write((Path(results["out"]) / "results.md").read_text(encoding="utf-8"))
    return 0
