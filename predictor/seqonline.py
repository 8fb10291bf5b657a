"""The sequence MNN stepped with a live simulation: what the online code calls each frame.

Usage (one call per simulation frame at the weights' dt, 0.05 s for the synthetic weights):

    look = SeqLookahead(load_model("synthetic-seq"))
    ...
    frame = Frame.of(ids, x, y, vx, vy, lane, length)   # every vehicle on the road, this frame
    out = look.step(frame, rows)                        # rows: the vehicles to predict (rogues)

`out` holds "ids" (n,), "ready" (n,) and, for every row, "positions" (n, steps, 2) (the mixture
mean: the path minimising the expected squared error), "modes" (n, K, steps, 2), "mode_probs"
(n, K) and "sigma" (n, K, steps, 2) for the next 5 s at dt; rows not ready (under 3 s seen)
hold the current position at every step, probability 1 on mode 0 and zero spread. The
look-ahead of a ready vehicle equals the offline one (`seqeval.evaluate_seq`) on the same frames
(tests/test_predictor_seqonline.py). The network runs its compiled forward-only pass
(`predictor.seqfast`, equal to `SeqMNN.predict` to 1e-9), reading the feature ring in place. No
simulator import: the env passes its traffic table's columns.
"""

from __future__ import annotations

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.feature_ring import FeatureRing
from roguesim.predictor.features import Frame
from roguesim.predictor.seqfast import SeqInference
from roguesim.predictor.seqmnn import SeqMNN
from roguesim.predictor.windows import HORIZON_S, steps_for


class SeqLookahead:
    """Feature ring + last positions of the tracked vehicles; `step` gives the distribution."""

    def __init__(self, model: SeqMNN, horizon_s: float = HORIZON_S) -> None:
        self.model = model
        self.steps = steps_for(horizon_s, model.dt, "horizon")
        self.inference = SeqInference(model, self.steps)
        self.ring = FeatureRing(model.features, model.dt, extra=self.inference.hidden_size)
        self._prev_ids = np.zeros(0, np.int64)
        self._prev_pos = np.zeros((0, 2))

    def step(self, frame: Frame, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Observe one frame; the look-ahead of the vehicles `rows` of it."""
        rows = np.asarray(rows, np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= len(frame.x)):
            raise PredictorError(f"SeqLookahead.step: rows out of range for {len(frame.x)} vehicles")
        # Each frame's x W_i once, not once for every window that holds it.
        self.ring.set_extra(self.inference.project(self.ring.push(frame, rows)))
        ids = frame.vehicle[rows]
        pos = np.stack([frame.x[rows], frame.y[rows]], axis=1)
        at, slots, ready = self.ring.sample_rows(ids)
        j = np.clip(np.searchsorted(self._prev_ids, ids), 0, max(len(self._prev_ids) - 1, 0))
        seen = (self._prev_ids[j] == ids) if len(self._prev_ids) else np.zeros(len(ids), bool)
        u = np.where(seen[:, None], pos - self._prev_pos[j] if len(self._prev_ids) else 0.0, 0.0)
        ready &= seen
        order = np.argsort(ids, kind="stable")
        self._prev_ids, self._prev_pos = ids[order], pos[order]
        # Fresh arrays every step: the caller keeps them (infos, parked predictions).
        out: dict[str, np.ndarray] = {"ids": ids, "ready": ready, **self.inference.empty_outputs(len(ids))}
        src = np.where(ready, np.cumsum(ready) - 1, -1)
        self.inference.predict_ring_into(self.ring.ring, self.ring.extra, at, slots[ready], src, pos, u, out)
        return out
