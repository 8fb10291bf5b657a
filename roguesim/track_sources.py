"""Where training and evaluation tracks come from: an NGSIM file or a generated dataset, as
`roguesim train`, `roguesim evaluate` and `roguesim reproduce` read them (`--ngsim FILE | --data DIR`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roguesim.errors import RoguesimError

# NGSIM track parts shorter than a 3 s + 5 s window still teach the network (it trains on whole
# tracks); keeping them gave lower validation RMSE on the dev sample (see the README).
NGSIM_MIN_DURATION = 0.0


def add_track_source_arguments(p: argparse.ArgumentParser) -> None:
    """`--ngsim FILE | --data DIR` and `--all-vehicles`, as `load_training_tracks` reads them."""
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--ngsim", metavar="FILE", help="NGSIM trajectory file (CSV layout or .txt)")
    src.add_argument("--data", metavar="DIR", help="dataset written by `roguesim generate`")
    p.add_argument(
        "--all-vehicles", action="store_true", help="with --data: every vehicle, not only the rogue ones"
    )


def load_tracks(
    kind: str, source: str | Path, min_duration: float, rogue_only: bool = True, verbose: bool = False
) -> tuple[list, list[dict]]:
    """Tracks and source descriptions of an NGSIM file (`kind` "ngsim") or a dataset directory
    (`kind` "dataset": its rogue vehicles, or every vehicle without `rogue_only`)."""
    if kind == "ngsim":
        from roguesim.predictor.ngsim import load_ngsim

        data = load_ngsim(source, min_duration=min_duration)
        if verbose:
            print(
                f"{source}: {len(data.tracks)} tracks from {data.vehicles} vehicles "
                f"({data.rows} rows, {data.duplicate_rows} duplicate rows dropped, "
                f"{data.skipped_short} track parts under {min_duration:g} s skipped)",
                file=sys.stderr,
            )
        return data.tracks, [dict(data.provenance(), kind="ngsim", min_duration=min_duration)]
    from roguesim.dataset import load_tracks as dataset_tracks

    tracks = dataset_tracks(source, rogue_only=rogue_only)
    if not tracks:
        raise RoguesimError(f"{source}: the dataset holds no {'rogue ' if rogue_only else ''}vehicle tracks")
    return tracks, [
        {"kind": "dataset", "name": Path(source).name, "rogue_only": rogue_only, "tracks": len(tracks)}
    ]


def load_training_tracks(
    args: argparse.Namespace, verbose: bool = True, min_duration: float | None = None
) -> tuple[list, list[dict]]:
    """Tracks and source descriptions from the options `add_track_source_arguments` registered."""
    if args.ngsim:
        if min_duration is None:
            min_duration = args.min_duration
        return load_tracks("ngsim", args.ngsim, min_duration, verbose=verbose)
    return load_tracks("dataset", args.data, 0.0, rogue_only=not args.all_vehicles)
