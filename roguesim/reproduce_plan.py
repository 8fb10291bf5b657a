"""The chain `roguesim reproduce` runs: each step a library call, shown as the documented `roguesim`
command (`generate`, `train`, `evaluate`) that does the same."""

from __future__ import annotations

import dataclasses
import shlex
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roguesim.predictor.train import TrainSettings
from roguesim.reproduce_settings import DATASETS, HELDOUT_SET, QUICK_DATASETS, WEIGHTS, WeightsSpec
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
    steps: list[Step] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        self.steps = self._build()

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
            if (w.source != "ngsim" or self.ngsim is not None) and not (self.quick and w.split == "window")
        ]

    def _source(self, spec: WeightsSpec) -> Path:
        if spec.source != "ngsim":
            return self.dataset_dir(spec.source)
        assert self.ngsim is not None, "weights() lists NGSIM weights only with an NGSIM file"
        return self.ngsim

    def _build(self) -> list[Step]:
        quiet = () if self.progress else ("--no-progress",)
        datasets = QUICK_DATASETS if self.quick else DATASETS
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
        return steps
