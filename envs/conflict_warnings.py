"""Conflict warnings: which rogue's look-ahead meets which vehicle's path, how soon and where.

At a step, each ready rogue vehicle's 5 s look-ahead is set against every other vehicle's
constant-velocity path over the same offsets (the ego's included); a pair whose predicted bodies
overlap, or come within `margin` metres bumper to bumper, is a warning, at its first predicted
time (the geometry is `roguesim.predictor.conflicts`). The same function scores any look-ahead:
the conflict study passes the rogues' constant-velocity paths to compare with the MNN's.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from roguesim.envs.snapshot import TrafficSnapshot
from roguesim.envs.traffic_arrays import F, I
from roguesim.predictor.conflicts import (
    constant_velocity_paths,
    first_conflicts_with_cv,
    lookahead_conflicts,
    path_headings,
)
from roguesim.predictor.kernel_cache import numba_cache_dir


class Bodies(NamedTuple):
    """Every vehicle's body and motion at one step (the fields of a snapshot the warnings need)."""

    ids: np.ndarray  # (n,) int64
    positions: np.ndarray  # (n, 2) [m]
    velocities: np.ndarray  # (n, 2) [m/s]
    headings: np.ndarray  # (n,) [rad]
    dims: np.ndarray  # (n, 2) length, width [m]


def bodies_of(snapshot: TrafficSnapshot) -> Bodies:
    """The bodies of a traffic snapshot."""
    return Bodies(
        snapshot.vehicle_id.astype(np.int64),
        np.stack([snapshot.x, snapshot.y], axis=1),
        np.stack([snapshot.vx, snapshot.vy], axis=1),
        snapshot.heading,
        np.stack([snapshot.length, snapshot.width], axis=1),
    )


def road_bodies(env: Any) -> Bodies:
    """The bodies of every vehicle on `env`'s road, gathered in one pass (equal to `bodies_of` a
    snapshot; a quarter of its cost, which matters at every step)."""
    t = env.unwrapped.road.traffic
    live = t.alive_rows()
    h = t.f[live, F.HEADING]
    # One (n, 8) table (id, x, y, vx, vy, heading, length, width), filled by one compiled pass from
    # NumPy's cos and sin of the headings.
    rows = np.empty((len(live), 8))
    _compiled_bodies()(t.f, t.i, live, np.cos(h), np.sin(h), rows)
    return Bodies(rows[:, 0].astype(np.int64), rows[:, 1:3], rows[:, 3:5], rows[:, 5].copy(), rows[:, 6:8])


@functools.cache
def _compiled_bodies() -> Callable:
    """`_bodies_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_bodies_kernel)


def _bodies_kernel(f, i, live, cos_h, sin_h, rows):
    """id, x, y, vx, vy, heading, length, width of the live rows (velocity = speed * (cos, sin) of
    the heading)."""
    for r in range(live.shape[0]):
        row = live[r]
        v = f[row, F.SPEED]
        rows[r, 0], rows[r, 1], rows[r, 2] = float(i[row, I.VID]), f[row, F.X], f[row, F.Y]
        rows[r, 3], rows[r, 4], rows[r, 5] = v * cos_h[r], v * sin_h[r], f[row, F.HEADING]
        rows[r, 6], rows[r, 7] = f[row, F.LENGTH], f[row, F.WIDTH]


def no_warnings() -> dict:
    """The warnings of a step without any: the same keys, empty arrays."""
    return {
        "rogue_ids": np.zeros(0, np.int64),
        "other_ids": np.zeros(0, np.int64),
        "time_to_conflict": np.zeros(0),
        "where": np.zeros((0, 2)),
    }


def conflict_warnings(
    bodies: Bodies | TrafficSnapshot,
    ids: np.ndarray,
    ready: np.ndarray,
    positions: np.ndarray,
    offsets: np.ndarray,
    margin: float = 1.0,
    backend: str = "numba",
) -> dict:
    """Warnings as arrays: rogue id, other id, time to conflict [s] and place (x, y) [m] of each.

    `ids`, `ready`, `positions` (n, N, 2) and `offsets` (N,) are a step's look-ahead (the online
    predictor's `Predictions`); only ready rows warn. Every vehicle of `bodies` (or of a snapshot)
    is a possible other party, moving at its current velocity. backend "numba": one compiled pass
    (`predictor.conflicts.lookahead_conflicts`); "numpy": the NumPy reference search. The two are
    equal bit for bit (tests/test_env_conflicts.py).
    """
    if isinstance(bodies, TrafficSnapshot):
        bodies = bodies_of(bodies)
    if backend == "numba":
        # One compiled pass (predictor.conflicts.lookahead_conflicts), equal to the search below.
        ids = np.asarray(ids, dtype=np.int64)
        use = np.asarray(ready, dtype=bool)
        if not use.any() or len(bodies.ids) == 0:
            return no_warnings()
        found = lookahead_conflicts(
            positions,
            use,
            rows_of(bodies.ids, ids),
            bodies.positions,
            bodies.velocities,
            bodies.headings,
            bodies.dims,
            offsets,
            margin,
        )
        return {
            "rogue_ids": ids[found.a],
            "other_ids": bodies.ids[found.b],
            "time_to_conflict": found.time,
            "where": found.point,
        }
    use = np.asarray(ready, dtype=bool)
    if not use.any() or len(bodies.ids) == 0:
        return no_warnings()
    row_of = {int(v): k for k, v in enumerate(bodies.ids.tolist())}
    rogue_ids = np.asarray(ids, dtype=np.int64)[use]
    rows = np.array([row_of.get(int(v), -1) for v in rogue_ids.tolist()], dtype=np.int64)
    seen = rows >= 0  # a look-ahead of a vehicle not on the road now cannot be placed
    rogue_ids, rows = rogue_ids[seen], rows[seen]
    paths = np.asarray(positions, dtype=np.float64)[use][seen]
    if rows.size == 0:
        return no_warnings()
    headings = path_headings(paths, bodies.positions[rows], bodies.headings[rows])
    found = first_conflicts_with_cv(
        paths,
        headings,
        bodies.dims[rows],
        bodies.positions,
        bodies.velocities,
        bodies.headings,
        bodies.dims,
        offsets,
        margin=margin,
        exclude=rows[:, None] == np.arange(len(bodies.ids))[None, :],
        backend=backend,
    )
    return {
        "rogue_ids": rogue_ids[found.a],
        "other_ids": bodies.ids[found.b].copy(),
        "time_to_conflict": found.time,
        "where": found.point,
    }


def rows_of(table_ids: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(n,) row of each of `ids` in `table_ids` (its last occurrence, as a dict keeps it), -1 if absent."""
    table_ids = np.asarray(table_ids, dtype=np.int64)
    ids = np.asarray(ids, dtype=np.int64)
    out = np.empty(len(ids), np.int64)
    _compiled_rows_of()(table_ids, ids, out)
    return out


@functools.cache
def _compiled_rows_of() -> Callable:
    """`_rows_of_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_rows_of_kernel)


def _rows_of_kernel(table_ids, ids, out):
    """out[i] = last row of table_ids equal to ids[i], or -1: a scan for tens of ids against a
    hundred rows, a binary search in the sorted ids for large tables."""
    m = table_ids.shape[0]
    if ids.shape[0] * m <= 4096:
        for i in range(ids.shape[0]):
            out[i] = -1
            for j in range(m - 1, -1, -1):
                if table_ids[j] == ids[i]:
                    out[i] = j
                    break
        return
    order = np.argsort(table_ids, kind="mergesort")  # stable: equal ids keep their row order
    ordered = table_ids[order]
    for i in range(ids.shape[0]):
        k = np.searchsorted(ordered, ids[i], side="right") - 1  # the last of the equal ids
        out[i] = order[k] if k >= 0 and ordered[k] == ids[i] else -1


def as_records(warnings: dict) -> list[dict]:
    """The warnings as `info["conflicts"]` holds them: one plain dict per warning.

    A list (like `info["collisions"]`), so that gymnasium's vector envs can gather the infos of
    sub-envs with different numbers of warnings.
    """
    return [
        {"rogue_id": int(r), "other_id": int(o), "time_to_conflict": float(t), "where": (float(x), float(y))}
        for r, o, t, (x, y) in zip(
            warnings["rogue_ids"].tolist(),
            warnings["other_ids"].tolist(),
            warnings["time_to_conflict"].tolist(),
            warnings["where"].tolist(),
        )
    ]


def constant_velocity_lookahead(
    snapshot: TrafficSnapshot, ids: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """(n, N, 2) positions of vehicles `ids` at `offsets` [s] if they kept their current velocity."""
    row_of = {int(v): k for k, v in enumerate(snapshot.vehicle_id.tolist())}
    rows = np.array([row_of[int(v)] for v in np.asarray(ids).tolist()], dtype=np.int64)
    here = np.stack([snapshot.x[rows], snapshot.y[rows]], axis=1)
    velocity = np.stack([snapshot.vx[rows], snapshot.vy[rows]], axis=1)
    return constant_velocity_paths(here, velocity, offsets)
