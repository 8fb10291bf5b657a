"""The online look-ahead of one step, as the env reports it (`info["predictions"]`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Predictions:
    """The look-ahead of the current step: one row per tracked rogue vehicle (road order).

    The distribution fields are set by the sequence MNN only (None for the paper/horizon weights,
    whose `as_dict` then has exactly the original keys).
    """

    time: float  # simulation time of the observation [s]
    ids: np.ndarray  # (n,) int64 vehicle ids
    ready: np.ndarray  # (n,) bool: has `history` seconds of observations
    observed: np.ndarray  # (n, 2) current world positions [m]
    positions: np.ndarray  # (n, N, 2) predicted world positions at offsets; not ready: the current one
    offsets: np.ndarray  # (N,) seconds ahead of `time` of each predicted point
    modes: np.ndarray | None = None  # (n, K, N, 2) each mode's world positions [m]
    mode_probs: np.ndarray | None = None  # (n, K) mode probabilities (rows sum to 1)
    sigma: np.ndarray | None = None  # (n, K, N, 2) per-step, per-axis standard deviation [m]

    def as_dict(self) -> dict:
        """The `info["predictions"]` form (plain dict of arrays)."""
        out = {
            "time": self.time,
            "ids": self.ids,
            "ready": self.ready,
            "observed": self.observed,
            "positions": self.positions,
            "offsets": self.offsets.copy(),
        }
        if self.modes is not None:
            out["modes"] = self.modes
            out["mode_probs"] = self.mode_probs
            out["sigma"] = self.sigma
        return out
