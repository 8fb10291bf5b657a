"""Evaluating the sequence MNN beside the baselines and its references, with distribution metrics.

The windows are `windows.make_windows`'s (the same as `protocol.evaluate` scores), so the
figures stand side by side with the paper and horizon networks'. Constant velocity and the ridge
get a zero-mean Gaussian spread per horizon step fitted on the training windows (stored in the
weights' references), so their NLL and coverage compare with the network's.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from roguesim.predictor.baselines import BASELINES
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.metrics import HORIZONS_S, distribution_score, horizon_steps, rmse_at, score
from roguesim.predictor.plugins import TrajectoryPredictor, run_predictor
from roguesim.predictor.protocol import Evaluation, check_leakage, tracks_at_rate
from roguesim.predictor.seqmnn import SeqMNN
from roguesim.predictor.seqtrain import Recording, feature_windows, interpolate_knots, ridge_predict
from roguesim.predictor.tracks import Track

DISTRIBUTIONS = ("mnn", "cv", "ridge")  # the predictors with a predictive distribution


def spread(model: SeqMNN, name: str, n: int, steps: int) -> np.ndarray:
    """A reference's stored spread (knots, 2) interpolated to (n, 1, steps, 2)."""
    sig = interpolate_knots(np.asarray(model.references[name]), model.knots, steps)
    return np.broadcast_to(np.maximum(sig, 1e-6)[None, None], (n, 1, steps, 2))


def by_behaviour(
    tracks: Sequence[Track],
    track_index: np.ndarray,
    predictions: Mapping[str, np.ndarray],
    truth: np.ndarray,
    dt: float,
) -> dict:
    """{behaviour: {predictor: rmse at 1..5 s}} when the tracks carry meta["behaviour"]; else {}."""
    labels = [t.meta.get("behaviour") for t in tracks]
    if any(b is None for b in labels):
        return {}
    per_window = np.array(labels, dtype=object)[track_index]
    steps = horizon_steps(dt, HORIZONS_S)
    out = {}
    for b in sorted(set(per_window.tolist())):
        sel = per_window == b
        out[str(b)] = {name: rmse_at(p[sel], truth[sel], steps).tolist() for name, p in predictions.items()}
    return out


def evaluate_seq(
    model: SeqMNN,
    recording: Recording,
    tracks: Sequence[Track],
    *,
    allow_overlap: bool = False,
    subset: str = "",
    baselines: Mapping[str, Callable] = BASELINES,
    predictors: Mapping[str, TrajectoryPredictor] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Evaluation:
    """Every metric of the sequence MNN, its references and the baselines on the tracks' windows."""
    progress = progress or (lambda name: None)
    tracks = tracks_at_rate(tracks, model.dt)
    overlap = check_leakage(model, tracks, allow_overlap)  # type: ignore[arg-type]
    progress("features")
    sw = feature_windows(recording, tracks, model.features)
    w = sw.windows
    steps = w.future.shape[1]
    last = w.history[:, -1]
    progress("mnn")
    out = model.predict(sw.seq, last, last - w.history[:, -2], steps)
    predictions = {"mnn": out["positions"]}
    for name, fn in baselines.items():
        progress(name)
        predictions[name] = fn(w.history, steps, w.dt)
    progress("ridge")
    predictions["ridge"] = ridge_predict(model, sw, steps)
    for name, predictor in (predictors or {}).items():
        if name in predictions:
            raise PredictorError(f"evaluate: predictor name {name!r} is taken (by a built-in predictor)")
        progress(name)
        predictions[name] = run_predictor(name, predictor, w, steps)
    scores = {name: score(p, w.future, w.dt) for name, p in predictions.items()}
    n = len(w)
    dists = {
        "mnn": (out["modes"], out["sigma"], out["mode_probs"]),
        "cv": (predictions["cv"][:, None], spread(model, "cv_sigma", n, steps), np.ones((n, 1))),
        "ridge": (predictions["ridge"][:, None], spread(model, "ridge_sigma", n, steps), np.ones((n, 1))),
    }
    for name, (modes, sigma, probs) in dists.items():
        progress(f"{name} distribution")
        scores[name].update(distribution_score(modes, sigma, probs, w.future, w.dt))
    result = Evaluation(
        dt=w.dt,
        windows=w,
        scores=scores,
        predictions=predictions,
        horizons_s=list(HORIZONS_S),
        subset=subset,
        overlap_vehicles=len(overlap),
    )
    result.by_behaviour = by_behaviour(w.tracks, w.track_index, predictions, w.future, w.dt)
    result.distribution = out
    return result
