"""The chain `roguesim reproduce` runs: each step a library call, shown as the documented `roguesim`
command (`generate`, `train`, `evaluate`) that does the same."""

from __future__ import annotations

import dataclasses
import shlex
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roguesim.errors import RoguesimError
from roguesim.predictor.seqtrain import SeqSettings
from roguesim.predictor.train import TrainSettings
from roguesim.reproduce_settings import (
    DATASETS,
    HELDOUT_SET,
    QUICK_DATASETS,
    QUICK_SEQ_TRAIN,
    SEQ_WEIGHTS,
    WEIGHTS,
    SeqWeightsSpec,
    WeightsSpec,
)
from roguesim.track_sources import NGSIM_MIN_DURATION, load_tracks


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _value(value: Any) -> str:
    if isinstance(value, tuple):
        return ",".join(value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def train_options(settings: TrainSettings) -> tuple[str, ...]:
    """`roguesim train` options that give exactly `settings` (every field, from its definition)."""
    out: list[str] = []
    for f in dataclasses.fields(TrainSettings):
        value = getattr(settings, f.name)
        if value is None or f.name == "backend" or (isinstance(value, tuple) and not value):
            continue
        out += [_flag(f.name), _value(value)]
    return tuple(out)


def seq_train_options(settings: SeqSettings) -> tuple[str, ...]:
    """`roguesim train --model mnn` options that give `settings` (what the command lets one set)."""
    fit = settings.fit
    return (
        "--model", "mnn",
        "--hidden-choices", ",".join(map(str, settings.hidden)),
        "--modes", ",".join(map(str, settings.modes)),
        "--epochs", str(fit.max_epochs),
        "--max-seconds", _value(float(fit.max_seconds)),
        "--seed", str(fit.seed),
    )  # fmt: skip


def generate_options(options: dict[str, Any]) -> tuple[str, ...]:
    """`roguesim generate` options for a DATASETS entry."""
    out: list[str] = []
    for key, value in options.items():
        out += [_flag(key), _value(value)]
    return tuple(out)


@dataclass(frozen=True)
class Step:
    """One step of the chain: a library call, shown as the `roguesim` command that does the same."""

    title: str
    argv: tuple[str, ...]
    run: Callable[[], Any]

    @property
    def command(self) -> str:
        """The equivalent shell command line."""
        return "roguesim " + " ".join(shlex.quote(a) for a in self.argv)


def _quick_settings(settings: TrainSettings, epochs: int) -> TrainSettings:
    return dataclasses.replace(settings, epochs=epochs)


def generate_step(out: Path, options: dict[str, Any], workers: int, progress: bool) -> Callable[[], Any]:
    """`roguesim generate --resume` as a library call."""

    def run() -> Any:
        from roguesim.generate import generate_dataset, settings_from_options

        return generate_dataset(
            out, settings_from_options(**options), workers=workers, resume=True, progress=progress
        )

    return run


def train_step(
    spec: WeightsSpec, settings: TrainSettings, source: Path, out: Path, progress: bool
) -> Callable[[], Any]:
    """`roguesim train` as a library call: load, split, train, save."""

    def run() -> Any:
        from roguesim.predictor import save_weights
        from roguesim.predictor.protocol import train_with_split

        tracks, sources = load_tracks(spec.source, source, NGSIM_MIN_DURATION)
        params = train_with_split(
            tracks,
            settings,
            test_fraction=spec.test_fraction,
            seed=settings.seed,
            sources=sources,
            progress=progress,
            split=spec.split,
        )
        return save_weights(params, out)

    return run


def seq_train_step(spec: SeqWeightsSpec, settings: SeqSettings, source: Path, out: Path) -> Callable[[], Any]:
    """`roguesim train --model mnn` as a library call: load the recording, split, train, save."""

    def run() -> Any:
        from roguesim.predictor.seqtrain import train_seq_split
        from roguesim.predictor.weights_io import save_model
        from roguesim.recording import load_recording

        ngsim = source if spec.source == "ngsim" else None
        recording, sources = load_recording(ngsim=ngsim, data=None if ngsim else source)
        model = train_seq_split(
            recording, sources, settings, spec.split, spec.test_fraction, settings.fit.seed
        )
        return save_model(model, out)

    return run


def seq_evaluate_step(kind: str, source: Path, weights: Path, capture: Path) -> Callable[[], Any]:
    """`roguesim evaluate --json --weights <sequence MNN>` as a library call; JSON to `capture`."""

    def run() -> Any:
        from roguesim.evaluation_json import evaluation_json, min_duration_of
        from roguesim.predictor.protocol import select_evaluation_tracks
        from roguesim.predictor.seqeval import evaluate_seq
        from roguesim.predictor.weights_io import load_model
        from roguesim.recording import load_recording

        model = load_model(weights)
        ngsim = source if kind == "ngsim" else None
        recording, _ = load_recording(
            ngsim=ngsim, data=None if ngsim else source, min_duration=min_duration_of(model, None)
        )
        chosen, subset = select_evaluation_tracks(model, recording.tracks)  # type: ignore[arg-type]
        result = evaluate_seq(model, recording, chosen, subset=subset)
        capture.parent.mkdir(parents=True, exist_ok=True)
        capture.write_text(evaluation_json(result, str(weights)) + "\n", encoding="utf-8")
        return result

    return run


def evaluate_step(
    kind: str, source: Path, weights: Path, capture: Path, plot: Path | None
) -> Callable[[], Any]:
    """`roguesim evaluate --json [--plot]` as a library call; the JSON object goes to `capture`."""

    def run() -> Any:
        from roguesim.evaluation_json import evaluation_json, min_duration_of
        from roguesim.predictor import load_weights
        from roguesim.predictor.protocol import evaluate, select_evaluation_tracks

        params = load_weights(weights)
        tracks, _ = load_tracks(kind, source, min_duration_of(params, None))
        chosen, subset = select_evaluation_tracks(params, tracks)
        result = evaluate(params, chosen, subset=subset)
        capture.parent.mkdir(parents=True, exist_ok=True)
        capture.write_text(evaluation_json(result, str(weights)) + "\n", encoding="utf-8")
        if plot is not None:
            from roguesim.plots import plot_evaluation

            plot_evaluation(result, plot)
        return result

    return run


@dataclass
class Plan:
    """The whole chain for one output directory."""

    out: Path
    quick: bool = False
    workers: int = 1
    ngsim: Path | None = None
    progress: bool = False
    only: tuple[str, ...] | None = None  # weights names to train and evaluate (None: all)
    steps: list[Step] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        if self.only is not None:
            known = {w.name for w in WEIGHTS} | {w.name for w in SEQ_WEIGHTS}
            unknown = sorted(set(self.only) - known)
            if unknown:
                raise RoguesimError(
                    f"--only: no weights named {unknown[0]!r} (known: {', '.join(sorted(known))})"
                )
        self.steps = self._build()

    def _wanted(self, name: str) -> bool:
        return self.only is None or name in self.only

    def dataset_dir(self, name: str) -> Path:
        """Where dataset `name` goes."""
        return self.out / "data" / name

    def weights_path(self, name: str) -> Path:
        """Where weights `name` go."""
        return self.out / "weights" / f"{name}.npz"

    def eval_path(self, name: str) -> Path:
        """Where the evaluation JSON of weights `name` goes."""
        return self.out / "eval" / f"{name}.json"

    def weights(self) -> list[WeightsSpec]:
        """The weights this plan trains (NGSIM only with an NGSIM file; --quick leaves out the
        recording-window split, which needs a recording of several time spans)."""
        return [
            w
            for w in WEIGHTS
            if (w.source != "ngsim" or self.ngsim is not None)
            and not (self.quick and w.split == "window")
            and self._wanted(w.name)
        ]

    def seq_weights(self) -> list[SeqWeightsSpec]:
        """The sequence-MNN weights this plan trains (same rules as `weights`)."""
        return [
            w
            for w in SEQ_WEIGHTS
            if (w.source != "ngsim" or self.ngsim is not None)
            and not (self.quick and w.split == "window")
            and self._wanted(w.name)
        ]

    def datasets(self) -> dict[str, dict[str, Any]]:
        """The datasets to generate: all of them, or with --only those its weights read (and the
        held-out set, which every synthetic evaluation reads)."""
        every = QUICK_DATASETS if self.quick else DATASETS
        if self.only is None:
            return dict(every)
        used = {w.source for w in self.weights()} | {w.source for w in self.seq_weights()}
        used.discard("ngsim")
        return {name: opts for name, opts in every.items() if name in used or (used and name == HELDOUT_SET)}

    def _source(self, spec: WeightsSpec | SeqWeightsSpec) -> Path:
        if spec.source != "ngsim":
            return self.dataset_dir(spec.source)
        assert self.ngsim is not None, "weights() lists NGSIM weights only with an NGSIM file"
        return self.ngsim

    def _build(self) -> list[Step]:
        quiet = () if self.progress else ("--no-progress",)
        datasets = self.datasets()
        steps = [
            Step(
                f"generate dataset {name!r}",
                (
                    "generate",
                    "--out",
                    str(self.dataset_dir(name)),
                    *generate_options(opts),
                    "--workers",
                    str(self.workers),
                    "--resume",
                    *quiet,
                ),
                generate_step(self.dataset_dir(name), opts, self.workers, self.progress),
            )
            for name, opts in datasets.items()
        ]
        for spec in self.weights():
            settings = spec.settings
            if self.quick:
                settings = _quick_settings(settings, 20 if spec.name == "paper-protocol" else 3)
            source = self._source(spec)
            flag = "--ngsim" if spec.source == "ngsim" else "--data"
            argv = (
                "train",
                flag,
                str(source),
                "--out",
                str(self.weights_path(spec.name)),
                *train_options(settings),
                "--test-fraction",
                _value(spec.test_fraction),
                *(("--split", spec.split) if spec.split != "vehicle" else ()),
                *quiet,
            )
            steps.append(
                Step(
                    f"train weights {spec.name!r} ({spec.description})",
                    argv,
                    train_step(spec, settings, source, self.weights_path(spec.name), self.progress),
                )
            )
        steps += self._seq_train_steps(quiet)
        for spec in self.weights():
            if spec.source == "ngsim":
                kind, source = "ngsim", self._source(spec)
                plot = self.out / "rmse_ngsim.png" if spec.name == "ngsim" else None
            else:
                kind, source = "dataset", self.dataset_dir(HELDOUT_SET)
                plot = self.out / "rmse_synthetic.png" if spec.name == "synthetic" else None
            flag = "--ngsim" if kind == "ngsim" else "--data"
            argv = (
                "evaluate",
                flag,
                str(source),
                "--weights",
                str(self.weights_path(spec.name)),
                "--json",
                *(("--plot", str(plot)) if plot else ()),
            )
            steps.append(
                Step(
                    f"evaluate weights {spec.name!r}",
                    argv,
                    evaluate_step(
                        kind, source, self.weights_path(spec.name), self.eval_path(spec.name), plot
                    ),
                )
            )
        return steps + self._seq_evaluate_steps()

    def _seq_train_steps(self, quiet: tuple[str, ...]) -> list[Step]:
        """`train --model mnn` of every sequence-MNN weights file."""
        steps = []
        for spec in self.seq_weights():
            settings = QUICK_SEQ_TRAIN if self.quick else spec.settings
            source = self._source(spec)
            argv = (
                "train",
                "--ngsim" if spec.source == "ngsim" else "--data",
                str(source),
                "--out",
                str(self.weights_path(spec.name)),
                *seq_train_options(settings),
                "--test-fraction",
                _value(spec.test_fraction),
                *(("--split", spec.split) if spec.split != "vehicle" else ()),
                *quiet,
            )
            run = seq_train_step(spec, settings, source, self.weights_path(spec.name))
            steps.append(Step(f"train weights {spec.name!r} ({spec.description})", argv, run))
        return steps

    def _seq_evaluate_steps(self) -> list[Step]:
        """`evaluate --json` of every sequence-MNN weights file (NGSIM: its own held-out windows)."""
        steps = []
        for spec in self.seq_weights():
            kind = "ngsim" if spec.source == "ngsim" else "dataset"
            source = self._source(spec) if kind == "ngsim" else self.dataset_dir(HELDOUT_SET)
            weights, capture = self.weights_path(spec.name), self.eval_path(spec.name)
            flag = "--ngsim" if kind == "ngsim" else "--data"
            argv = ("evaluate", flag, str(source), "--weights", str(weights), "--json")
            steps.append(
                Step(
                    f"evaluate weights {spec.name!r}", argv, seq_evaluate_step(kind, source, weights, capture)
                )
            )
        return steps
