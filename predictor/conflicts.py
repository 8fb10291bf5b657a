"""Predicted conflicts: the first time two predicted vehicle bodies come closer than a margin.

A body is a rectangle `length` x `width` centred on the vehicle's position and turned to its
heading. Along a predicted path the heading is the path's own direction (the direction from one
predicted point to the next; the vehicle's current heading while it barely moves). Two bodies are
"in conflict" at a predicted time when they overlap once each is lengthened by `margin` / 2 at both
ends: overlapping bodies, or a bumper-to-bumper gap below `margin` along the direction of travel.
The bodies are not widened: neighbours in adjacent lanes pass within a metre or two of each other
on every highway, and that is not a conflict.

`first_conflicts` tests every pair but looks closely only where it must: where the boxes bounding
the two whole paths touch, then at the predicted times where the bodies' bounding circles touch,
where an exact separating-axis test decides; it is the reference, in NumPy arrays.
`first_conflicts_with_cv` answers the same question against vehicles keeping their velocity (the
live case) with a compiled loop that places them as it goes, stops at a pair's first hit and skips
ahead while two vehicles are far apart (tested equal to the reference; 20 look-aheads against 100
vehicles in tens of microseconds, where the reference's ~60 array calls cost over a millisecond).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from roguesim.predictor.cache import numba_cache_dir
from roguesim.predictor.errors import PredictorError


@dataclass(frozen=True)
class Conflicts:
    """Pairs predicted to conflict: rows of the `a` and `b` inputs, time [s] and place [m]."""

    a: np.ndarray  # int64 (c,), row in the first set of paths
    b: np.ndarray  # int64 (c,), row in the second set of paths
    time: np.ndarray  # float64 (c,), first predicted time of conflict [s]
    point: np.ndarray  # float64 (c, 2), midpoint of the two centres at that time [m]

    def __len__(self) -> int:
        return int(self.a.shape[0])


def _none() -> Conflicts:
    return Conflicts(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2)))


def _checked(name: str, paths, headings, dims) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paths (n, K, 2), headings broadcast to (n, K) and dims (n, 2), or a PredictorError naming the input."""
    paths = np.asarray(paths, dtype=np.float64)
    if paths.ndim != 3 or paths.shape[2] != 2:
        raise PredictorError(f"first_conflicts: {name}_paths has shape {paths.shape}, expected (n, K, 2)")
    n, k = paths.shape[:2]
    headings = np.asarray(headings, dtype=np.float64)
    if headings.shape not in ((n,), (n, k)):
        raise PredictorError(
            f"first_conflicts: {name}_headings has shape {headings.shape}, expected ({n},) or ({n}, {k})"
        )
    headings = np.broadcast_to(headings.reshape(n, -1), (n, k))
    dims = np.asarray(dims, dtype=np.float64)
    if dims.shape != (n, 2):
        raise PredictorError(f"first_conflicts: {name}_dims has shape {dims.shape}, expected ({n}, 2)")
    if not (np.all(np.isfinite(paths)) and np.all(np.isfinite(headings)) and np.all(np.isfinite(dims))):
        raise PredictorError(f"first_conflicts: {name} paths, headings or dims hold a non-finite value")
    return paths, headings, dims


def path_headings(
    paths: np.ndarray, starts: np.ndarray, headings: np.ndarray, min_step: float = 0.05
) -> np.ndarray:
    """(n, K) heading [rad] of each predicted point: the direction from the previous point.

    `starts` (n, 2) are the current positions (the point before the first predicted one) and
    `headings` (n,) the current headings, kept wherever a vehicle moves less than `min_step` metres.
    """
    points = np.concatenate([np.asarray(starts, dtype=np.float64)[:, None, :], paths], axis=1)
    step = np.diff(points, axis=1)
    out = np.arctan2(step[..., 1], step[..., 0])
    still = np.hypot(step[..., 0], step[..., 1]) < min_step
    if np.any(still):
        # Carry the last reliable heading forward (the current one before the first).
        held = np.where(still, np.nan, out)
        held = np.concatenate([np.asarray(headings, dtype=np.float64)[:, None], held], axis=1)
        idx = np.where(np.isnan(held), 0, np.arange(held.shape[1]))
        np.maximum.accumulate(idx, axis=1, out=idx)
        out = np.take_along_axis(held, idx, axis=1)[:, 1:]
    return out


def constant_velocity_paths(positions: np.ndarray, velocities: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(m, K, 2) positions at `times` [s] of vehicles keeping their velocity (m, 2) [m/s]."""
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    return positions[:, None, :] + velocities[:, None, :] * np.asarray(times, dtype=np.float64)[None, :, None]


def boxes_overlap(
    centre_a: np.ndarray,
    heading_a: np.ndarray,
    half_a: np.ndarray,
    centre_b: np.ndarray,
    heading_b: np.ndarray,
    half_b: np.ndarray,
) -> np.ndarray:
    """Elementwise: do oriented rectangles a and b overlap? (separating-axis test on 4 axes).

    Centres (..., 2), headings (...), half sizes (..., 2) as (half length, half width).
    """
    d = centre_b - centre_a
    ca, sa = np.cos(heading_a), np.sin(heading_a)
    cb, sb = np.cos(heading_b), np.sin(heading_b)
    # Unit axes of both boxes: a's length and width directions, then b's.
    axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))
    overlap = np.ones(np.shape(heading_a), dtype=bool)
    for ux, uy in axes:
        reach_a = half_a[..., 0] * np.abs(ca * ux + sa * uy) + half_a[..., 1] * np.abs(-sa * ux + ca * uy)
        reach_b = half_b[..., 0] * np.abs(cb * ux + sb * uy) + half_b[..., 1] * np.abs(-sb * ux + cb * uy)
        overlap &= np.abs(d[..., 0] * ux + d[..., 1] * uy) <= reach_a + reach_b
    return overlap


def first_conflicts(
    a_paths: np.ndarray,
    a_headings: np.ndarray,
    a_dims: np.ndarray,
    b_paths: np.ndarray,
    b_headings: np.ndarray,
    b_dims: np.ndarray,
    times: np.ndarray,
    margin: float = 1.0,
    exclude: np.ndarray | None = None,
) -> Conflicts:
    """Each pair (row of a, row of b) whose predicted bodies conflict, at its first such time.

    Paths (n, K, 2) and (m, K, 2) are positions at `times` (K,) [s]; headings (n, K) / (m, K) per
    point (see `path_headings`; a 1-D (n,) heading is held along the whole path); dims (n, 2) /
    (m, 2) are (length, width) [m]. `exclude` (n, m) bool masks pairs not to test (a vehicle and
    itself when a and b share vehicles). The reference implementation, in NumPy arrays.
    """
    times = np.asarray(times, dtype=np.float64)
    K = times.shape[0]
    a_paths, a_head, a_dims = _checked("a", a_paths, a_headings, a_dims)
    b_paths, b_head, b_dims = _checked("b", b_paths, b_headings, b_dims)
    if a_paths.shape[1] != K or b_paths.shape[1] != K:
        raise PredictorError(
            f"first_conflicts: paths have {a_paths.shape[1]} and {b_paths.shape[1]} points for {K} times"
        )
    if not (np.isfinite(margin) and margin >= 0):
        raise PredictorError(f"first_conflicts: margin = {margin!r}, expected a finite value >= 0")
    half_a = a_dims / 2 + np.array([margin / 2, 0.0])
    half_b = b_dims / 2 + np.array([margin / 2, 0.0])
    if len(a_paths) == 0 or len(b_paths) == 0 or K == 0:
        return _none()

    if exclude is None:
        exclude = np.zeros((len(a_paths), len(b_paths)), dtype=bool)
    else:
        exclude = np.asarray(exclude, dtype=bool)
        if exclude.shape != (len(a_paths), len(b_paths)):
            raise PredictorError(
                f"first_conflicts: exclude has shape {exclude.shape}, "
                f"expected ({len(a_paths)}, {len(b_paths)})"
            )
    return _first_conflicts_numpy(a_paths, a_head, half_a, b_paths, b_head, half_b, exclude, times)


def first_conflicts_with_cv(
    a_paths: np.ndarray,
    a_headings: np.ndarray,
    a_dims: np.ndarray,
    b_positions: np.ndarray,
    b_velocities: np.ndarray,
    b_headings: np.ndarray,
    b_dims: np.ndarray,
    times: np.ndarray,
    margin: float = 1.0,
    exclude: np.ndarray | None = None,
    backend: str = "numba",
) -> Conflicts:
    """`first_conflicts` against vehicles keeping their velocity: b given by positions (m, 2) and
    velocities (m, 2) instead of paths, headings (m,) held.

    The same answers as `first_conflicts(..., constant_velocity_paths(b_positions, b_velocities,
    times), ...)` (tested equal), without building the (m, K, 2) paths: the compiled loop places
    each b vehicle at each time as it goes, which is what a live step needs.
    """
    b_positions = np.asarray(b_positions, dtype=np.float64)
    b_velocities = np.asarray(b_velocities, dtype=np.float64)
    if backend == "numpy":
        paths = constant_velocity_paths(b_positions, b_velocities, times)
        return first_conflicts(a_paths, a_headings, a_dims, paths, b_headings, b_dims, times, margin, exclude)
    if backend != "numba":
        raise PredictorError(f"first_conflicts_with_cv: backend = {backend!r}, expected 'numba' or 'numpy'")
    times = np.asarray(times, dtype=np.float64)
    m = len(b_positions)
    if b_positions.shape != (m, 2) or b_velocities.shape != (m, 2):
        raise PredictorError(
            f"first_conflicts_with_cv: b_positions {b_positions.shape} and b_velocities "
            f"{b_velocities.shape}, expected ({m}, 2) each"
        )
    if not (np.all(np.isfinite(b_positions)) and np.all(np.isfinite(b_velocities))):
        raise PredictorError("first_conflicts_with_cv: b positions or velocities hold a non-finite value")
    a_paths, a_head, a_dims = _checked("a", a_paths, a_headings, a_dims)
    b_head = np.asarray(b_headings, dtype=np.float64)
    b_dims = np.asarray(b_dims, dtype=np.float64)
    if b_head.shape != (m,) or b_dims.shape != (m, 2) or not np.all(np.isfinite(b_head)):
        raise PredictorError(
            f"first_conflicts_with_cv: b_headings {b_head.shape} and b_dims {b_dims.shape}, "
            f"expected finite ({m},) and ({m}, 2)"
        )
    K = times.shape[0]
    if a_paths.shape[1] != K:
        raise PredictorError(f"first_conflicts_with_cv: a_paths have {a_paths.shape[1]} points for {K} times")
    if not (np.isfinite(margin) and margin >= 0):
        raise PredictorError(f"first_conflicts_with_cv: margin = {margin!r}, expected a finite value >= 0")
    if len(a_paths) == 0 or m == 0 or K == 0:
        return _none()
    exclude = np.zeros((len(a_paths), m), bool) if exclude is None else np.asarray(exclude, dtype=bool)
    half_a = a_dims / 2 + np.array([margin / 2, 0.0])
    half_b = b_dims / 2 + np.array([margin / 2, 0.0])
    out = np.empty((len(a_paths) * m, 3), dtype=np.int64)
    count = _compiled_cv()(
        a_paths,
        np.ascontiguousarray(a_head),
        half_a,
        b_positions,
        b_velocities,
        b_head,
        half_b,
        times,
        exclude,
        out,
    )
    ia, ib, tk = out[:count, 0], out[:count, 1], out[:count, 2]
    b_at = b_positions[ib] + b_velocities[ib] * times[tk][:, None]
    return Conflicts(ia.copy(), ib.copy(), times[tk].copy(), (a_paths[ia, tk] + b_at) / 2)


def _first_conflicts_numpy(a_paths, a_head, half_a, b_paths, b_head, half_b, exclude, times) -> Conflicts:
    """The three filters as array operations over all candidate pairs."""
    # 1. Pairs whose whole-path bounding boxes, grown by the bodies' reach, touch.
    reach_a = np.hypot(half_a[:, 0], half_a[:, 1])
    reach_b = np.hypot(half_b[:, 0], half_b[:, 1])
    lo_a, hi_a = a_paths.min(axis=1) - reach_a[:, None], a_paths.max(axis=1) + reach_a[:, None]
    lo_b, hi_b = b_paths.min(axis=1) - reach_b[:, None], b_paths.max(axis=1) + reach_b[:, None]
    touch = np.all((lo_a[:, None, :] <= hi_b[None, :, :]) & (lo_b[None, :, :] <= hi_a[:, None, :]), axis=2)
    touch &= ~exclude
    ia, ib = np.nonzero(touch)
    if ia.size == 0:
        return _none()

    # 2. Times at which the bounding circles touch.
    d = b_paths[ib] - a_paths[ia]  # (c, K, 2)
    near = np.hypot(d[..., 0], d[..., 1]) <= (reach_a[ia] + reach_b[ib])[:, None]
    pc, tk = np.nonzero(near)
    if pc.size == 0:
        return _none()

    # 3. The exact test there; the first hit of each pair (np.nonzero is in row-major order).
    hit = boxes_overlap(
        a_paths[ia[pc], tk],
        a_head[ia[pc], tk],
        half_a[ia[pc]],
        b_paths[ib[pc], tk],
        b_head[ib[pc], tk],
        half_b[ib[pc]],
    )
    pc, tk = pc[hit], tk[hit]
    first = np.ones(pc.size, dtype=bool)
    first[1:] = pc[1:] != pc[:-1]
    pc, tk = pc[first], tk[first]
    point = (a_paths[ia[pc], tk] + b_paths[ib[pc], tk]) / 2
    return Conflicts(ia[pc].astype(np.int64), ib[pc].astype(np.int64), times[tk].copy(), point)


@functools.cache
def _compiled_cv() -> Callable:
    """`_first_conflicts_cv_loop` compiled by numba (cached on disk in the user cache directory:
    compiling it takes about 10 s, which every new process would otherwise pay at its first warning)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_first_conflicts_cv_loop)


def _first_conflicts_cv_loop(a_paths, a_head, half_a, b_pos, b_vel, b_head, half_b, times, exclude, out):  # noqa: ANN001
    """The three filters of `_first_conflicts_numpy` as loops, b at constant velocity (its point k is
    b_pos + b_vel * times[k]), stopping at each pair's first hit and skipping ahead while the two
    are far apart; writes (a, b, k) rows to `out` and returns their number."""
    n, K = a_paths.shape[0], a_paths.shape[1]
    m = b_pos.shape[0]
    box_a = np.empty((n, 4))
    step_a = np.zeros(n)
    for i in range(n):
        reach = math.hypot(half_a[i, 0], half_a[i, 1])
        lo_x, lo_y, hi_x, hi_y = math.inf, math.inf, -math.inf, -math.inf
        for k in range(K):
            x, y = a_paths[i, k, 0], a_paths[i, k, 1]
            lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
            if k > 0:
                sx, sy = x - a_paths[i, k - 1, 0], y - a_paths[i, k - 1, 1]
                step_a[i] = max(step_a[i], sx * sx + sy * sy)
        step_a[i] = math.sqrt(step_a[i])
        box_a[i, 0], box_a[i, 1], box_a[i, 2], box_a[i, 3] = (
            lo_x - reach,
            lo_y - reach,
            hi_x + reach,
            hi_y + reach,
        )
    dt_max = 0.0
    for k in range(1, K):
        dt_max = max(dt_max, times[k] - times[k - 1])
    rows = 0
    for j in range(m):
        reach_b = math.hypot(half_b[j, 0], half_b[j, 1])
        x0, y0 = b_pos[j, 0] + b_vel[j, 0] * times[0], b_pos[j, 1] + b_vel[j, 1] * times[0]
        x1, y1 = b_pos[j, 0] + b_vel[j, 0] * times[K - 1], b_pos[j, 1] + b_vel[j, 1] * times[K - 1]
        lo_x, hi_x = min(x0, x1) - reach_b, max(x0, x1) + reach_b
        lo_y, hi_y = min(y0, y1) - reach_b, max(y0, y1) + reach_b
        step_b = math.hypot(b_vel[j, 0], b_vel[j, 1]) * dt_max
        cb, sb = math.cos(b_head[j]), math.sin(b_head[j])
        for i in range(n):
            if exclude[i, j]:
                continue
            if not (
                box_a[i, 0] <= hi_x and lo_x <= box_a[i, 2] and box_a[i, 1] <= hi_y and lo_y <= box_a[i, 3]
            ):
                continue
            near = math.hypot(half_a[i, 0], half_a[i, 1]) + reach_b
            closing = step_a[i] + step_b
            k = 0
            while k < K:
                dx = b_pos[j, 0] + b_vel[j, 0] * times[k] - a_paths[i, k, 0]
                dy = b_pos[j, 1] + b_vel[j, 1] * times[k] - a_paths[i, k, 1]
                dist2 = dx * dx + dy * dy
                if dist2 > near * near:
                    skip = int(0.999 * (math.sqrt(dist2) - near) / closing) if closing > 0 else K
                    k += max(skip, 1)
                    continue
                ca, sa = math.cos(a_head[i, k]), math.sin(a_head[i, k])
                hit = True
                for ux, uy in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
                    r_a = half_a[i, 0] * abs(ca * ux + sa * uy) + half_a[i, 1] * abs(-sa * ux + ca * uy)
                    r_b = half_b[j, 0] * abs(cb * ux + sb * uy) + half_b[j, 1] * abs(-sb * ux + cb * uy)
                    if abs(dx * ux + dy * uy) > r_a + r_b:
                        hit = False
                        break
                if hit:
                    out[rows, 0], out[rows, 1], out[rows, 2] = i, j, k
                    rows += 1
                    break
                k += 1
    # Row-major (a, b) order, as first_conflicts reports them.
    order = np.argsort(out[:rows, 0] * m + out[:rows, 1])
    out[:rows] = out[:rows][order]
    return rows
