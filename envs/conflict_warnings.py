"""Conflict warnings: which rogue's look-ahead is predicted to conflict with which vehicle, how
likely, how soon and where.

At a step, each ready rogue vehicle's look-ahead (its modes and their probabilities where the
predictor has them, else its one path) is set against every other vehicle's path over the same
offsets: another ready rogue's own look-ahead (its mean), every other vehicle (the ego's included)
at constant velocity. The test is the one the scorer counts (`roguesim.predictor.conflict_criterion`:
same lane, bumper gap below 1 m or time to collision below 1.5 s); a pair's risk is the probability
of the modes in conflict (0 or 1 for a point predictor), and a warning is raised at risk >=
`threshold`. The same function scores any look-ahead: the conflict study passes the rogues'
constant-velocity paths to compare with the MNN's.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from roguesim.envs.snapshot import TrafficSnapshot
from roguesim.envs.traffic_arrays import F, I
from roguesim.predictor.conflict_criterion import (
    DEFAULT_THRESHOLD,
    GAP_MIN,
    constant_velocity_paths,
    lookahead_risk,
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
        "risk": np.zeros(0),
        "time_to_conflict": np.zeros(0),
        "where": np.zeros((0, 2)),
    }


def step_risks(
    bodies: Bodies | TrafficSnapshot,
    ids: np.ndarray,
    ready: np.ndarray,
    positions: np.ndarray,
    offsets: np.ndarray,
    modes: np.ndarray | None = None,
    mode_probs: np.ndarray | None = None,
    gap_min: float = GAP_MIN,
    max_severity: float = 1.0,
    backend: str = "numba",
) -> dict:
    """Every pair (ready rogue, other vehicle) that some mode brings below `max_severity`, as arrays:
    rogue id, other id, risk, time to conflict [s] (inf: none at the thresholds), place (x, y) [m]
    and severity (`predictor.conflict_criterion.severity`, smallest over the modes).

    `ids`, `ready`, `positions` (n, N, 2), `offsets` (N,) and optionally `modes` (n, K, N, 2) and
    `mode_probs` (n, K) are a step's look-ahead (the online predictor's `Predictions`). backend
    "numba": one compiled pass; "numpy": the NumPy reference, equal to the bit
    (`predictor.conflict_criterion.lookahead_risk`).
    """
    if isinstance(bodies, TrafficSnapshot):
        bodies = bodies_of(bodies)
    ids = np.asarray(ids, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    use = np.asarray(ready, dtype=bool)
    if not use.any() or len(bodies.ids) == 0:
        return {**no_warnings(), "severity": np.zeros(0)}
    own = rows_of(bodies.ids, ids)
    own[~use] = -1  # only ready look-aheads warn; one of a vehicle not on the road cannot be placed
    if modes is None:
        modes, mode_probs = positions[:, None], np.ones((len(ids), 1))
    found = lookahead_risk(
        modes,
        np.asarray(mode_probs),
        positions,  # a rogue's neighbours see its own look-ahead
        own,
        bodies.positions,
        bodies.velocities,
        bodies.dims,
        offsets,
        gap_min=gap_min,
        max_severity=max_severity,
        backend=backend,
    )
    return {
        "rogue_ids": ids[found.a],
        "other_ids": bodies.ids[found.b].copy(),
        "risk": found.risk,
        "time_to_conflict": found.time,
        "where": found.point,
        "severity": found.severity,
    }


def conflict_warnings(
    bodies: Bodies | TrafficSnapshot,
    ids: np.ndarray,
    ready: np.ndarray,
    positions: np.ndarray,
    offsets: np.ndarray,
    margin: float = GAP_MIN,
    modes: np.ndarray | None = None,
    mode_probs: np.ndarray | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    backend: str = "numba",
) -> dict:
    """The warnings of a step as arrays (`step_risks`' pairs with risk >= `threshold` and > 0):
    rogue id, other id, risk, time to conflict [s] and place (x, y) [m] of each; `margin` is the
    bumper gap [m] below which a pair is in conflict."""
    risks = step_risks(bodies, ids, ready, positions, offsets, modes, mode_probs, margin, backend=backend)
    keep = (risks["risk"] >= threshold) & (risks["risk"] > 0)
    return {key: value[keep] for key, value in risks.items() if key != "severity"}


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
        {
            "rogue_id": int(r),
            "other_id": int(o),
            "risk": float(p),
            "time_to_conflict": float(t),
            "where": (float(x), float(y)),
        }
        for r, o, p, t, (x, y) in zip(
            warnings["rogue_ids"].tolist(),
            warnings["other_ids"].tolist(),
            warnings["risk"].tolist(),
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
