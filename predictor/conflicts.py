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
`lookahead_conflicts` is the live step's whole question (look-aheads of vehicles that are among
the others: their headings, bodies and self-exclusion from the others' rows) in one compiled pass
that skips more and orders its hits as it goes, equal bit for bit to `path_headings` +
`first_conflicts_with_cv` (both backends).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir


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


# ---- the live case: look-aheads of vehicles that are themselves among the others -------------------


def lookahead_conflicts(
    paths: np.ndarray,
    use: np.ndarray,
    own: np.ndarray,
    b_positions: np.ndarray,
    b_velocities: np.ndarray,
    b_headings: np.ndarray,
    b_dims: np.ndarray,
    times: np.ndarray,
    margin: float = 1.0,
    min_step: float = 0.05,
    backend: str = "numba",
) -> Conflicts:
    """Look-aheads of vehicles of b against every other vehicle of b at constant velocity.

    `paths` (n, K, 2) are predicted positions at `times` (K,); `own` (n,) the row in b of each
    path's vehicle (-1: not among b) and `use` (n,) bool which paths to test (rows with own < 0
    are left out). A path's heading follows it from its vehicle's current position and heading
    (`path_headings`), its body is its vehicle's, and no vehicle is tested against itself. `a` of
    the result is the row of `paths`. The same answers as `path_headings` + `first_conflicts_with_cv`
    on the selected rows (backend "numpy" runs exactly that with the NumPy reference; "numba" one
    compiled pass, equal bit for bit: tests/test_predictor_conflicts.py).
    """
    paths = np.asarray(paths, dtype=np.float64)
    use = np.asarray(use, dtype=bool)
    own = np.asarray(own, dtype=np.int64)
    b_positions = np.asarray(b_positions, dtype=np.float64)
    b_velocities = np.asarray(b_velocities, dtype=np.float64)
    b_headings = np.asarray(b_headings, dtype=np.float64)
    b_dims = np.asarray(b_dims, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    n, m = len(paths), len(b_positions)
    if paths.ndim != 3 or paths.shape[2] != 2 or use.shape != (n,) or own.shape != (n,):
        raise PredictorError(
            f"lookahead_conflicts: paths {paths.shape}, use {use.shape}, own {own.shape}: "
            f"expected (n, K, 2), (n,), (n,)"
        )
    if own.size and backend == "numpy" and own.max() >= m:
        raise PredictorError(f"lookahead_conflicts: own names row {own.max()} of {m} vehicles")
    if backend == "numpy":
        sel = np.flatnonzero(use & (own >= 0))
        if sel.size == 0:
            return _none()
        rows = own[sel]
        p = paths[sel]
        heads = path_headings(p, b_positions[rows], b_headings[rows], min_step)
        found = first_conflicts_with_cv(
            p,
            heads,
            b_dims[rows],
            b_positions,
            b_velocities,
            b_headings,
            b_dims,
            times,
            margin,
            exclude=rows[:, None] == np.arange(m)[None, :],
            backend="numpy",
        )
        return Conflicts(sel[found.a], found.b, found.time, found.point)
    if backend != "numba":
        raise PredictorError(f"lookahead_conflicts: backend = {backend!r}, expected 'numba' or 'numpy'")
    K = times.shape[0]
    if paths.shape[1] != K:
        raise PredictorError(f"lookahead_conflicts: paths have {paths.shape[1]} points for {K} times")
    if b_positions.shape != (m, 2) or b_velocities.shape != (m, 2) or b_headings.shape != (m,):
        raise PredictorError(
            f"lookahead_conflicts: b_positions {b_positions.shape}, b_velocities {b_velocities.shape}, "
            f"b_headings {b_headings.shape}: expected ({m}, 2), ({m}, 2), ({m},)"
        )
    if b_dims.shape != (m, 2):
        raise PredictorError(f"lookahead_conflicts: b_dims has shape {b_dims.shape}, expected ({m}, 2)")
    if not (np.isfinite(margin) and margin >= 0):
        raise PredictorError(f"lookahead_conflicts: margin = {margin!r}, expected a finite value >= 0")
    prepare, search = _compiled_live()
    sel = np.empty(n, np.int64)
    step = np.empty((2, n, K))
    n_a = prepare(paths, use, own, b_positions, b_velocities, b_headings, b_dims, sel, step)
    if n_a == -3:
        raise PredictorError(f"lookahead_conflicts: own names a row beyond the {m} vehicles")
    if n_a < 0:
        what = "b positions, velocities or headings" if n_a == -2 else "a paths or dims"
        raise PredictorError(f"lookahead_conflicts: {what} hold a non-finite value")
    if n_a == 0 or m == 0 or K == 0:
        return _none()
    sel, step = sel[:n_a], step[:, :n_a]
    # path_headings' arctan2, by NumPy (its SIMD arctan2 differs from libm's in the last bits; it is
    # elementwise, so contiguous planes give what path_headings' strided views give, at half the cost).
    heading = np.arctan2(step[1], step[0])
    out_i = np.empty((n_a * m, 3), np.int64)
    out_f = np.empty((n_a * m, 3))
    count = search(
        paths,
        sel,
        own,
        step,
        heading,
        b_positions,
        b_velocities,
        b_headings,
        b_dims,
        times,
        float(margin),
        float(min_step),
        out_i,
        out_f,
    )
    return Conflicts(
        out_i[:count, 0].copy(), out_i[:count, 1].copy(), out_f[:count, 0].copy(), out_f[:count, 1:].copy()
    )


@functools.cache
def _compiled_live() -> tuple[Callable, Callable]:
    """`_live_prepare` and `_live_search` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    jit = numba.njit(nogil=True, cache=True)
    return jit(_live_prepare), jit(_live_search)


def _live_prepare(paths, use, own, b_pos, b_vel, b_head, b_dims, sel, step):  # noqa: ANN001, ANN202
    """The selected rows (sel) and their steps from the vehicle's position (path_headings' np.diff),
    x and y steps in two planes of `step` (2, n, K); their number, or -1 / -2 if the a or b inputs
    hold a non-finite value, -3 if `own` names a row beyond b."""
    m = b_pos.shape[0]
    for i in range(own.shape[0]):
        if own[i] >= m:
            return -3
    for j in range(m):
        if not (
            math.isfinite(b_pos[j, 0])
            and math.isfinite(b_pos[j, 1])
            and math.isfinite(b_vel[j, 0])
            and math.isfinite(b_vel[j, 1])
            and math.isfinite(b_head[j])
        ):
            return -2
    n_a = 0
    K = paths.shape[1]
    for i in range(paths.shape[0]):
        j = own[i]
        if not use[i] or j < 0:
            continue
        if not (math.isfinite(b_dims[j, 0]) and math.isfinite(b_dims[j, 1])):
            return -1
        px, py = b_pos[j, 0], b_pos[j, 1]
        for k in range(K):
            x, y = paths[i, k, 0], paths[i, k, 1]
            if not (math.isfinite(x) and math.isfinite(y)):
                return -1
            step[0, n_a, k] = x - px
            step[1, n_a, k] = y - py
            px, py = x, y
        sel[n_a] = i
        n_a += 1
    return n_a


def _live_search(
    paths, sel, own, step, heading, b_pos, b_vel, b_head, b_dims, times, margin, min_step, out_i, out_f
):  # noqa: ANN001, ANN202
    """`_first_conflicts_cv_loop` for the live case, path by path (so hits come out in (a, b)
    order, no sort), with shortcuts that skip only times where that loop finds no conflict:
    - while two bodies are far apart, skip ahead by the distance over a bound on how fast it can
      shrink per step: |v_b - w| dt + dev, w the path's mean velocity and dev its largest step
      away from moving at w (the loop's |v_b| dt + the path's largest step counted two cars
      driving side by side as closing at twice their speed);
    - a pair separated along one of b's axes needs no trigonometry of a: along b's axes a's reach
      is at most h_len + h_wid min(1, |d|) (length axis; lateral: the two swapped), d the heading
      difference, so a separation beyond that (and 1e-9 m) is one the exact test also finds; and
      while it exceeds the same bound with the pair's largest |d| along the path, it cannot close
      faster than the distance does, so the times it surely lasts are skipped too;
    - cos and sin of a path's heading at a time are computed once, for every b tested there.
    Every skip is a lower bound by a margin (0.999 of it, at least 1e-4 m of closing per step),
    far beyond rounding. Writes rows (a, b, k) to out_i and (time, x, y) to out_f; returns their
    number."""
    n_a, K = sel.shape[0], times.shape[0]
    m = b_pos.shape[0]
    # Half sizes (length lengthened by the margin), reaches, whole-path boxes, trig and the reach
    # along their own axes (as the exact test computes it) of every vehicle.
    half = np.empty((m, 2))
    reach = np.empty(m)
    box_b = np.empty((m, 4))
    cs_b = np.empty((m, 2))
    r_own = np.empty((m, 2))
    for j in range(m):
        hb0 = b_dims[j, 0] / 2 + margin / 2
        hb1 = b_dims[j, 1] / 2 + 0.0
        half[j, 0], half[j, 1] = hb0, hb1
        reach[j] = math.hypot(hb0, hb1)
        x0, y0 = b_pos[j, 0] + b_vel[j, 0] * times[0], b_pos[j, 1] + b_vel[j, 1] * times[0]
        x1, y1 = b_pos[j, 0] + b_vel[j, 0] * times[K - 1], b_pos[j, 1] + b_vel[j, 1] * times[K - 1]
        box_b[j, 0], box_b[j, 2] = min(x0, x1) - reach[j], max(x0, x1) + reach[j]
        box_b[j, 1], box_b[j, 3] = min(y0, y1) - reach[j], max(y0, y1) + reach[j]
        cb, sb = math.cos(b_head[j]), math.sin(b_head[j])
        cs_b[j, 0], cs_b[j, 1] = cb, sb
        r_own[j, 0] = hb0 * abs(cb * cb + sb * sb) + hb1 * abs(-sb * cb + cb * sb)
        r_own[j, 1] = hb0 * abs(cb * -sb + sb * cb) + hb1 * abs(-sb * -sb + cb * cb)
    dts = np.zeros(K)
    dt_max = 0.0
    for k in range(1, K):
        dts[k] = times[k] - times[k - 1]
        dt_max = max(dt_max, dts[k])
    span = times[K - 1] - times[0]
    # Squared step lengths surely above / below min_step (hypot is within an ulp of the root).
    still_hi = (min_step * (1 + 1e-9)) ** 2
    still_lo = (min_step * (1 - 1e-9)) ** 2
    trig = np.empty((K, 2))
    known = np.zeros(K, np.bool_)
    # b sorted by the low x of its box: a path's candidates are one run of that order (a box
    # reaching the path's box starts at most the widest box's width, plus a metre, below it), so a
    # path meets the few vehicles near it, not all m; they are tested in row order, as before.
    by_lo = np.argsort(box_b[:, 0])
    lo_sorted = box_b[by_lo, 0]
    widest = 0.0
    for j in range(m):
        widest = max(widest, box_b[j, 2] - box_b[j, 0])
    cand = np.empty(m, np.int64)
    rows = 0
    for q in range(n_a):
        i = sel[q]
        me = own[i]
        ha0, ha1 = half[me, 0], half[me, 1]
        reach_a = reach[me]
        wx, wy = 0.0, 0.0  # the path's mean velocity
        if K > 1 and span > 0:
            wx = (paths[i, K - 1, 0] - paths[i, 0, 0]) / span
            wy = (paths[i, K - 1, 1] - paths[i, 0, 1]) / span
        # One pass: path_headings' hold where the vehicle barely moves, the path's box, the range
        # of its headings and its largest step away from moving at w.
        held = b_head[me]
        lo_x, lo_y, hi_x, hi_y = math.inf, math.inf, -math.inf, -math.inf
        h_lo, h_hi, dev2 = math.inf, -math.inf, 0.0
        for k in range(K):
            sx, sy = step[0, q, k], step[1, q, k]
            s2 = sx * sx + sy * sy
            if s2 >= still_hi:
                still = False
            elif s2 <= still_lo:
                still = True
            else:
                still = math.hypot(sx, sy) < min_step  # NumPy's and numba's hypot are libm's
            if still:
                heading[q, k] = held
            else:
                held = heading[q, k]
            h_lo, h_hi = min(h_lo, held), max(h_hi, held)
            x, y = paths[i, k, 0], paths[i, k, 1]
            lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
            if k > 0:
                ex, ey = sx - wx * dts[k], sy - wy * dts[k]
                dev2 = max(dev2, ex * ex + ey * ey)
        dev = math.sqrt(dev2)
        lo_x, lo_y, hi_x, hi_y = lo_x - reach_a, lo_y - reach_a, hi_x + reach_a, hi_y + reach_a
        known[:] = False
        first = np.searchsorted(lo_sorted, lo_x - widest - 1.0, side="left")
        last = np.searchsorted(lo_sorted, hi_x, side="right")
        n_c = last - first
        cand[:n_c] = by_lo[first:last]
        cand[:n_c].sort()
        for c in range(n_c):
            j = cand[c]
            if j == me:
                continue
            if not (
                box_b[j, 0] <= hi_x and lo_x <= box_b[j, 2] and box_b[j, 1] <= hi_y and lo_y <= box_b[j, 3]
            ):
                continue
            near = reach_a + reach[j]
            rx, ry = b_vel[j, 0] - wx, b_vel[j, 1] - wy
            closing = (math.sqrt(rx * rx + ry * ry) * dt_max + dev) * (1 + 1e-9) + 1e-4
            hb0, hb1 = half[j, 0], half[j, 1]
            cb, sb = cs_b[j, 0], cs_b[j, 1]
            rb_len, rb_wid = r_own[j, 0], r_own[j, 1]
            # The pair's largest heading difference along the path, and the bounds it gives.
            d_max = min(max(abs(h_hi - b_head[j]), abs(h_lo - b_head[j])), 1.0)
            far_len = ha0 + ha1 * d_max + 1e-9 + rb_len
            far_wid = ha0 * d_max + ha1 + 1e-9 + rb_wid
            k = 0
            while k < K:
                dx = b_pos[j, 0] + b_vel[j, 0] * times[k] - paths[i, k, 0]
                dy = b_pos[j, 1] + b_vel[j, 1] * times[k] - paths[i, k, 1]
                dist2 = dx * dx + dy * dy
                if dist2 > near * near:
                    k += max(int(0.999 * (math.sqrt(dist2) - near) / closing), 1)
                    continue
                d = min(abs(heading[q, k] - b_head[j]), 1.0)
                p_len, p_wid = abs(dx * cb + dy * sb), abs(dx * -sb + dy * cb)
                if p_len > ha0 + ha1 * d + 1e-9 + rb_len or p_wid > ha0 * d + ha1 + 1e-9 + rb_wid:
                    gap = max(p_len - far_len, p_wid - far_wid)
                    k += max(int(0.999 * gap / closing), 1) if gap > 0 else 1
                    continue
                if not known[k]:
                    trig[k, 0], trig[k, 1] = math.cos(heading[q, k]), math.sin(heading[q, k])
                    known[k] = True
                ca, sa = trig[k, 0], trig[k, 1]
                hit = True
                for ux, uy in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
                    r_a = ha0 * abs(ca * ux + sa * uy) + ha1 * abs(-sa * ux + ca * uy)
                    r_b = hb0 * abs(cb * ux + sb * uy) + hb1 * abs(-sb * ux + cb * uy)
                    if abs(dx * ux + dy * uy) > r_a + r_b:
                        hit = False
                        break
                if hit:
                    t = times[k]
                    out_i[rows, 0], out_i[rows, 1], out_i[rows, 2] = i, j, k
                    out_f[rows, 0] = t
                    out_f[rows, 1] = (paths[i, k, 0] + (b_pos[j, 0] + b_vel[j, 0] * t)) / 2
                    out_f[rows, 2] = (paths[i, k, 1] + (b_pos[j, 1] + b_vel[j, 1] * t)) / 2
                    rows += 1
                    break
                k += 1
    return rows
