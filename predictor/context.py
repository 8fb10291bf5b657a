"""Traffic context of each vehicle in one frame: what the interaction-aware network reads.

The one definition of the context inputs (docs/mnn.md, "Context inputs"), as NumPy over the
arrays of one frame (every vehicle on the road at one instant) or of many frames at once. The
same functions serve NGSIM frames (`predictor.ngsim`), generated datasets (`roguesim.dataset`)
and the live environment (`roguesim.envs.online`, from the env's traffic snapshot).

Every input is zero when the vehicle does not interact: no leader within LEADER_RANGE, nobody
within AHEAD_RANGE ahead. Speeds are along the road (x), in m/s; lanes are integer ids with
lane - 1 the lane to the left (highway-env's lane index and NGSIM's Lane_ID both count that way).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir

LEADER_RANGE = 100.0  # m: an own-lane vehicle further ahead than this is no leader
AHEAD_RANGE = 50.0  # m: "traffic ahead" is within this distance
# Gaps are counted from this distance up: centre-to-centre gaps of a few metres occur while a
# vehicle changes into a lane (lane ids switch before positions separate) and would otherwise
# give inverse gaps a hundred times the usual ones.
MIN_GAP = 5.0

CONTEXT_INPUTS: dict[str, str] = {
    "lead_dv": "own-lane leader's speed minus own speed [m/s]",
    "lead_inv_gap": "1 / distance to the own-lane leader, centre to centre, at least MIN_GAP [1/m]",
    "lead_closing": "lead_dv * lead_inv_gap: signed inverse time to collision [1/s]",
    "ahead_dv": "mean speed minus own of vehicles 0-50 m ahead in the own and adjacent lanes [m/s]",
    "left_dv": "mean speed minus own of vehicles 0-50 m ahead in the lane to the left [m/s]",
    "right_dv": "mean speed minus own of vehicles 0-50 m ahead in the lane to the right [m/s]",
}
CONTEXT_NAMES = tuple(CONTEXT_INPUTS)


def check_names(names: Sequence[str], where: str = "context") -> tuple[str, ...]:
    """The names as a tuple; PredictorError naming an unknown one."""
    names = tuple(names)
    for name in names:
        if name not in CONTEXT_INPUTS:
            raise PredictorError(
                f"{where}: unknown context input {name!r} (known: {', '.join(CONTEXT_NAMES)})"
            )
    if len(set(names)) != len(names):
        raise PredictorError(f"{where}: context inputs repeated in {list(names)}")
    return names


def frame_context(
    x: np.ndarray,
    lane: np.ndarray,
    vx: np.ndarray,
    rows: np.ndarray | None = None,
    names: Sequence[str] = CONTEXT_NAMES,
    backend: str = "numpy",
) -> np.ndarray:
    """Context (len(rows), C) of vehicles `rows` (default all) among every vehicle of one frame.

    x (n,) positions along the road [m], lane (n,) lane ids, vx (n,) speeds along the road [m/s].
    Vectorised over vehicles (an n_rows x n pairwise pass; n is a frame's vehicle count). backend
    "numpy" (the reference) or "numba": one compiled loop with the same arithmetic, bit for bit
    (tests/test_predictor_context.py), about a tenth of the cost on one live frame.
    """
    names = check_names(names)
    x = np.asarray(x, dtype=np.float64)
    lane = np.asarray(lane, dtype=np.int64)
    vx = np.asarray(vx, dtype=np.float64)
    rows = np.arange(len(x)) if rows is None else np.asarray(rows, dtype=np.int64)
    if backend == "numba":
        if lane.shape != x.shape or vx.shape != x.shape or x.ndim != 1 or rows.ndim != 1:
            raise PredictorError(
                f"frame_context: x {x.shape}, lane {lane.shape}, vx {vx.shape}, rows {rows.shape}: "
                f"expected (n,) each"
            )
        out = np.zeros((len(rows), len(names)))
        if not _compiled_context()(x, lane, vx, rows, _columns(names), out):
            raise PredictorError(f"frame_context: rows out of range for {len(x)} vehicles")
        return out
    if backend != "numpy":
        raise PredictorError(f"frame_context: backend = {backend!r}, expected 'numpy' or 'numba'")
    gap = x[None, :] - x[rows, None]  # (r, n) how far ahead each other vehicle is
    dv = vx[None, :] - vx[rows, None]
    dlane = lane[None, :] - lane[rows, None]
    out = np.zeros((len(rows), len(names)))
    if not len(rows):
        return out
    cols = {name: i for i, name in enumerate(names)}
    if any(n in cols for n in ("lead_dv", "lead_inv_gap", "lead_closing")):
        masked = np.where((gap > 0.0) & (dlane == 0) & (gap <= LEADER_RANGE), gap, np.inf)
        r = np.arange(len(rows))
        j = np.argmin(masked, axis=1)  # the nearest own-lane vehicle ahead
        g = masked[r, j]
        has = np.isfinite(g)
        lead_dv = np.where(has, dv[r, j], 0.0)
        inv_gap = np.where(has, 1.0 / np.maximum(np.where(has, g, 1.0), MIN_GAP), 0.0)
        values = {"lead_dv": lead_dv, "lead_inv_gap": inv_gap, "lead_closing": lead_dv * inv_gap}
        for name, value in values.items():
            if name in cols:
                out[:, cols[name]] = value
    wanted = [n for n in ("ahead_dv", "left_dv", "right_dv") if n in cols]
    if wanted:
        near = (gap > 0.0) & (gap <= AHEAD_RANGE)
        masks = {
            "ahead_dv": near & (np.abs(dlane) <= 1),
            "left_dv": near & (dlane == -1),
            "right_dv": near & (dlane == 1),
        }
        for name in wanted:
            mask = masks[name]
            count = mask.sum(axis=1)
            total = (dv * mask).sum(axis=1)
            out[:, cols[name]] = np.where(count > 0, total / np.maximum(count, 1), 0.0)
    return out


@functools.cache
def _compiled_context() -> Callable:
    """`_context_kernel` compiled by numba (cached on disk in the user cache directory)."""
    numba_cache_dir()
    import numba

    return numba.njit(nogil=True, cache=True)(_context_kernel)


@functools.lru_cache(maxsize=64)
def _columns(names: tuple[str, ...]) -> np.ndarray:
    """Output column of each CONTEXT_NAMES entry in `names` (-1: not wanted), for the kernel."""
    cols = np.array([names.index(n) if n in names else -1 for n in CONTEXT_NAMES], dtype=np.int64)
    cols.setflags(write=False)
    return cols


_PW_BLOCK = 128  # NumPy's pairwise-summation block (PW_BLOCKSIZE in its loops_utils.h)


def _context_kernel(x, lane, vx, rows, cols, out):  # noqa: ANN001, ANN202
    """The arithmetic of `frame_context` as loops; cols: output column of each CONTEXT_NAMES entry
    (-1: not wanted). False if a row is out of range (negative rows count from the end, as NumPy's
    indices do).

    Each row looks only at the vehicles near it: the frame is sorted once by (lane, x, index) and
    each row binary-searches its own and adjacent lanes (O((n + rows) log n), not rows x n). The
    means still equal the reference bit for bit: NumPy sums a row's dv * mask over all n vehicles
    pairwise (blocks of 8 accumulators, halves above 128); the masked-out terms are zeros, and
    adding a zero changes no sum, so the same tree over the vehicles in range alone gives the same
    double (a zero total is +0.0 either way, after adding the reduction's identity 0.0)."""
    n = x.shape[0]
    for r in range(rows.shape[0]):
        if rows[r] < -n or rows[r] >= n:
            return False
    c_lead_dv, c_inv_gap, c_closing = cols[0], cols[1], cols[2]
    want_lead = c_lead_dv >= 0 or c_inv_gap >= 0 or c_closing >= 0
    # Sorted by lane, then x, then index (both sorts stable): lane segments of increasing x.
    by_x = np.argsort(x, kind="mergesort")
    perm = by_x[np.argsort(lane[by_x], kind="mergesort")]
    xs = x[perm]
    seg_lane, seg_lo, seg_hi = np.empty(n, np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    n_seg = 0
    for k in range(n):
        if n_seg == 0 or lane[perm[k]] != seg_lane[n_seg - 1]:
            seg_lane[n_seg], seg_lo[n_seg] = lane[perm[k]], k
            n_seg += 1
        seg_hi[n_seg - 1] = k + 1
    # The vehicles in range of one row (original indices, sorted) and their dv.
    js = np.empty(n, np.int64)
    vs = np.empty(n)
    # Per adjacent lane (l0 - 1, l0, l0 + 1): the first vehicle ahead of the row, and the lane's end.
    ahead_k = np.empty(3, np.int64)
    ahead_hi = np.empty(3, np.int64)
    # The pairwise tree, walked in post-order: tasks (start, length, first item, end item,
    # combine?) and a stack of partial sums (64 levels: any length that fits in memory).
    t_start = np.empty(64, np.int64)
    t_len = np.empty(64, np.int64)
    t_ia = np.empty(64, np.int64)
    t_ib = np.empty(64, np.int64)
    t_comb = np.zeros(64, np.bool_)
    vals = np.empty(64)
    acc = np.empty(8)
    for r in range(rows.shape[0]):
        me = rows[r] if rows[r] >= 0 else rows[r] + n
        x0, v0, l0 = x[me], vx[me], lane[me]
        for d in range(3):
            lo = end = 0
            for g in range(n_seg):
                if seg_lane[g] == l0 - 1 + d:
                    lo, end = seg_lo[g], seg_hi[g]
            hi = end
            while lo < hi:  # the first x above x0
                mid = (lo + hi) // 2
                if xs[mid] <= x0:
                    lo = mid + 1
                else:
                    hi = mid
            ahead_k[d], ahead_hi[d] = lo, end
        if want_lead:
            best, best_j = math.inf, 0
            k = ahead_k[1]
            if k < ahead_hi[1]:
                gap = x[perm[k]] - x0
                if gap > 0.0 and gap <= LEADER_RANGE:
                    best, best_j = gap, perm[k]  # the nearest; equal x: the lowest index first
            if best < math.inf:
                lead_dv = vx[best_j] - v0
                inv_gap = 1.0 / max(best, MIN_GAP)
            else:
                lead_dv, inv_gap = 0.0, 0.0
            if c_lead_dv >= 0:
                out[r, c_lead_dv] = lead_dv
            if c_inv_gap >= 0:
                out[r, c_inv_gap] = inv_gap
            if c_closing >= 0:
                out[r, c_closing] = lead_dv * inv_gap
        for which in range(3):
            c = cols[3 + which]
            if c < 0:
                continue
            first = 0 if which != 2 else 2
            last = 2 if which != 1 else 0
            count = 0
            for d in range(first, last + 1):
                k, hi = ahead_k[d], ahead_hi[d]
                while k < hi:
                    gap = x[perm[k]] - x0
                    if gap > AHEAD_RANGE:
                        break
                    if gap > 0.0:
                        js[count] = perm[k]
                        count += 1
                    k += 1
            if count == 0:
                out[r, c] = 0.0
                continue
            # Index order, as NumPy meets them (insertion sort: a handful of vehicles).
            for a in range(1, count):
                j, b = js[a], a - 1
                while b >= 0 and js[b] > j:
                    js[b + 1] = js[b]
                    b -= 1
                js[b + 1] = j
            for a in range(count):
                vs[a] = (vx[js[a]] - v0) * 1.0
            nt, nv = 1, 0
            t_start[0], t_len[0], t_ia[0], t_ib[0], t_comb[0] = 0, n, 0, count, False
            while nt:
                nt -= 1
                s, m_len, ia, ib, comb = t_start[nt], t_len[nt], t_ia[nt], t_ib[nt], t_comb[nt]
                if comb:
                    nv -= 1
                    vals[nv - 1] = vals[nv - 1] + vals[nv]
                elif ia == ib:
                    vals[nv] = 0.0  # only zeros in this part
                    nv += 1
                elif m_len < 8:
                    res = 0.0
                    for a in range(ia, ib):
                        res += vs[a]
                    vals[nv] = res
                    nv += 1
                elif m_len <= _PW_BLOCK:
                    # Eight accumulators over the first m_len - m_len % 8 terms, then the tail.
                    stop = s + m_len - (m_len % 8)
                    for q in range(8):
                        acc[q] = 0.0
                    a = ia
                    while a < ib and js[a] < stop:
                        acc[(js[a] - s) % 8] += vs[a]
                        a += 1
                    res = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
                    while a < ib:
                        res += vs[a]
                        a += 1
                    vals[nv] = res
                    nv += 1
                else:
                    half = m_len // 2
                    half -= half % 8
                    split = ia
                    while split < ib and js[split] < s + half:
                        split += 1
                    # Combine once both halves are summed; the first half is pushed last, so it
                    # is summed first and sits below the second on the value stack.
                    t_start[nt], t_len[nt], t_comb[nt] = s, m_len, True
                    t_start[nt + 1], t_len[nt + 1], t_comb[nt + 1] = s + half, m_len - half, False
                    t_ia[nt + 1], t_ib[nt + 1] = split, ib
                    t_start[nt + 2], t_len[nt + 2], t_comb[nt + 2] = s, half, False
                    t_ia[nt + 2], t_ib[nt + 2] = ia, split
                    nt += 3
            # The reduction starts from add's identity 0.0 (which turns a sum of -0.0 into 0.0).
            out[r, c] = (0.0 + vals[0]) / count
    return True


def frames_context(
    frame: np.ndarray,
    x: np.ndarray,
    lane: np.ndarray,
    vx: np.ndarray,
    names: Sequence[str] = CONTEXT_NAMES,
    group: np.ndarray | None = None,
) -> np.ndarray:
    """Context (N, C) of every row of many frames at once (rows of one frame see each other).

    frame (N,) frame ids; rows with equal frame (and equal `group`, e.g. an NGSIM location or a
    dataset episode) are one frame.
    """
    frame = np.asarray(frame, dtype=np.int64)
    keys = frame if group is None else np.stack([np.asarray(group, dtype=np.int64), frame], axis=1)
    _, inverse = np.unique(keys, axis=0 if keys.ndim == 2 else None, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    bounds = np.flatnonzero(np.diff(inverse[order])) + 1
    out = np.zeros((len(frame), len(check_names(names))))
    for idx in np.split(order, bounds):
        if idx.size:
            out[idx] = frame_context(x[idx], lane[idx], vx[idx], None, names)
    return out


def track_speeds(x: np.ndarray, dt: float, new_track: np.ndarray) -> np.ndarray:
    """Speeds along x [m/s] from positions of rows sorted by track then time (backward differences).

    new_track (N,) bool marks each track's first row; it takes the forward difference (or 0 for a
    one-row track), so the speed at sample t is (x_t - x_{t-1}) / dt as the network's own input.
    """
    x = np.asarray(x, dtype=np.float64)
    v = np.zeros_like(x)
    if x.size < 2:
        return v
    back = np.diff(x) / dt
    v[1:] = back
    first = np.flatnonzero(new_track)
    nxt = first + 1
    ok = (nxt < x.size) & ~np.isin(nxt, first)
    v[first[ok]] = back[first[ok]]
    v[first[~ok]] = 0.0
    return v
