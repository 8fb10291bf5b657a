"""The evaluation protocol: vehicle-level split, held-out windows, refusal of leakage.

`train_with_split` records in the weights' provenance which vehicles trained the network and how
the split was drawn; `select_evaluation_tracks` reuses that split when the same data come back,
and `evaluate` refuses (unless allowed) to score windows of any vehicle the network trained on.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from roguesim.predictor.baselines import BASELINES
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.metrics import HORIZONS_S, score
from roguesim.predictor.mnn import MNNParams, mnn_forecast
from roguesim.predictor.plugins import TrajectoryPredictor, run_predictor
from roguesim.predictor.ridge import fit_ridge, ridge_from_json, ridge_to_json
from roguesim.predictor.tracks import Track
from roguesim.predictor.train import TrainSettings, train_mnn
from roguesim.predictor.windows import (
    HISTORY_S,
    HORIZON_S,
    Windows,
    make_windows,
    split_by_vehicle,
    split_by_window,
)

DEFAULT_TEST_FRACTION = 0.2


SPLITS = ("vehicle", "window")


def split_tracks(tracks: Sequence[Track], unit: str, test_fraction: float, seed: int):
    """(train, test) by vehicle or by recording window (windows.split_by_window)."""
    if unit == "window":
        if test_fraction <= 0.0:
            return list(tracks), []
        return split_by_window(tracks, test_fraction, seed)
    if unit != "vehicle":
        raise PredictorError(f"split unit {unit!r}, expected one of {', '.join(SPLITS)}")
    return split_by_vehicle(tracks, test_fraction, seed)


def reference_ridge(tracks: Sequence[Track]) -> dict | None:
    """The interaction-aware ridge fitted on these (training) tracks, as stored; None if no window."""
    names = tracks[0].context_names if tracks else ()
    if not all(t.context_names == names for t in tracks):
        names = ()
    # A linear fit needs far fewer than every window of a large set: a stride keeps it near
    # 50,000 windows (memory stays in the tens of MB).
    dt = tracks[0].dt if tracks else 1.0
    span = round((HISTORY_S + HORIZON_S) / dt)
    total = sum(max(len(t) - span + 1, 0) for t in tracks)
    try:
        windows = make_windows(tracks, stride=max(1, total // 50_000))
    except PredictorError:
        return None
    return ridge_to_json(fit_ridge(windows, names))


def train_with_split(
    tracks: Sequence[Track],
    settings: TrainSettings | None = None,
    *,
    test_fraction: float = DEFAULT_TEST_FRACTION,
    seed: int = 0,
    sources: Sequence[dict] = (),
    progress: bool = True,
    split: str = "vehicle",
) -> MNNParams:
    """Split (seeded) by vehicle or recording window, train on the training side; provenance names
    both sides. The interaction-aware ridge is fitted on the same training tracks and stored."""
    settings = settings or TrainSettings(seed=seed)
    train, test, provenance = split_with_provenance(tracks, split, test_fraction, seed, sources)
    if settings.inputs_from == "cv":
        from roguesim.predictor.context import CONTEXT_NAMES
        from roguesim.predictor.selection import select_context

        candidates = settings.context or CONTEXT_NAMES
        chosen, trace = select_context(train, dataclasses.replace(settings, inputs_from="fixed"), candidates)
        provenance["input_selection"] = {
            "candidates": list(candidates),
            "chosen": list(chosen),
            "trace": trace,
        }
        settings = dataclasses.replace(settings, context=chosen)
    params = train_mnn(train, settings, provenance=provenance, progress=progress)
    ridge = reference_ridge(train)
    return params.replace(references={"ridge": ridge}) if ridge is not None else params


def split_with_provenance(
    tracks: Sequence[Track], split: str, test_fraction: float, seed: int, sources: Sequence[dict]
) -> tuple[list[Track], list[Track], dict]:
    """`split_tracks`, refusing a split with no training vehicle, and the provenance every weights
    file records of it (sources, split, vehicles on each side, training fingerprints)."""
    train, test = split_tracks(tracks, split, test_fraction, seed)
    if not train:
        raise PredictorError(f"test fraction {test_fraction:g} leaves no training vehicle")
    provenance = {
        "sources": [dict(s) for s in sources],
        "split": {
            "unit": split,
            "test_fraction": float(test_fraction),
            "seed": int(seed),
            "n_train_vehicles": len({t.vehicle for t in train}),
            "n_test_vehicles": len({t.vehicle for t in test}),
        },
        "train_vehicles": sorted({t.vehicle for t in train}),
        "test_vehicles": sorted({t.vehicle for t in test}),
        "train_fingerprints": sorted({track_fingerprint(t) for t in train}),
    }
    return list(train), list(test), provenance


def track_fingerprint(track: Track) -> str:
    """A short digest of a track's content (positions to the millimetre, dt), not of its name."""
    digest = hashlib.sha256(np.round(track.positions * 1000.0).astype(np.int64).tobytes())
    digest.update(repr(round(track.dt, 9)).encode())
    return digest.hexdigest()[:16]


def trained_vehicles(params: MNNParams, tracks: Sequence[Track] | None = None) -> set[str]:
    """Vehicles whose data trained these weights.

    Without `tracks`: the names the provenance records. With `tracks`: those of `tracks` that
    trained the weights, decided by content when the weights record fingerprints (a new dataset
    whose vehicles happen to carry the same names, e.g. the same seed with fewer rogues, is not
    training data), else by name (weights written before fingerprints were recorded).
    """
    names = set(params.provenance.get("train_vehicles", []))
    if tracks is None:
        return names
    prints = params.provenance.get("train_fingerprints")
    if isinstance(prints, list):
        known = set(prints)
        return {t.vehicle for t in tracks if track_fingerprint(t) in known}
    return names & {t.vehicle for t in tracks}


def select_evaluation_tracks(
    params: MNNParams, tracks: Sequence[Track], test_fraction: float | None = None, seed: int | None = None
) -> tuple[list[Track], str]:
    """The tracks to evaluate and a description of the choice.

    With neither argument given: if these data overlap the weights' training vehicles and the
    weights record a split, the same split's held-out vehicles; otherwise every track.
    """
    split = params.provenance.get("split") or {}
    described = ""
    if test_fraction is None and seed is None and split:
        if trained_vehicles(params, tracks):
            if float(split["test_fraction"]) <= 0.0:
                # The weights trained on every vehicle of their data: no split to reuse, so
                # every track is scored (and the leakage check decides whether that may run).
                return list(tracks), "every track (the weights' split holds out no vehicle)"
            test_fraction, seed = float(split["test_fraction"]), int(split["seed"])
            unit = str(split.get("unit", "vehicle"))
            described = (
                f"held-out {'recording windows' if unit == 'window' else 'vehicles'} of the weights' "
                f"training split (test fraction {test_fraction:g}, seed {seed})"
            )
            _, test = split_tracks(tracks, unit, test_fraction, seed)
            return test, described
    if test_fraction is None:
        # A seed alone means "that seed's split" at the recorded (or default) fraction.
        test_fraction = 1.0 if seed is None else float(split.get("test_fraction", DEFAULT_TEST_FRACTION))
    seed = 0 if seed is None else int(seed)
    if test_fraction >= 1.0:
        return list(tracks), described or "every track"
    _, test = split_by_vehicle(tracks, test_fraction, seed)
    return test, described or (f"test vehicles of split (test fraction {test_fraction:g}, seed {seed})")


def check_leakage(params: MNNParams, tracks: Sequence[Track], allow_overlap: bool = False) -> list[str]:
    """Vehicles both trained on and being evaluated; raises unless allow_overlap."""
    overlap = sorted(trained_vehicles(params, tracks))
    if overlap and not allow_overlap:
        n_eval = len({t.vehicle for t in tracks})
        raise PredictorError(
            f"leakage: {len(overlap)} of the {n_eval} evaluation vehicles trained these weights "
            f"(e.g. {overlap[0]}); evaluate their held-out split or set allow_overlap=True"
        )
    return overlap


@dataclass
class Evaluation:
    """Scores of the MNN and every baseline on the same windows, plus the predictions."""

    dt: float
    windows: Windows
    scores: dict[str, dict]
    predictions: dict[str, np.ndarray]
    horizons_s: list[float] = field(default_factory=lambda: list(HORIZONS_S))
    subset: str = ""
    overlap_vehicles: int = 0
    by_behaviour: dict = field(default_factory=dict)  # {behaviour: {predictor: rmse}} (synthetic data)
    distribution: dict = field(default_factory=dict)  # the sequence MNN's modes, mode_probs, sigma

    def to_json(self) -> dict:
        """The documented JSON object: dt, windows, predictors{name: rmse, rmse_paper, ade, fde, ...}."""
        out = {
            "dt": self.dt,
            "windows": len(self.windows),
            "vehicles": len(self.windows.vehicles),
            "horizons_s": self.horizons_s,
            "subset": self.subset,
            "overlap_vehicles": self.overlap_vehicles,
            "skipped_short_tracks": self.windows.skipped,
            "predictors": self.scores,
        }
        if self.by_behaviour:
            out["by_behaviour"] = self.by_behaviour
        return out

    def table(self) -> str:
        """Plain-text tables: field RMSE at each horizon with ADE/FDE, then the paper's formula."""
        heads = [f"{h:g} s" for h in self.horizons_s]
        head = (
            f"{len(self.windows)} windows from {len(self.windows.vehicles)} vehicles, "
            f"dt {self.dt:g} s ({self.subset})"
        )
        if self.windows.skipped:
            span_s = (self.windows.history.shape[1] + self.windows.future.shape[1]) * self.dt
            head += f"; {self.windows.skipped} tracks shorter than {span_s:g} s skipped"
        lines = [
            head,
            "",
            "RMSE (m), field convention   " + "".join(f"{h:>7}" for h in heads) + f"{'ADE':>7}{'FDE':>7}",
        ]
        for name, s in self.scores.items():
            lines.append(
                f"  {name:<28}" + "".join(f"{v:7.2f}" for v in s["rmse"]) + f"{s['ade']:7.2f}{s['fde']:7.2f}"
            )
        lines += ["", "RMSE (m), paper's formula     " + "".join(f"{h:>7}" for h in heads)]
        for name, s in self.scores.items():
            lines.append(f"  {name:<28}" + "".join(f"{v:7.2f}" for v in s["rmse_paper"]))
        dist = {name: s for name, s in self.scores.items() if "nll" in s}
        if dist:
            lines += [
                "",
                "NLL (nats), 2-D position       " + "".join(f"{h:>7}" for h in heads) + "  minADE minFDE  K",
            ]
            for name, s in dist.items():
                lines.append(
                    f"  {name:<28}"
                    + "".join(f"{v:7.2f}" for v in s["nll"])
                    + f"{s['min_ade']:7.2f}{s['min_fde']:7.2f}{s['modes']:3d}"
                )
            lines += ["", "coverage of the 90 % region   " + "".join(f"{h:>7}" for h in heads)]
            for name, s in dist.items():
                lines.append(f"  {name:<28}" + "".join(f"{v:7.2f}" for v in s["coverage"]["90"]))
        if self.by_behaviour:
            lines += [
                "",
                "RMSE at 5 s by behaviour (m)  " + "".join(f"{n:>11}" for n in ("mnn", "ridge", "cv")),
            ]
            for b, preds in self.by_behaviour.items():
                lines.append(
                    f"  {b:<28}"
                    + "".join(f"{preds[n][-1]:11.2f}" for n in ("mnn", "ridge", "cv") if n in preds)
                )
        return "\n".join(lines)


def tracks_at_rate(tracks: Iterable[Track], dt: float) -> list[Track]:
    """The tracks as a list; PredictorError when there are none or they are not all at the weights' dt."""
    tracks = list(tracks)
    if not tracks:
        raise PredictorError("evaluate: no tracks to evaluate")
    dts = sorted({round(t.dt, 9) for t in tracks})
    if len(dts) != 1 or abs(dts[0] - dt) > 1e-9:
        raise PredictorError(
            f"evaluate: the weights were trained at dt {dt:g} s, the data have dt "
            f"{', '.join(f'{d:g}' for d in dts)} s; train on data at the same rate"
        )
    return tracks


def evaluate(
    params: MNNParams,
    tracks: Sequence[Track],
    *,
    allow_overlap: bool = False,
    history_s: float = HISTORY_S,
    horizon_s: float = HORIZON_S,
    baselines: Mapping[str, Callable] = BASELINES,
    subset: str = "",
    predictors: Mapping[str, TrajectoryPredictor] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Evaluation:
    """Windows of the tracks; the MNN, each baseline and each of `predictors` (your own, see
    predictor.plugins) predict them; every metric for each. `progress(name)` is called as each
    predictor starts."""
    progress = progress or (lambda name: None)
    tracks = tracks_at_rate(tracks, params.dt)
    overlap = check_leakage(params, tracks, allow_overlap)
    windows = make_windows(tracks, history_s, horizon_s)
    steps = windows.future.shape[1]
    context = None
    if params.context_inputs:
        context = windows.context_for(params.context_inputs)
        if context is None:
            raise PredictorError(
                f"evaluate: these weights read traffic context {list(params.context_inputs)}; "
                f"the data have {list(windows.context_names) or 'none'}"
            )
    progress("mnn")
    predictions = {"mnn": mnn_forecast(params, windows.history, steps, context)}
    for name, fn in baselines.items():
        progress(name)
        predictions[name] = fn(windows.history, steps, windows.dt)
    ridge = params.references.get("ridge")
    if ridge is not None:
        ridge = ridge_from_json(ridge)
        ctx = windows.context_for(ridge.context) if ridge.context else None
        if (
            (ctx is not None or not ridge.context)
            and ridge.steps >= steps
            and abs(ridge.dt - windows.dt) < 1e-9
        ):
            progress("ridge")
            predictions["ridge"] = ridge.predict(windows.history, steps, windows.dt, ctx)
    for name, predictor in (predictors or {}).items():
        if name in predictions:
            raise PredictorError(f"evaluate: predictor name {name!r} is taken (by a built-in predictor)")
        progress(name)
        predictions[name] = run_predictor(name, predictor, windows, steps)
    horizons = [h for h in HORIZONS_S if h <= horizon_s + 1e-9]
    scores = {name: score(pred, windows.future, windows.dt, horizons) for name, pred in predictions.items()}
    return Evaluation(
        dt=windows.dt,
        windows=windows,
        scores=scores,
        predictions=predictions,
        horizons_s=horizons,
        subset=subset,
        overlap_vehicles=len(overlap),
    )
