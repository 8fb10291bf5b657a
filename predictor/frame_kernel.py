"""`features.frame_features` compiled: one pass over the frame per target row, for the live look-ahead.

`frame_features_compiled(frame, rows, road)` returns what the NumPy `frame_features` returns (its
reference; tests/test_predictor_features.py checks them equal to 1e-12: the sums of the traffic-ahead
means run in another order) without the r x n temporaries and the ~80 NumPy calls of the
vectorised version (0.2-0.3 ms a frame for 20 rogues among 100 vehicles; this pass takes about 10 us).
Ties are resolved as there: the first vehicle of the frame among equally near ones. Cached on disk
(`predictor.kernel_cache`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from roguesim.predictor.features import (
    AHEAD_RANGE,
    FRAME_FEATURES,
    OWN_FEATURES,
    SIDE_RANGE,
    SLOT_RANGE,
    SLOT_VALUES,
    SLOTS,
    Frame,
    Road,
)
from roguesim.predictor.kernel_cache import numba_cache_dir

# Slot order of features.SLOTS, as (lane difference, +1 ahead / -1 behind).
_SLOT_LANE = np.array([0, 0, 0, -1, -1, 1, 1], np.int64)
_SLOT_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
_LEAD, _LEAD2 = SLOTS.index("lead"), SLOTS.index("lead2")
_OWN, _NV = len(OWN_FEATURES), len(SLOT_VALUES)  # columns of the own state, values per slot


def _features_kernel(  # noqa: C901  (numba kernel, held equal to its NumPy reference)
    x, y, vx, vy, lane, length, rows, width, centre0, lane0, slot_lane, slot_sign, out
):
    """out (r, F): FRAME_FEATURES of vehicles `rows` among every vehicle of the frame (columns x..length)."""
    n = x.shape[0]
    n_slots = slot_lane.shape[0]
    own = _OWN
    nv = _NV
    ahead_col = own + n_slots * nv
    lo = lane.min()
    hi = lane.max()
    best = np.empty(n_slots, np.int64)
    bestd = np.empty(n_slots)
    sums = np.empty(3)
    counts = np.empty(3, np.int64)
    for i in range(rows.shape[0]):
        ri = rows[i]
        out[i, 0] = vx[ri]
        out[i, 1] = vy[ri]
        out[i, 2] = y[ri] - (centre0 + (np.float64(lane[ri]) - np.float64(lane0)) * width)
        out[i, 3] = length[ri]
        out[i, 4] = min(lane[ri] - lo, 2)
        out[i, 5] = min(hi - lane[ri], 2)
        for s in range(n_slots):
            best[s] = -1
            bestd[s] = np.inf
        second, second_d = -1, np.inf
        sums[:] = 0.0
        counts[:] = 0
        for j in range(n):
            if j == ri:
                continue
            gap = x[j] - x[ri]
            dl = lane[j] - lane[ri]
            if dl == 0 and gap >= 0.0 and gap <= AHEAD_RANGE:
                sums[0] += vx[j] - vx[ri]
                counts[0] += 1
            elif (dl == -1 or dl == 1) and gap >= 0.0 and gap <= SIDE_RANGE:
                side = 1 if dl == -1 else 2
                sums[side] += vx[j] - vx[ri]
                counts[side] += 1
            if abs(gap) > SLOT_RANGE:
                continue
            sign = 1.0 if gap >= 0.0 else -1.0
            d = sign * gap
            for s in range(n_slots):
                if s == _LEAD2 or slot_lane[s] != dl or slot_sign[s] != sign:
                    continue
                if s == _LEAD:
                    if d < bestd[s]:
                        second, second_d = best[s], bestd[s]
                        best[s], bestd[s] = j, d
                    elif d < second_d:
                        second, second_d = j, d
                elif d < bestd[s]:
                    best[s], bestd[s] = j, d
        best[_LEAD2] = second
        for s in range(n_slots):
            c = own + s * nv
            j = best[s]
            if j >= 0:
                out[i, c] = x[j] - x[ri]
                out[i, c + 1] = y[j] - y[ri]
                out[i, c + 2] = vx[j] - vx[ri]
                out[i, c + 3] = vy[j] - vy[ri]
                out[i, c + 4] = 1.0
            else:
                out[i, c] = SLOT_RANGE * slot_sign[s]
                out[i, c + 1] = 0.0
                out[i, c + 2] = 0.0
                out[i, c + 3] = 0.0
                out[i, c + 4] = 0.0
        out[i, ahead_col] = sums[0] / counts[0] if counts[0] > 0 else 0.0
        out[i, ahead_col + 1] = counts[0] / 10.0
        out[i, ahead_col + 2] = sums[1] / counts[1] if counts[1] > 0 else 0.0
        out[i, ahead_col + 3] = sums[2] / counts[2] if counts[2] > 0 else 0.0


@functools.cache
def _compiled() -> Callable:
    """The kernel compiled by numba (cached on disk in the user cache directory)."""
    numba_cache_dir()
    import numba

    return numba.njit(fastmath=False, nogil=True, cache=True)(_features_kernel)


def frame_features_compiled(frame: Frame, rows: np.ndarray, road: Road) -> np.ndarray:
    """FRAME_FEATURES (len(rows), F) of the vehicles `rows` among every vehicle of `frame` (compiled)."""
    rows = np.ascontiguousarray(rows, np.int64)
    out = np.zeros((len(rows), len(FRAME_FEATURES)))
    if len(rows):
        _compiled()(
            frame.x, frame.y, frame.vx, frame.vy, frame.lane, frame.length, rows,
            float(road.width), float(road.first_centre), int(road.first_lane),
            _SLOT_LANE, _SLOT_SIGN, out,
        )  # fmt: skip
    return out
