"""The sequence MNN's inputs online: a fixed ring of the last frames' features, by vehicle id.

The live side of `predictor.features`: each frame's FRAME_FEATURES of the vehicles to predict
(computed by the compiled `frame_kernel`), kept for the last 3 s, give the same input sequences
`features.window_sequences` builds offline (tests/test_predictor_features.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roguesim.predictor.features import FRAME_FEATURES, FeatureConfig, Frame
from roguesim.predictor.frame_kernel import frame_features_compiled
from roguesim.predictor.slot_kernel import assign_slots


class FeatureRing:
    """The online side: the last frames' FRAME_FEATURES of the tracked vehicles, by vehicle id.

    Each simulation frame, call `push(frame, rows)` with the live traffic table's columns for
    that frame (`Frame.of(ids, x, y, vx, vy, lane, length)`) and the rows of the vehicles to
    predict (e.g. the rogues); it computes their features (the compiled `frame_features`,
    predictor.frame_kernel) and stores them. `sequences(ids)` then returns the (n,
    config.seq_steps, F) input sequences of those vehicle ids, sampled every `config.stride(dt)`
    frames back from the newest, what `window_sequences` builds offline, plus a (n,) bool `ready`
    (False unless the vehicle was in every sampled frame).

    Storage is fixed: a ring of `capacity` frames x vehicle slots (slots grow only with the most
    vehicles tracked at once; a slot is freed once its vehicle has been absent for a whole ring).
    """

    _feats: np.ndarray  # (capacity, slots, F)
    _extra: np.ndarray  # (capacity, slots, extra): the user's values per stored row
    _present: np.ndarray  # (capacity, slots) bool: the slot's vehicle was in that frame
    _slot_id: np.ndarray  # (slots,) vehicle id, -1 free
    _seen: np.ndarray  # (slots,) the last frame number its vehicle was pushed

    def __init__(self, config: FeatureConfig, dt: float, extra: int = 0) -> None:
        self.config = config
        self.extra_width = int(extra)  # values per row a user caches beside the features (set_extra)
        self.stride = config.stride(dt)
        self.capacity = (config.seq_steps - 1) * self.stride + 1
        self._frames = 0  # frames pushed
        self._pushed = (np.zeros(0, np.int64), np.zeros(0, np.int64))  # the last push's ids and slots
        self._slots = 0
        self._grow(8)
        back = (config.seq_steps - 1 - np.arange(config.seq_steps)) * self.stride
        self._back = back.astype(np.int64)  # frames back from the newest, oldest sample first

    def _grow(self, slots: int) -> None:
        """Room for `slots` vehicles (existing ones kept)."""
        C, F, old = self.capacity, len(FRAME_FEATURES), self._slots
        feats, present = np.zeros((C, slots, F)), np.zeros((C, slots), bool)
        extra = np.zeros((C, slots, self.extra_width))
        ids, seen = np.full(slots, -1, np.int64), np.full(slots, np.iinfo(np.int64).min // 2, np.int64)
        if old:
            feats[:, :old], present[:, :old], extra[:, :old] = self._feats, self._present, self._extra
            ids[:old], seen[:old] = self._slot_id, self._seen
        self._feats, self._present, self._slot_id, self._seen = feats, present, ids, seen
        self._extra = extra
        self._slots = slots

    def _lookup(self, ids: np.ndarray) -> np.ndarray:
        """Slot of each id, -1 where none."""
        order = np.argsort(self._slot_id, kind="stable")
        known = self._slot_id[order]
        j = np.clip(np.searchsorted(known, ids), 0, len(known) - 1)
        return np.where((known[j] == ids) & (ids >= 0), order[j], -1)

    def push(self, frame: Frame, rows: np.ndarray | None = None) -> np.ndarray:
        """Features of this frame's `rows` (stored, and returned)."""
        rows = np.arange(len(frame.x)) if rows is None else np.asarray(rows, np.int64)
        feats = frame_features_compiled(frame, rows, self.config.road)
        ids = frame.vehicle[rows]
        # Slots of vehicles absent for a whole ring hold nothing the ring still reads: freed.
        slot, is_new = assign_slots(
            lambda: (self._slot_id, self._seen),
            lambda k: self._grow(max(2 * self._slots, self._slots + k)),
            self._frames,
            self.capacity - 1,
            ids,
        )
        new = np.flatnonzero(is_new)
        self._present[:, slot[new]] = False  # a reused slot forgets its former vehicle
        head = self._frames % self.capacity
        self._present[head] = False
        self._present[head, slot] = True
        self._feats[head, slot] = feats
        self._frames += 1
        self._pushed = (ids, slot)
        return feats

    def sample_rows(self, ids: Sequence[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where the sequences of `ids` are: ring frames `at` (steps,), slots (n,), ready (n,).

        Sample t of vehicle i is `ring[at[t], slots[i]]` (`ring` the (capacity, slots, F) array);
        slots of vehicles not ready point at slot 0.
        """
        ids = np.asarray(ids, np.int64)
        at = (self._frames - 1 - self._back) % self.capacity
        if self._frames < self.capacity or not len(ids):
            return at, np.zeros(len(ids), np.int64), np.zeros(len(ids), bool)
        pushed_ids, pushed_slots = self._pushed
        slot = pushed_slots if np.array_equal(ids, pushed_ids) else self._lookup(ids)
        s = np.maximum(slot, 0)
        ready = (slot >= 0) & self._present[at[None, :], s[:, None]].all(axis=1)
        return at, np.where(ready, s, 0), ready

    def set_extra(self, values: np.ndarray) -> None:
        """Store values (r, extra) beside the rows of the last push (e.g. a product the network
        would otherwise recompute every frame for every window that holds the row)."""
        head = (self._frames - 1) % self.capacity
        self._extra[head, self._pushed[1]] = values

    @property
    def extra(self) -> np.ndarray:
        """The values of `set_extra` (capacity, slots, extra), placed like `ring` (read only)."""
        return self._extra

    @property
    def ring(self) -> np.ndarray:
        """The stored features (capacity, slots, F), frames by ring position (read, do not write)."""
        return self._feats

    def sequences(self, ids: Sequence[int] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(sequences (n, steps, F), ready (n,)) for vehicle ids; unready rows are zeros."""
        at, slot, ready = self.sample_rows(ids)
        out = self._feats[at[None, :], slot[:, None]]
        out[~ready] = 0.0
        return out, ready
