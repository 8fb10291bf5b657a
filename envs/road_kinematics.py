"""The kinematics of every vehicle on the road, read from the traffic tables in one compiled pass
(the fields of a traffic snapshot the online predictor's context needs)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np

from roguesim.envs.traffic_arrays import KIND_CODE, F, I
from roguesim.predictor.kernel_cache import numba_cache_dir


def road_kinematics(env: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ids, positions (n, 2), vx, lane, is_rogue) of every vehicle, as envs.snapshot defines them.

    The fields of `traffic_snapshot` the context needs, gathered in one pass (the full snapshot
    also builds strings and neighbour links: about 240 us for 100 vehicles against about 60 us);
    tests/test_online.py checks them equal to the snapshot's.
    """
    rows, _ = kinematics_rows(env)
    return rows[:, 4].astype(np.int64), rows[:, :2], rows[:, 2], rows[:, 3].astype(np.int64), rows[:, 5] != 0


def kinematics_rows(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """x, y, vx, lane, id, is_rogue of every vehicle (n, 6) and the rows of the rogue ones."""
    t = env.road.traffic
    live = t.alive_rows()
    # NumPy's cos, as the snapshot computes vx; the table is read by one compiled pass.
    cos_h = np.cos(t.f[live, F.HEADING])
    rows, rogue = np.empty((len(live), 6)), np.empty(len(live), np.int64)
    n_rogue = _compiled_kinematics()(t.f, t.i, live, cos_h, KIND_CODE["normal"], rows, rogue)
    return rows, rogue[:n_rogue]


@functools.cache
def _compiled_kinematics() -> Callable:
    """`_kinematics_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_kinematics_kernel)


def _kinematics_kernel(f, i, live, cos_h, normal, rows, rogue):
    """x, y, vx, lane, id, is_rogue of the live rows (vx = speed * cos(heading), ids and lanes as
    floats) and the rogue rows (not "normal", not the ego row 0)."""
    n_rogue = 0
    for r in range(live.shape[0]):
        row = live[r]
        is_rogue = i[row, I.KIND] != normal and row != 0  # the ego row drives as "normal"
        rows[r, 0], rows[r, 1] = f[row, F.X], f[row, F.Y]
        rows[r, 2] = f[row, F.SPEED] * cos_h[r]
        rows[r, 3], rows[r, 4] = float(i[row, I.LANE]), float(i[row, I.VID])
        rows[r, 5] = 1.0 if is_rogue else 0.0
        if is_rogue:
            rogue[n_rogue] = r
            n_rogue += 1
    return n_rogue
