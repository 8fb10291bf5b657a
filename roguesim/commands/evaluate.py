"""`roguesim evaluate`: the MNN and every baseline on the same held-out windows."""

from __future__ import annotations

import argparse

from roguesim.evaluation_json import evaluation_json, min_duration_of
from roguesim.predictor.weights_io import packaged_names
from roguesim.track_sources import add_track_source_arguments, load_training_tracks

# Library names in error messages -> this command's flags (roguesim.cli swaps them in).
FLAGS = {"set allow_overlap=True": "pass --allow-overlap"}


def add_parser(subparsers) -> None:
    """Register `evaluate` and its options."""
    p = subparsers.add_parser(
        "evaluate",
        help="score the MNN and the baselines on 3 s + 5 s windows",
        description="RMSE at 1..5 s (field convention and the paper's formula), ADE, FDE and "
        "window count for the MNN and every baseline on the same windows.",
    )
    p.add_argument(
        "--weights",
        default="synthetic",
        metavar="W",
        help=f"weights file, or a packaged name ({packaged_names()}); default synthetic",
    )
    add_track_source_arguments(p)
    p.add_argument(
        "--min-duration",
        type=float,
        default=None,
        metavar="S",
        help="with --ngsim: skip track parts shorter than S seconds when loading "
        "(default: what the weights were trained with, so the split matches)",
    )
    p.add_argument(
        "--test-fraction",
        type=float,
        default=None,
        metavar="F",
        help="evaluate the test vehicles of this split (default: the weights' own "
        "split when the data trained them, else every track; 1 = every track)",
    )
    p.add_argument("--seed", type=int, default=None, help="seed of that split")
    p.add_argument(
        "--allow-overlap",
        action="store_true",
        help="score vehicles the weights were trained on (leakage; not comparable)",
    )
    p.add_argument(
        "--predictor",
        action="append",
        default=[],
        metavar="MODULE:NAME",
        help="also score your own predictor (an object or class with predict(windows, steps)); repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--plot", metavar="FILE.png", help="also draw RMSE vs horizon and samples")
    p.set_defaults(func=run)


class _Bar:
    """A progress bar over the predictors being run (stderr, only on a terminal, after 2 s)."""

    def __init__(self) -> None:
        import sys

        from tqdm import tqdm

        self._bar = tqdm(
            desc="evaluate", unit="predictor", delay=2.0, file=sys.stderr, disable=not sys.stderr.isatty()
        )
        self._started = False

    def step(self, name: str) -> None:
        if self._started:
            self._bar.update(1)
        self._started = True
        self._bar.set_postfix_str(name)

    def close(self) -> None:
        self._bar.close()


def _progress_bar(enabled: bool) -> _Bar | None:
    return _Bar() if enabled else None


def run(args: argparse.Namespace) -> int:
    """Load weights and data, pick the held-out tracks, evaluate, print (and plot)."""
    from roguesim.predictor.protocol import evaluate, select_evaluation_tracks
    from roguesim.predictor.seqmnn import SeqMNN
    from roguesim.predictor.weights_io import load_model

    if args.plot:
        from roguesim.plots import check_plot_path

        check_plot_path(args.plot)
    from roguesim.predictor.plugins import load_predictors

    own = load_predictors(args.predictor)  # before any data is read: a broken plug-in fails at once
    params = load_model(args.weights)
    recording = None
    if isinstance(params, SeqMNN):
        from roguesim.track_sources import load_recording

        recording, _ = load_recording(args, min_duration=min_duration_of(params, args.min_duration))
        tracks = recording.tracks
    else:
        tracks, _ = load_training_tracks(
            args, verbose=False, min_duration=min_duration_of(params, args.min_duration)
        )
    chosen, subset = select_evaluation_tracks(params, tracks, args.test_fraction, args.seed)  # type: ignore[arg-type]
    bar = _progress_bar(not args.no_progress)
    try:
        if recording is not None:
            from roguesim.predictor.seqeval import evaluate_seq

            result = evaluate_seq(
                params,
                recording,
                chosen,
                allow_overlap=args.allow_overlap,
                subset=subset,
                predictors=own,
                progress=None if bar is None else bar.step,
            )
        else:
            result = evaluate(
                params,
                chosen,
                allow_overlap=args.allow_overlap,
                subset=subset,
                predictors=own,
                progress=None if bar is None else bar.step,
            )
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(evaluation_json(result, args.weights))
    else:
        print(result.table())
        if result.overlap_vehicles:
            print(
                f"\nwarning: {result.overlap_vehicles} evaluated vehicles trained these weights "
                f"(--allow-overlap); these numbers are not comparable"
            )
    if args.plot:
        from roguesim.plots import plot_evaluation

        plot_evaluation(result, args.plot)
    return 0
