"""`roguesim train`: fit the MNN on NGSIM or a generated dataset, with a vehicle-level split."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from roguesim.track_sources import (
    NGSIM_MIN_DURATION,
    add_track_source_arguments,
    load_recording,
    load_training_tracks,
)


def _field_type(f) -> type:
    text = str(f.type)
    if text.startswith("tuple"):
        return tuple
    return {"int": int, "float": float, "str": str}[text.split(" ")[0]]


def _comma_list(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(",") if part.strip())


def add_settings_arguments(p: argparse.ArgumentParser) -> None:
    """One option per `TrainSettings` field, its help and choices taken from the field's metadata.

    Defaults are None here: what is not given comes from `TrainSettings.for_model(--model)`.
    """
    import dataclasses

    from roguesim.predictor.train import TrainSettings

    paper = TrainSettings()
    horizon = TrainSettings.for_model("horizon")
    group = p.add_argument_group("training settings (TrainSettings)")
    for f in dataclasses.fields(TrainSettings):
        kind = _field_type(f)
        flag = "--" + f.name.replace("_", "-")
        shown_p, shown_h = getattr(paper, f.name), getattr(horizon, f.name)
        if kind is tuple:
            shown_p, shown_h = ",".join(shown_p) or "none", ",".join(shown_h) or "none"
        if f.name == "model" or shown_p == shown_h:
            default = f"{shown_p}"
        else:
            default = f"paper {shown_p}; horizon {shown_h}"
        group.add_argument(
            flag,
            dest=f.name,
            type=_comma_list if kind is tuple else kind,
            choices=f.metadata.get("choices"),
            default=None,
            metavar="A,B" if kind is tuple else None,
            help=f"{f.metadata['help']} ({default})",
        )


def settings_from_args(args: argparse.Namespace):
    """The `TrainSettings` the given options describe (library errors name the field)."""
    import dataclasses

    from roguesim.predictor.train import TrainSettings

    given = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(TrainSettings)
        if getattr(args, f.name, None) is not None and f.name != "model"
    }
    return TrainSettings.for_model(args.model or "paper", **given)


def add_parser(subparsers) -> None:
    """Register `train` and its options."""
    from roguesim.predictor.protocol import SPLITS

    p = subparsers.add_parser(
        "train",
        help="train the Memory Neuron Network on trajectory data",
        description="Train the MNN with the paper's per-sample rule on the training side of a "
        "seeded split (by vehicle or by recording window); the weights file records the split "
        "and holds the interaction-aware ridge fitted on the same training tracks.",
    )
    add_track_source_arguments(p)
    p.add_argument(
        "--min-duration",
        type=float,
        default=NGSIM_MIN_DURATION,
        metavar="S",
        help="with --ngsim: skip track parts shorter than S seconds "
        f"({NGSIM_MIN_DURATION:g}: train on every part; windows still need 8 s)",
    )
    p.add_argument("--out", metavar="W.npz", required=True, help="weights file to write")
    p.add_argument(
        "--test-fraction",
        type=float,
        default=0.2,
        metavar="F",
        help="fraction of vehicles (or recording windows) held out for evaluation (0.2)",
    )
    p.add_argument(
        "--split",
        choices=SPLITS,
        default="vehicle",
        help="split unit: vehicle, or recording window (tracks' time spans; no training track "
        "overlaps a test window in time) (vehicle)",
    )
    add_settings_arguments(p)
    mnn = p.add_argument_group("--model mnn (the sequence MNN)")
    mnn.add_argument(
        "--hidden-choices",
        type=_int_list,
        default=None,
        metavar="H,H",
        help="hidden sizes tried, the best by validation loss kept (64,128; --hidden H: just H)",
    )
    mnn.add_argument(
        "--modes", type=_int_list, default=None, metavar="K,K", help="modes tried, chosen by validation (6)"
    )
    mnn.add_argument(
        "--max-seconds", type=float, default=None, metavar="S", help="wall-clock bound per fit (900)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas, got {text!r}") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def seq_settings_from_args(args: argparse.Namespace):
    """The `SeqSettings` of `--model mnn` (hidden candidates, modes, epochs, seed, time bound)."""
    import dataclasses

    from roguesim.predictor.seqtrain import SeqSettings

    base = SeqSettings()
    hidden = args.hidden_choices or ((args.hidden,) if getattr(args, "hidden", None) else base.hidden)
    changes: dict[str, Any] = {"seed": int(args.seed or 0)}
    if getattr(args, "epochs", None):
        changes["max_epochs"] = int(args.epochs)
    if args.max_seconds:
        changes["max_seconds"] = float(args.max_seconds)
    fit = dataclasses.replace(base.fit, **changes)
    return dataclasses.replace(base, hidden=tuple(hidden), modes=tuple(args.modes or base.modes), fit=fit)


def run_seq(args: argparse.Namespace) -> int:
    """`train --model mnn`: split, train the sequence MNN with its references, save (format 3)."""
    from roguesim.predictor.seqtrain import train_seq_split
    from roguesim.predictor.weights_io import save_model

    settings = seq_settings_from_args(args)
    recording, sources = load_recording(args)
    echo = (lambda s: None) if args.no_progress else (lambda s: print(s, file=sys.stderr, flush=True))
    model = train_seq_split(
        recording, sources, settings, args.split, args.test_fraction, int(args.seed or 0), echo=echo
    )
    path = save_model(model, args.out)
    chosen, split = model.settings["chosen"], model.provenance["split"]
    print(
        f"wrote {path}: sequence MNN, hidden {chosen['hidden']}, {chosen['modes']} modes, "
        f"{model.settings['seconds']:.1f} s of training on {split['n_train_vehicles']} vehicles "
        f"({split['n_test_vehicles']} held out)"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    """Load, split, train, save; print where the weights went."""
    from roguesim.outputs import check_output_file
    from roguesim.predictor import save_weights
    from roguesim.predictor.protocol import train_with_split
    from roguesim.predictor.weights_io import check_weights_path

    # Before loading and training, not after: a writable .npz name that is not the NGSIM input (in a
    # dataset directory it is fine: no dataset file ends in .npz).
    check_weights_path(args.out)
    check_output_file(args.out, "--out", inputs=[args.ngsim] if args.ngsim else [])
    if args.model == "mnn":
        return run_seq(args)

    settings = settings_from_args(args)
    tracks, sources = load_training_tracks(args)
    params = train_with_split(
        tracks,
        settings,
        test_fraction=args.test_fraction,
        seed=settings.seed,
        sources=sources,
        progress=not args.no_progress,
        split=args.split,
    )
    path = save_weights(params, args.out)
    split = params.provenance["split"]
    print(
        f"wrote {path}: {params.settings['updates']} updates in "
        f"{params.settings['seconds']:.1f} s on {split['n_train_vehicles']} vehicles "
        f"({split['n_test_vehicles']} held out), "
        + (
            f"one-step RMSE {params.settings['final_one_step_rmse']:.4f} m"
            if params.kind == "paper"
            else f"RMSE at {settings.horizon_s:g} s {params.settings['final_horizon_rmse']:.3f} m (training)"
        )
    )
    return 0
