"""`roguesim generate`: write a synthetic rogue-traffic dataset (Parquet or CSV, 20 Hz)."""

from __future__ import annotations

import argparse

# Library argument names -> this command's flags, for error messages.
FLAGS = {
    "GenerateSettings.episodes": "--episodes",
    "GenerateSettings.duration": "--duration",
    "GenerateSettings.rogues": "--rogues",
    "GenerateSettings.normals": "--normals",
    "GenerateSettings.seed": "--seed",
    "GenerateSettings.fmt": "--format",
    "GenerateSettings.frequency": "--frequency",
    "settings_from_options.preset": "--preset",
    "generate_dataset.workers": "--workers",
    "generate_dataset.backend": "--backend",
    "generate_dataset.resume": "--resume",
    "generate_dataset.out": "--out",
    "export_ngsim.out": "--ngsim",
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register `generate` and its options."""
    p = subparsers.add_parser(
        "generate",
        help="generate a rogue-traffic dataset (one row per vehicle per frame)",
        description="Run rogue-highway-v0 episodes as a pure traffic simulator (ego on autopilot) and "
        "write one row per vehicle per frame, with a metadata file per episode. The output "
        "is byte-identical for the same seed whatever --workers or --backend.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="dataset directory (created if absent)")
    p.add_argument("--episodes", type=int, metavar="N", help="number of episodes (default 1)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds per episode (default 60)")
    p.add_argument("--rogues", type=int, metavar="R", help="rogue vehicles per episode (default 20)")
    p.add_argument("--normals", type=int, metavar="M", help="normal vehicles per episode (default 80)")
    p.add_argument(
        "--seed", type=int, metavar="S", help="base seed; episode i's seed derives from it and i (default 0)"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="W",
        help="parallel worker processes (local) or tasks in flight (ray) (default 1)",
    )
    p.add_argument(
        "--format", dest="fmt", choices=("parquet", "csv"), help="data file format (default parquet)"
    )
    p.add_argument(
        "--preset",
        choices=("paper",),
        help="paper: 20 rogue vehicles, 60 s, 20 Hz, as in the paper (explicit flags override)",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="scenario file (TOML or JSON) of rogue-highway-v0 config keys and scripted events "
        "(docs/scenario.md); its duration and vehicle counts are defaults the flags override",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted run in DIR (same settings); complete episodes are kept",
    )
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local processes, or a Ray cluster (RAY_ADDRESS, or a local one) (default local)",
    )
    p.add_argument("--ngsim", metavar="FILE", help="also export the dataset to one NGSIM-layout CSV file")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate (or resume) the dataset, optionally export it to NGSIM CSV, print a summary line."""
    from roguesim import progress
    from roguesim.generate import generate_dataset, settings_from_options
    from roguesim.outputs import check_output_file

    settings = settings_from_options(
        episodes=args.episodes,
        duration=args.duration,
        rogues=args.rogues,
        normals=args.normals,
        seed=args.seed,
        fmt=args.fmt,
        preset=args.preset,
        scenario=args.config,
    )
    if args.ngsim:  # checked before the long work, not after
        check_output_file(args.ngsim, "export_ngsim.out", [args.out])
    summary = generate_dataset(
        args.out,
        settings,
        workers=args.workers,
        backend=args.backend,
        resume=args.resume,
        progress=progress.wanted(args.no_progress),
    )
    print(
        f"{summary.directory}: {summary.episodes} episodes ({summary.written} written, "
        f"{summary.skipped} already complete), {summary.rows} rows, {summary.bytes / 1e6:.1f} MB written "
        f"in {summary.seconds:.1f} s"
    )
    if args.ngsim:
        from roguesim.ngsim_export import export_ngsim

        export = export_ngsim(args.out, args.ngsim)
        print(
            f"{export.path}: NGSIM layout, {export.rows} rows, {export.vehicles} vehicles, "
            f"{export.episodes} episodes"
        )
    return 0
