"""Vehicle ids to fixed slots, compiled: the bookkeeping the live look-ahead does every frame.

`assign_slots` matches each id to the slot it holds, frees the slots of vehicles not seen for more
than `keep` frames, and gives new ids the lowest free slots in order (what the NumPy versions did
with ~12 array calls a frame; one call here). Shared by `feature_ring.FeatureRing` (keep = its
ring) and `envs.online_seq` (keep = 0: a slot is freed the frame its vehicle leaves). Cached on
disk (`predictor.kernel_cache`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from roguesim.predictor.kernel_cache import numba_cache_dir


def _assign_kernel(slot_id, seen, now, keep, ids, out, new):
    """out[i]: slot of ids[i] (-1: no free slot left), new[i]: it was given a slot now; returns
    how many ids found no free slot (the caller grows the tables and assigns those again)."""
    S, n = slot_id.shape[0], ids.shape[0]
    for i in range(n):
        out[i] = -1
        new[i] = False
        for s in range(S):
            if slot_id[s] >= 0 and slot_id[s] == ids[i]:
                out[i] = s
                seen[s] = now
                break
    for s in range(S):
        if slot_id[s] >= 0 and seen[s] < now - keep:
            slot_id[s] = -1
    s, missing = 0, 0
    for i in range(n):
        if out[i] >= 0:
            continue
        while s < S and slot_id[s] >= 0:
            s += 1
        if s == S:
            missing += 1
            continue
        slot_id[s] = ids[i]
        seen[s] = now
        out[i] = s
        new[i] = True
        s += 1
    return missing


@functools.cache
def _compiled() -> Callable:
    """The kernel compiled by numba (cached on disk in the user cache directory)."""
    numba_cache_dir()
    import numba

    return numba.njit(fastmath=False, nogil=True, cache=True)(_assign_kernel)


def assign_slots(
    tables: Callable[[], tuple[np.ndarray, np.ndarray]],
    grow: Callable[[int], None],
    now: int,
    keep: int,
    ids: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(slots (n,), new (n,) bool) of `ids` in the owner's tables (slot_id, seen), updated in place.

    `tables()` returns the owner's int64 arrays slot_id (-1 = free) and seen (frame last seen);
    `grow(k)` is called when k ids find no free slot and must enlarge them (new slots free).
    """
    kernel = _compiled()
    ids = np.ascontiguousarray(ids, np.int64)
    out, new = np.empty(len(ids), np.int64), np.empty(len(ids), np.bool_)
    slot_id, seen = tables()
    missing = kernel(slot_id, seen, int(now), int(keep), ids, out, new)
    if missing:
        grow(int(missing))
        slot_id, seen = tables()
        miss = np.flatnonzero(out < 0)
        out2, new2 = np.empty(len(miss), np.int64), np.empty(len(miss), np.bool_)
        kernel(slot_id, seen, int(now), int(keep), ids[miss], out2, new2)
        out[miss], new[miss] = out2, new2
    return out, new
