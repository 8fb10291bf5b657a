"""The online look-ahead of one step, as the env reports it (`info["predictions"]`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Predictions:
    """The look-ahead of the current step: one row per tracked rogue vehicle (road order)."""

    time: float  # simulation time of the observation [s]
    ids: np.ndarray  # (n,) int64 vehicle ids
    ready: np.ndarray  # (n,) bool: has `history` seconds of observations
    observed: np.ndarray  # (n, 2) current world positions [m]
    positions: np.ndarray  # (n, N, 2) predicted world positions at offsets; not ready: the current one
    offsets: np.ndarray  # (N,) seconds ahead of `time` of each predicted point

    def as_dict(self) -> dict:
        """The `info["predictions"]` form (plain dict of arrays)."""
        return {
            "time": self.time,
            "ids": self.ids,
            "ready": self.ready,
            "observed": self.observed,
            "positions": self.positions,
            "offsets": self.offsets.copy(),
        }
