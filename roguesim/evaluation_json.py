"""What `roguesim evaluate` and `roguesim reproduce` share about an evaluation: the NGSIM loading
setting of a weights file, and the documented `evaluate --json` object."""

from __future__ import annotations

import json
import math
from typing import Any

from roguesim.track_sources import NGSIM_MIN_DURATION


def min_duration_of(params: Any, given: float | None) -> float:
    """`given`, else the weights' own NGSIM loading setting, else the train default."""
    if given is not None:
        return float(given)
    for source in params.provenance.get("sources", []):
        if source.get("kind") == "ngsim" and "min_duration" in source:
            return float(source["min_duration"])
    return NGSIM_MIN_DURATION


def _finite(value: Any) -> Any:
    """A JSON-safe copy: NaN and infinities become None (null), never Infinity/NaN."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def evaluation_json(result: Any, weights: str) -> str:
    """The documented `evaluate --json` object as one line of strict JSON."""
    out = result.to_json()
    out["weights"] = str(weights)
    return json.dumps(_finite(out), allow_nan=False)
