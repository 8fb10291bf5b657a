"""Your own predictor scored by `evaluate` beside the MNN: a small protocol and its loader.

A predictor is any object with a `predict(windows, steps)` method returning predicted positions
(n, steps, 2) for `windows` (a `predictor.windows.Windows`: `history` (n, h, 2) known positions
in metres, `dt`, and `context` (n, h, C) with `context_names` when the data carry traffic
context). It is scored on exactly the windows the MNN and the baselines are, with every metric.
See docs/predictor.md, "Your own predictor".
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Protocol, runtime_checkable

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.windows import Windows


@runtime_checkable
class TrajectoryPredictor(Protocol):
    """What `evaluate(..., predictors={name: obj})` scores."""

    def predict(self, windows: Windows, steps: int) -> np.ndarray:
        """Predicted positions (len(windows), steps, 2) after each window's last known sample."""
        ...


def run_predictor(name: str, predictor: TrajectoryPredictor, windows: Windows, steps: int) -> np.ndarray:
    """The predictor's positions for `windows`, checked: shape (n, steps, 2) and finite.

    Whatever the plug-in does wrong (raises, calls sys.exit, returns something that is not an
    array of numbers) ends here as one PredictorError naming the plug-in.
    """
    try:
        raw = predictor.predict(windows, steps)
    except (Exception, SystemExit) as exc:  # a plug-in's own failure, reported in one line
        raise PredictorError(f"predictor {name!r}: predict() failed: {_describe(exc)}") from None
    try:
        if raw is None:
            raise TypeError
        out = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        raise PredictorError(
            f"predictor {name!r}: predict() returned {type(raw).__name__}, expected an array of numbers "
            f"of shape {(len(windows), steps, 2)}"
        ) from None
    if out.shape != (len(windows), steps, 2):
        raise PredictorError(
            f"predictor {name!r}: predict() returned shape {out.shape}, expected {(len(windows), steps, 2)}"
        )
    if not np.all(np.isfinite(out)):
        raise PredictorError(f"predictor {name!r}: predict() returned a non-finite position")
    return out


def _describe(exc: BaseException) -> str:
    """An exception as one line: its type and first line of message."""
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def load_predictor(spec: str) -> tuple[str, TrajectoryPredictor]:
    """'module:attribute' -> (attribute name, predictor); a class is instantiated without arguments."""
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise PredictorError(f"predictor {spec!r}: expected 'module:name', e.g. 'mypackage.models:Damped'")
    if module_name.startswith("."):
        raise PredictorError(
            f"predictor {spec!r}: relative module names are not supported; give the full dotted name"
        )
    try:
        module = _import_from_here(module_name)
    except (Exception, SystemExit) as exc:  # any failure while importing the plug-in
        reason = _describe(exc)
        raise PredictorError(f"predictor {spec!r}: cannot import {module_name!r} ({reason})") from None
    obj = getattr(module, attr, None)
    if obj is None:
        raise PredictorError(f"predictor {spec!r}: module {module_name!r} has no {attr!r}")
    if isinstance(obj, type):
        try:
            obj = obj()
        except (Exception, SystemExit) as exc:  # the class's own constructor failed
            raise PredictorError(
                f"predictor {spec!r}: {attr}() failed ({_describe(exc)}); a plug-in class must be "
                f"constructible without arguments, or name an instance instead"
            ) from None
    if not callable(getattr(obj, "predict", None)):
        raise PredictorError(f"predictor {spec!r}: has no callable predict(windows, steps) method")
    return attr, obj


def _import_from_here(module_name: str) -> object:
    """import_module, also finding modules in the working directory (as `python -m` would): a
    console script's sys.path starts at its own folder, not where the user keeps my_models.py."""
    here = os.getcwd()
    added = here not in sys.path and "" not in sys.path
    if added:
        sys.path.append(here)  # last: an installed package of the same name still wins
    try:
        return importlib.import_module(module_name)
    finally:
        if added:
            sys.path.remove(here)


def load_predictors(specs: list[str]) -> dict[str, TrajectoryPredictor]:
    """Every --predictor spec loaded; two plug-ins under one name are refused (one would hide the other)."""
    out: dict[str, TrajectoryPredictor] = {}
    first: dict[str, str] = {}
    for spec in specs:
        name, obj = load_predictor(spec)
        if name in out:
            raise PredictorError(
                f"predictor {spec!r}: the name {name!r} is already taken by {first[name]!r}; "
                f"each plug-in is reported under its attribute name, so give them different names"
            )
        out[name] = obj
        first[name] = spec
    return out
