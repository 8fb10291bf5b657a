"""What a conflict is: one definition for real traffic, predicted paths and their probability.

A follower and its leader in the same lane are in conflict when their bumper-to-bumper gap is below
`gap_min` (1 m; overlapping bodies have a negative gap) or their time to collision (gap over
closing speed, while closing) is below `ttc_max` (1.5 s). The scorer reads it off real traffic
(`in_conflict` on the same-lane leader, predictor.conflict_scoring), the warnings off predicted
paths (`path_conflicts`): two paths are in the same lane at a predicted time when their lateral
distance is below `lateral` (half a lane) or the bodies' half widths, the one ahead is the leader,
and speeds are the paths' own (point to point). A predictor with modes gives a probability
(`lookahead_risk`): the mass of the modes whose path conflicts.

`severity` is the scale of both thresholds at which a pair starts to count: min(gap / gap_min,
TTC / ttc_max), a conflict when below 1; a point predictor's warnings swept over that scale give
its recall/false-alarm curve. NumPy only.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir

GAP_MIN = 1.0  # [m] bumper-to-bumper gap below which a pair is in conflict
TTC_MAX = 1.5  # [s] time to collision below which a pair is in conflict
LATERAL = 2.0  # [m] lateral distance below which two predicted vehicles share a lane (half a lane)
# Risk at which a warning is raised by default (the env's "conflict_threshold"): the lowest on the
# sequence MNN's recall / false-alarm curve within 30 false alarms a minute (docs/conflicts.md).
DEFAULT_THRESHOLD = 0.45
# [m/s^2] deceleration rate to avoid a crash above which a following pair counts as a conflict
# (Archer 2005, "Indicators for traffic safety assessment and prediction", KTH; widely used since).
DRAC_CRITICAL = 3.35


def gap_and_ttc(
    x_follower: np.ndarray,
    length_follower: np.ndarray,
    speed_follower: np.ndarray,
    x_leader: np.ndarray,
    length_leader: np.ndarray,
    speed_leader: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Bumper-to-bumper gap [m] and time to collision [s] of followers behind their leaders.

    Positions are body centres along the road; TTC is the gap (0 if the bodies overlap) over the
    closing speed, inf unless the follower closes in by more than 1 cm/s.
    """
    gap = (x_leader - x_follower) - (length_leader + length_follower) / 2
    closing = speed_follower - speed_leader
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0.01, np.maximum(gap, 0.0) / np.maximum(closing, 0.01), np.inf)
    return gap, ttc


def drac(gap: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """Deceleration rate to avoid a crash [m/s^2]: closing^2 / (2 gap) while closing, 0 otherwise
    (inf when the bodies already touch and still close). `closing` = follower speed - leader's."""
    gap = np.asarray(gap, dtype=np.float64)
    closing = np.asarray(closing, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(gap > 0, closing**2 / (2.0 * np.where(gap > 0, gap, 1.0)), np.inf)
    return np.where(closing > 0.01, rate, 0.0)


def pet(gap: np.ndarray, speed_follower: np.ndarray) -> np.ndarray:
    """Post-encroachment time of a following pair [s]: from the leader's rear leaving a point to the
    follower's front reaching it, at the follower's speed (gap / speed; inf when stopped)."""
    gap = np.asarray(gap, dtype=np.float64)
    v = np.asarray(speed_follower, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(v > 0.1, np.maximum(gap, 0.0) / np.maximum(v, 0.1), np.inf)


def severity(
    gap: np.ndarray, ttc: np.ndarray, gap_min: float = GAP_MIN, ttc_max: float = TTC_MAX
) -> np.ndarray:
    """min(gap / gap_min, ttc / ttc_max): below 1 is a conflict, below s one at thresholds scaled by s."""
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where(gap < 0, -np.inf, gap / gap_min if gap_min > 0 else np.inf)
        t = ttc / ttc_max if ttc_max > 0 else np.full(np.shape(ttc), np.inf)
    return np.minimum(g, t)


def in_conflict(
    gap: np.ndarray, ttc: np.ndarray, gap_min: float = GAP_MIN, ttc_max: float = TTC_MAX
) -> np.ndarray:
    """The conflict test itself: gap below `gap_min` or time to collision below `ttc_max`."""
    return (np.asarray(gap) < gap_min) | (np.asarray(ttc) < ttc_max)


def constant_velocity_paths(positions: np.ndarray, velocities: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(m, N, 2) positions at `times` [s] of vehicles keeping their velocity (m, 2) [m/s]."""
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    return positions[:, None, :] + velocities[:, None, :] * np.asarray(times, dtype=np.float64)[None, :, None]


@dataclass(frozen=True)
class PathConflicts:
    """Per pair of paths: severity (min over the horizon) and first conflict (index, -1 for none)."""

    severity: np.ndarray  # (c,) min over predicted times of `severity`, inf if never in one lane
    first: np.ndarray  # (c,) int64 index of the first predicted time in conflict, -1 for none


def path_conflicts(
    a_paths: np.ndarray,
    a_start: np.ndarray,
    a_dims: np.ndarray,
    b_paths: np.ndarray,
    b_start: np.ndarray,
    b_dims: np.ndarray,
    times: np.ndarray,
    gap_min: float = GAP_MIN,
    ttc_max: float = TTC_MAX,
    lateral: float = LATERAL,
) -> PathConflicts:
    """The conflict test along paired predicted paths: row i of a against row i of b.

    Paths (c, N, 2) are world positions (x along the road) at `times` (N,) [s] after now; starts
    (c, 2) the current positions (the speed at the first time is from there); dims (c, 2) (length,
    width) [m]. At each time the one ahead is the leader and the pair counts only while in one lane.
    """
    a_paths = np.asarray(a_paths, dtype=np.float64)
    b_paths = np.asarray(b_paths, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    c, N = a_paths.shape[:2]
    if a_paths.shape != (c, N, 2) or b_paths.shape != (c, N, 2) or times.shape != (N,):
        raise PredictorError(
            f"path_conflicts: a_paths {a_paths.shape}, b_paths {b_paths.shape}, times {times.shape}: "
            f"expected (c, N, 2), (c, N, 2), (N,)"
        )
    if c == 0 or N == 0:
        return PathConflicts(np.full(c, np.inf), np.full(c, -1, np.int64))
    dt = np.diff(np.concatenate([[0.0], times]))
    if np.any(dt <= 0):
        raise PredictorError("path_conflicts: times must be positive and increasing")
    a_dims = np.asarray(a_dims, dtype=np.float64)
    b_dims = np.asarray(b_dims, dtype=np.float64)
    ax, bx = a_paths[..., 0], b_paths[..., 0]
    va = np.diff(ax, axis=1, prepend=np.asarray(a_start, dtype=np.float64)[:, :1]) / dt
    vb = np.diff(bx, axis=1, prepend=np.asarray(b_start, dtype=np.float64)[:, :1]) / dt
    a_ahead = ax >= bx
    length_sum = (a_dims[:, :1] + b_dims[:, :1]) / 2
    gap = np.abs(ax - bx) - length_sum
    closing = np.where(a_ahead, vb - va, va - vb)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0.01, np.maximum(gap, 0.0) / np.maximum(closing, 0.01), np.inf)
    lane = np.maximum(lateral, (a_dims[:, 1:] + b_dims[:, 1:]) / 2)
    same = np.abs(a_paths[..., 1] - b_paths[..., 1]) < lane
    s = np.where(same, severity(gap, ttc, gap_min, ttc_max), np.inf)
    hit = same & in_conflict(gap, ttc, gap_min, ttc_max)
    first = np.where(hit.any(axis=1), np.argmax(hit, axis=1), -1)
    return PathConflicts(s.min(axis=1), first.astype(np.int64))


@dataclass(frozen=True)
class Risks:
    """Rogue-vehicle pairs with a predicted conflict in some mode (rows of the two inputs)."""

    a: np.ndarray  # (c,) int64 row of the look-ahead
    b: np.ndarray  # (c,) int64 row of the other vehicle
    risk: np.ndarray  # (c,) probability mass of the modes whose path conflicts
    time: np.ndarray  # (c,) earliest predicted conflict time among those modes [s] (inf: none)
    point: np.ndarray  # (c, 2) midpoint of the two at that time (the current one if none) [m]
    severity: np.ndarray  # (c,) smallest severity over the modes (see `severity`)

    def __len__(self) -> int:
        return int(self.a.shape[0])


def lookahead_risk(
    modes: np.ndarray,
    mode_probs: np.ndarray,
    paths: np.ndarray,
    own: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    dims: np.ndarray,
    times: np.ndarray,
    gap_min: float = GAP_MIN,
    ttc_max: float = TTC_MAX,
    lateral: float = LATERAL,
    max_severity: float = 1.0,
    backend: str = "numba",
) -> Risks:
    """Each look-ahead against every other vehicle's path: the pairs with severity below `max_severity`.

    `modes` (n, K, N, 2) are the look-aheads' mode paths and `mode_probs` (n, K) their probabilities
    (a point predictor: K = 1, probability 1), `paths` (n, N, 2) each look-ahead's path as the other
    vehicles see it (its mean); `own` (n,) the row of each look-ahead's vehicle among the m vehicles
    (-1: not used). `positions`, `velocities` and `dims` (m, 2) are every vehicle's current centre,
    velocity and (length, width): the others follow `paths` where they have a look-ahead and keep
    their velocity otherwise (`other_paths`). A pair's risk is the probability of the modes in
    conflict (`path_conflicts`); pairs that no mode brings below `max_severity` are left out.
    backend "numpy": `path_conflicts` on every mode of every pair near enough (the reference);
    "numba": one compiled pass, equal to it bit for bit (tests/test_predictor_conflicts.py).
    """
    modes = np.asarray(modes, dtype=np.float64)
    probs = np.asarray(mode_probs, dtype=np.float64)
    paths = np.asarray(paths, dtype=np.float64)
    own = np.asarray(own, dtype=np.int64)
    positions = np.asarray(positions, dtype=np.float64)
    velocities = np.asarray(velocities, dtype=np.float64)
    dims = np.asarray(dims, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    n, K, N = modes.shape[:3] if modes.ndim == 4 else (len(modes), 0, 0)
    m = len(positions)
    if modes.shape != (n, K, N, 2) or probs.shape != (n, K) or own.shape != (n,) or paths.shape != (n, N, 2):
        raise PredictorError(
            f"lookahead_risk: modes {modes.shape}, mode_probs {probs.shape}, paths {paths.shape}, "
            f"own {own.shape}: expected (n, K, N, 2), (n, K), (n, N, 2), (n,)"
        )
    if positions.shape != (m, 2) or velocities.shape != (m, 2) or dims.shape != (m, 2) or times.shape != (N,):
        raise PredictorError(
            f"lookahead_risk: positions {positions.shape}, velocities {velocities.shape}, dims "
            f"{dims.shape}, times {times.shape}: expected ({m}, 2) each and ({N},)"
        )
    if own.size and own.max() >= m:
        raise PredictorError(f"lookahead_risk: own names row {own.max()} of {m} vehicles")
    if backend not in ("numba", "numpy"):
        raise PredictorError(f"lookahead_risk: backend = {backend!r}, expected 'numba' or 'numpy'")
    dt = np.diff(times, prepend=0.0)
    if N and not dt.min() > 0:
        raise PredictorError("lookahead_risk: times must be positive and increasing")
    if backend == "numpy":  # the compiled pass checks as it goes
        for name, value in (
            ("modes", modes),
            ("paths", paths),
            ("positions", positions),
            ("velocities", velocities),
        ):
            if not np.all(np.isfinite(value)):
                raise PredictorError(f"lookahead_risk: {name} hold a non-finite value")
    path_of = np.full(m, -1, np.int64)
    mine = np.flatnonzero(own >= 0)
    path_of[own[mine]] = mine
    if n == 0 or m == 0 or N == 0 or K == 0:
        ia = ib = np.zeros(0, np.int64)
        sev, first = np.zeros((0, K)), np.zeros((0, K), np.int64)
    else:
        pairs = _risk_pairs_numba if backend == "numba" else _risk_pairs_numpy
        ia, ib, sev, first = pairs(
            modes, paths, own, path_of, positions, velocities, dims, times, dt,
            gap_min, ttc_max, lateral, max_severity,
        )  # fmt: skip
    c = ia.size
    if c == 0:
        return Risks(*(np.zeros(0, np.int64),) * 2, *(np.zeros(0),) * 2, np.zeros((0, 2)), np.zeros(0))
    rows = own[ia]
    hit = first >= 0
    risk = np.sum(np.where(hit, probs[ia], 0.0), axis=1)
    t_mode = np.where(hit, times[np.maximum(first, 0)], np.inf)
    best = np.argmin(t_mode, axis=1)
    t = t_mode[np.arange(c), best]
    k = np.maximum(first[np.arange(c), best], 0)
    other = np.where(
        (path_of[ib] >= 0)[:, None],
        paths[np.maximum(path_of[ib], 0), k],
        positions[ib] + velocities[ib] * times[k][:, None],
    )
    point = np.where(
        np.isfinite(t)[:, None], (modes[ia, best, k] + other) / 2, (positions[rows] + positions[ib]) / 2
    )
    low = sev.min(axis=1)
    keep = low < max_severity
    return Risks(ia[keep], ib[keep], risk[keep], t[keep], point[keep], low[keep])


def other_paths(
    paths: np.ndarray, path_of: np.ndarray, positions: np.ndarray, velocities: np.ndarray, times: np.ndarray
) -> np.ndarray:
    """(m, N, 2) every vehicle's path: row `path_of[j]` of `paths` where >= 0, else constant velocity."""
    out = constant_velocity_paths(positions, velocities, times)
    has = path_of >= 0
    out[has] = paths[path_of[has]]
    return out


def _risk_pairs_numpy(
    modes: np.ndarray,
    paths: np.ndarray,
    own: np.ndarray,
    path_of: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    dims: np.ndarray,
    times: np.ndarray,
    dt: np.ndarray,
    gap_min: float,
    ttc_max: float,
    lateral: float,
    max_severity: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Candidate pairs (`_candidates`) and each mode's severity and first conflict (c, K), by
    `path_conflicts`."""
    K, N = modes.shape[1:3]
    others = other_paths(paths, path_of, positions, velocities, times)
    ia, ib = _candidates(modes, own, positions, dims, others, times, gap_min, ttc_max, lateral, max_severity)
    c = ia.size
    rows = own[ia]
    found = path_conflicts(
        modes[ia].reshape(c * K, N, 2),
        np.repeat(positions[rows], K, axis=0),
        np.repeat(dims[rows], K, axis=0),
        np.repeat(others[ib], K, axis=0),
        np.repeat(positions[ib], K, axis=0),
        np.repeat(dims[ib], K, axis=0),
        times,
        gap_min,
        ttc_max,
        lateral,
    )
    return ia, ib, found.severity.reshape(c, K), found.first.reshape(c, K)


def _risk_pairs_numba(
    modes: np.ndarray,
    paths: np.ndarray,
    own: np.ndarray,
    path_of: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    dims: np.ndarray,
    times: np.ndarray,
    dt: np.ndarray,
    gap_min: float,
    ttc_max: float,
    lateral: float,
    max_severity: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`_risk_pairs_numpy` in one compiled pass (the others placed as it goes)."""
    n, K = modes.shape[:2]
    m = len(positions)
    out_i = np.empty((n * m, 2), np.int64)
    out_sev = np.empty((n * m, K))
    out_first = np.empty((n * m, K), np.int64)
    count = _compiled_risk()(
        np.ascontiguousarray(modes), np.ascontiguousarray(paths), own, path_of, positions, velocities,
        dims, times, dt, float(gap_min), float(ttc_max), float(lateral), float(max_severity),
        out_i, out_sev, out_first,
    )  # fmt: skip
    if count < 0:
        what = ("modes", "paths", "positions", "velocities")[-count - 1]
        raise PredictorError(f"lookahead_risk: {what} hold a non-finite value")
    return out_i[:count, 0], out_i[:count, 1], out_sev[:count], out_first[:count]


@functools.cache
def _compiled_risk() -> Callable:
    """`_risk_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_risk_kernel)


def _risk_kernel(  # noqa: C901  (a numba kernel: one fused loop, held equal to its NumPy reference)
    modes, paths, own, path_of, pos, vel, dims, times, dt, gap_min, ttc_max, lateral, max_sev,
    out_i, out_sev, out_first,
):  # fmt: skip
    """`_candidates` and `path_conflicts` of every mode of every candidate pair as loops, the others
    placed as `other_paths` places them; writes the pairs to out_i, each mode's severity and first
    conflict to out_sev and out_first, returns the number of pairs (in (look-ahead, vehicle) row
    order, as np.nonzero gives them), or -1 .. -4 if modes, paths, positions or velocities hold a
    non-finite value."""
    n, K, N = modes.shape[0], modes.shape[1], modes.shape[2]
    m = pos.shape[0]
    inf = math.inf
    for j in range(m):
        if not (math.isfinite(pos[j, 0]) and math.isfinite(pos[j, 1])):
            return -3
        if not (math.isfinite(vel[j, 0]) and math.isfinite(vel[j, 1])):
            return -4
    for v in modes.ravel():
        if not math.isfinite(v):
            return -1
    for v in paths.ravel():
        if not math.isfinite(v):
            return -2
    # Every vehicle's path, ranges of x, y and x speed over it (current position included).
    bx_all = np.empty((m, N))
    by_all = np.empty((m, N))
    rb = np.empty((m, 6))
    for j in range(m):
        x0, y0 = pos[j, 0], pos[j, 1]
        lo_x, hi_x, lo_y, hi_y, lo_v, hi_v = x0, x0, y0, y0, inf, -inf
        px = x0
        r = path_of[j]
        for k in range(N):
            if r >= 0:
                x, y = paths[r, k, 0], paths[r, k, 1]
            else:
                x, y = pos[j, 0] + vel[j, 0] * times[k], pos[j, 1] + vel[j, 1] * times[k]
            bx_all[j, k], by_all[j, k] = x, y
            lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
            v = (x - px) / dt[k]
            lo_v, hi_v = min(lo_v, v), max(hi_v, v)
            px = x
        rb[j, 0], rb[j, 1], rb[j, 2], rb[j, 3], rb[j, 4], rb[j, 5] = lo_x, hi_x, lo_y, hi_y, lo_v, hi_v
    s_gate = max(max_sev, 0.0)
    s_skip = max(max_sev, 1.0)
    dt_max = 0.0
    for k in range(N):
        dt_max = max(dt_max, dt[k])
    rows = 0
    for i in range(n):
        me = own[i]
        if me < 0:
            continue
        x0, y0 = pos[me, 0], pos[me, 1]
        lo_x, hi_x, lo_y, hi_y, lo_v, hi_v = x0, x0, y0, y0, inf, -inf
        for q in range(K):
            px = x0
            for k in range(N):
                x, y = modes[i, q, k, 0], modes[i, q, k, 1]
                lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
                v = (x - px) / dt[k]
                lo_v, hi_v = min(lo_v, v), max(hi_v, v)
                px = x
        for j in range(m):
            if j == me:
                continue
            closing = max(max(hi_v - rb[j, 4], rb[j, 5] - lo_v), 0.0)
            reach = (dims[me, 0] + dims[j, 0]) / 2 + s_gate * max(gap_min, ttc_max * closing)
            dx = max(rb[j, 0] - hi_x, lo_x - rb[j, 1])
            dy = max(rb[j, 2] - hi_y, lo_y - rb[j, 3])
            lane = max(lateral, (dims[me, 1] + dims[j, 1]) / 2)
            if not (dx < reach and dy < lane):
                continue
            half_len = (dims[me, 0] + dims[j, 0]) / 2
            # While the two are farther apart along x than any conflict at scale s_skip reaches,
            # skip the times their x distance cannot close that gap (it shrinks at most `closing`
            # per second): every skipped time has a severity above s_skip (and >= 1), so the
            # first conflicts and any severity below max_sev are the reference's.
            far = s_skip * max(gap_min, ttc_max * closing) + half_len
            shrink = closing * dt_max * (1 + 1e-9) + 1e-6
            for q in range(K):
                best, first = inf, -1
                k = 0
                while k < N:
                    ax, bx = modes[i, q, k, 0], bx_all[j, k]
                    spare = abs(ax - bx) - far
                    if spare > 0:
                        step = int(0.999 * spare / shrink)
                        if step >= 1:
                            k += step
                            continue
                    pax = modes[i, q, k - 1, 0] if k > 0 else x0
                    pbx = bx_all[j, k - 1] if k > 0 else pos[j, 0]
                    va, vb = (ax - pax) / dt[k], (bx - pbx) / dt[k]
                    same = abs(modes[i, q, k, 1] - by_all[j, k]) < lane
                    k += 1
                    if not same:
                        continue
                    gap = abs(ax - bx) - half_len
                    closing_k = vb - va if ax >= bx else va - vb
                    ttc = max(gap, 0.0) / max(closing_k, 0.01) if closing_k > 0.01 else inf
                    g = -inf if gap < 0 else (gap / gap_min if gap_min > 0 else inf)
                    t = ttc / ttc_max if ttc_max > 0 else inf
                    best = min(best, min(g, t))
                    if first < 0 and (gap < gap_min or ttc < ttc_max):
                        first = k - 1
                out_sev[rows, q] = best
                out_first[rows, q] = first
            out_i[rows, 0], out_i[rows, 1] = i, j
            rows += 1
    return rows


def _candidates(
    modes: np.ndarray,
    own: np.ndarray,
    positions: np.ndarray,
    dims: np.ndarray,
    others: np.ndarray,
    times: np.ndarray,
    gap_min: float,
    ttc_max: float,
    lateral: float,
    max_severity: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(look-ahead row, vehicle row) of the pairs that may reach `max_severity`; every other pair is
    surely farther apart, at every predicted time, than the thresholds' reach."""
    use = np.flatnonzero(own >= 0)
    if use.size == 0 or len(positions) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a = modes[use]  # (u, K, N, 2)
    start_a = positions[own[use]]
    # Ranges over the horizon (current position included) and the fastest speed along x, both ways.
    a_lo = np.minimum(a.min(axis=(1, 2)), start_a)
    a_hi = np.maximum(a.max(axis=(1, 2)), start_a)
    b_lo = np.minimum(others.min(axis=1), positions)
    b_hi = np.maximum(others.max(axis=1), positions)
    dt = np.diff(np.concatenate([[0.0], times]))
    va = np.diff(a[..., 0], axis=2, prepend=np.broadcast_to(start_a[:, None, None, 0], a.shape[:2] + (1,)))
    va = va / dt
    vb = np.diff(others[..., 0], axis=1, prepend=positions[:, :1]) / dt
    va_lo, va_hi = va.min(axis=(1, 2)), va.max(axis=(1, 2))
    vb_lo, vb_hi = vb.min(axis=1), vb.max(axis=1)
    closing = np.maximum(np.maximum(va_hi[:, None] - vb_lo[None, :], vb_hi[None, :] - va_lo[:, None]), 0.0)
    # A pair in conflict at scale s has a gap below s gap_min or below s ttc_max times its closing.
    s = max(max_severity, 0.0)
    reach = (dims[own[use], 0][:, None] + dims[None, :, 0]) / 2 + s * np.maximum(gap_min, ttc_max * closing)
    dx = np.maximum(b_lo[None, :, 0] - a_hi[:, None, 0], a_lo[:, None, 0] - b_hi[None, :, 0])
    dy = np.maximum(b_lo[None, :, 1] - a_hi[:, None, 1], a_lo[:, None, 1] - b_hi[None, :, 1])
    lane = np.maximum(lateral, (dims[own[use], 1][:, None] + dims[None, :, 1]) / 2)
    near = (dx < reach) & (dy < lane)
    near[np.arange(use.size), own[use]] = False  # not with itself
    u, ib = np.nonzero(near)
    return use[u], ib
