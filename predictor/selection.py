"""Choosing the horizon network's context inputs by grouped cross-validation on training data.

Folds are groups the test data will differ by: recording windows for NGSIM (vehicles of one
window share its traffic, so a vehicle split flatters inputs that memorise that traffic) and
episodes for generated datasets. Greedy forward selection: start from the own difference alone,
add the context input that lowers the cross-validated RMSE at the last horizon most, stop when
none lowers it by more than `min_gain` (relative). See docs/mnn.md, "Choosing the inputs".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from roguesim.predictor.context import CONTEXT_NAMES
from roguesim.predictor.errors import PredictorError
from roguesim.predictor.mnn import mnn_forecast
from roguesim.predictor.tracks import Track
from roguesim.predictor.train import TrainSettings, train_mnn
from roguesim.predictor.windows import make_windows, recording_windows


def fold_groups(tracks: Sequence[Track]) -> list[int]:
    """Fold group of each track: its episode (generated data) or its recording window (NGSIM)."""
    if all("episode" in t.meta for t in tracks):
        episodes = sorted({int(t.meta["episode"]) for t in tracks})
        index = {e: i for i, e in enumerate(episodes)}
        return [index[int(t.meta["episode"])] for t in tracks]
    return recording_windows(tracks)


def cv_score(
    tracks: Sequence[Track], settings: TrainSettings, groups: Sequence[int], folds: int = 4
) -> float:
    """Cross-validated RMSE [m] at the last horizon point, pooled over folds of whole groups."""
    groups = np.asarray(groups)  # type: ignore[assignment]
    ids = np.unique(groups)
    if len(ids) < 2:
        raise PredictorError("input selection: the training data hold fewer than 2 groups to fold over")
    assign = {g: i % min(folds, len(ids)) for i, g in enumerate(ids)}
    sse, count = 0.0, 0
    for fold in range(min(folds, len(ids))):
        train = [t for t, g in zip(tracks, groups) if assign[g] != fold]
        test = [t for t, g in zip(tracks, groups) if assign[g] == fold]
        try:
            windows = make_windows(test)
        except PredictorError:
            continue
        params = train_mnn(train, settings, progress=False)
        steps = round(settings.horizon_s / windows.dt)
        ctx = windows.context_for(params.context_inputs) if params.context_inputs else None
        pred = mnn_forecast(params, windows.history, steps, ctx)
        err = pred[:, -1] - windows.future[:, steps - 1]
        sse += float(np.sum(err * err))
        count += len(err)
    if not count:
        raise PredictorError("input selection: no fold has a complete window to score")
    return float(np.sqrt(sse / count))


def select_context(
    tracks: Sequence[Track],
    settings: TrainSettings,
    candidates: Sequence[str] = CONTEXT_NAMES,
    folds: int = 4,
    min_gain: float = 0.005,
    max_inputs: int = 4,
) -> tuple[tuple[str, ...], list[dict]]:
    """Greedy forward selection of context inputs; returns (chosen, the trace of every score)."""
    groups = fold_groups(tracks)
    chosen: tuple[str, ...] = ()
    best = cv_score(tracks, dataclasses.replace(settings, context=()), groups, folds)
    trace = [{"context": [], "cv_rmse": best}]
    candidates = tuple(candidates)
    while len(chosen) < max_inputs:
        scores = {}
        for name in candidates:
            if name in chosen:
                continue
            trial = (*chosen, name)
            scores[name] = cv_score(tracks, dataclasses.replace(settings, context=trial), groups, folds)
            trace.append({"context": list(trial), "cv_rmse": scores[name]})
        if not scores:
            break
        name = min(scores, key=lambda k: scores[k])
        if scores[name] > best * (1.0 - min_gain):
            break
        chosen, best = (*chosen, name), scores[name]
    return chosen, trace
