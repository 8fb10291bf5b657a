"""The online predictor's live accuracy: predictions parked until their horizon, then scored.

Live accuracy: every ready vehicle's look-ahead at 1..5 s (and a constant-velocity prediction on
the same vehicle, from the last observed difference) waits in a ring buffer until its horizon has
passed, then is compared with where the vehicle really is. Running RMSE (field convention:
sqrt of the mean squared displacement error over all predictions that matured) per horizon since
the last reset; None in `accuracy()` until a prediction at that horizon has matured. Predictions
of a vehicle that leaves the road before its horizon are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np


def park(
    pending: np.ndarray,
    issued: np.ndarray,
    step: int,
    slot: int,
    h_steps: np.ndarray,
    rows: np.ndarray,
    positions: np.ndarray,
    previous: np.ndarray,
    pred: np.ndarray,
) -> None:
    """Park the MNN (`pred` on the observation grid) and constant-velocity predictions (from the last
    difference, `positions - previous`) of `rows` at each horizon in ring `slot`, issued at `step`."""
    velocity = positions - previous  # last difference, per step
    h = h_steps
    parked = np.empty((len(rows), len(h), 2, 2))
    parked[:, :, 0] = pred[:, h - 1]
    parked[:, :, 1] = positions[:, None, :] + h[None, :, None] * velocity[:, None, :]
    pending[rows, slot] = parked
    issued[rows, slot] = step


def score(
    pending: np.ndarray,
    issued: np.ndarray,
    step: int,
    ring_size: int,
    h_steps: np.ndarray,
    rows: np.ndarray,
    positions: np.ndarray,
    sse: np.ndarray,
    count: np.ndarray,
) -> None:
    """Add the squared errors of every prediction of `rows` whose horizon ends at `step` to `sse`
    (per horizon, [MNN, CV]) and their number to `count`."""
    issued_at = step - h_steps  # (J,)
    ring = issued_at % ring_size
    valid = issued[rows[:, None], ring[None, :]] == issued_at[None, :]  # (n, J)
    if not valid.any():
        return
    # Dense over (vehicle, horizon): a few hundred elements, cheaper than gathering the valid ones.
    err = pending[rows[:, None], ring[None, :], np.arange(len(h_steps))[None, :]]  # (n, J, 2, 2)
    err -= positions[:, None, None, :]
    sq = np.einsum("njmc,njmc->njm", err, err)
    sq *= valid[:, :, None]
    sse += sq.sum(axis=0)
    count += valid.sum(axis=0)


def accuracy_report(horizons_s: tuple[float, ...], sse: np.ndarray, count: np.ndarray) -> dict:
    """{"horizons", "mnn", "cv", "count"}: the running RMSE [m] per horizon (None before any matured)."""
    counts = count.tolist()

    def rmse(sums: np.ndarray) -> list:
        # math.sqrt: the same correctly rounded root as np.sqrt, without a NumPy call per value.
        return [math.sqrt(e / c) if c else None for e, c in zip(sums.tolist(), counts)]

    return {"horizons": list(horizons_s), "mnn": rmse(sse[:, 0]), "cv": rmse(sse[:, 1]), "count": counts}


def accuracy_table(acc: dict) -> str:
    """An accuracy report as a printable table."""
    heads = [f"{h:g} s" for h in acc["horizons"]]
    width = max(8, *(len(h) + 2 for h in heads))

    def row(label: str, values: list, fmt: Callable[[Any], str]) -> str:
        return f"{label:<22}" + "".join(f"{fmt(v):>{width}}" for v in values)

    def metres(v: float | None) -> str:
        return "--" if v is None else f"{v:.3f}"

    lines = [
        row("live RMSE [m]", heads, str),
        row("MNN", acc["mnn"], metres),
        row("constant velocity", acc["cv"], metres),
        row("predictions scored", acc["count"], str),
    ]
    return "\n".join(lines)


class AccuracyReports:
    """What both live predictors report: the running accuracy, its table, and the step's info."""

    # Set by the predictor: the horizons scored [s], the running sums, this step's predictions.
    horizons_s: tuple[float, ...]
    accuracy_enabled: bool
    current: Any
    _sse: np.ndarray
    _count: np.ndarray

    def accuracy(self) -> dict:
        """Running RMSE [m] per horizon since reset, the look-ahead's ("mnn") and constant velocity's:
        {"horizons": [s, ...], "mnn": [m or None, ...], "cv": [...], "count": [n, ...]}; None where no
        prediction at that horizon has matured yet."""
        return accuracy_report(self.horizons_s, self._sse, self._count)

    def rmse(self) -> dict[float, float]:
        """Running look-ahead RMSE by horizon in seconds (NaN before any prediction matured)."""
        acc = self.accuracy()
        return {h: (float("nan") if v is None else v) for h, v in zip(acc["horizons"], acc["mnn"])}

    def accuracy_table(self) -> str:
        """The running accuracy as a printable table."""
        return accuracy_table(self.accuracy())

    def info(self) -> dict:
        """What the env merges into each step's info: this step's predictions and the running accuracy."""
        out = {"predictions": self.current.as_dict()}
        if self.accuracy_enabled:
            out["prediction_accuracy"] = self.accuracy()
        return out
