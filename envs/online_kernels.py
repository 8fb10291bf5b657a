"""The compiled passes of the online predictor's step (`OnlinePredictor._advance_compiled`): gathering
each observation's inputs and readiness, then laying the look-aheads onto the observation grid."""

from __future__ import annotations

import functools
from collections.abc import Callable

from roguesim.predictor.kernel_cache import numba_cache_dir


@functools.cache
def compiled_online() -> tuple[Callable, Callable]:
    """`_prepare_kernel` and `_look_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    jit = numba.njit(nogil=True, cache=True)
    return jit(_prepare_kernel), jit(_look_kernel)


def _prepare_kernel(
    pos_hist,
    rows,
    age,
    positions,
    context,
    k,
    s,
    n_history,
    u,
    flat,
    first,
    ready,
    r_idx,
    r_flat,
    r_last,
    r_pos,
):
    """The position history, the fed vehicles' inputs and the ready vehicles' rows (`_advance`'s
    first lines and `_feed`'s gathers): the fed (age >= k) in road order get u (difference over k
    observations, / s, then the context), their state row slot * k + phase and whether it is
    their phase's first difference; the ready get their index, state row, last difference and
    position. Returns the counts of fed, ready and first differences."""
    hist = k + 1
    n_fed, n_ready, n_first = 0, 0, 0
    C = context.shape[1]
    for r in range(rows.shape[0]):
        row, a = rows[r], age[r]
        px, py = positions[r, 0], positions[r, 1]
        pos_hist[row, a % hist, 0] = px
        pos_hist[row, a % hist, 1] = py
        is_ready = a >= n_history - 1  # n_history positions seen, this one included
        ready[r] = is_ready
        if a < k:
            continue  # n_history > k: a vehicle not fed yet is not ready either
        prev = (a - k) % hist
        dx, dy = px - pos_hist[row, prev, 0], py - pos_hist[row, prev, 1]
        if s > 1:
            u[n_fed, 0], u[n_fed, 1] = dx / s, dy / s
        else:
            u[n_fed, 0], u[n_fed, 1] = dx, dy
        for c in range(C):
            u[n_fed, 2 + c] = context[r, c]
        flat[n_fed] = row * k + a % k
        first[n_fed] = a < 2 * k
        n_first += a < 2 * k
        n_fed += 1
        if is_ready:
            r_idx[n_ready] = r
            r_flat[n_ready] = row * k + a % k
            r_last[n_ready, 0], r_last[n_ready, 1] = dx / s, dy / s
            r_pos[n_ready, 0], r_pos[n_ready, 1] = px, py
            n_ready += 1
    return n_fed, n_ready, n_first


def _look_kernel(
    grid,
    r_idx,
    positions,
    g_lo,
    g_hi,
    g_keep,
    g_frac,
    interp,
    out,
    score,
    rows,
    age,
    pos_hist,
    step,
    h_steps,
    pending,
    issued,
    sse,
    count,
):
    """`_advance`'s last part: the look-ahead on the observation grid (`_to_observation_grid`; not
    ready: the current position), then `_score` (sums over vehicles in road order, as NumPy's
    reduction adds them) and `_issue`."""
    n, N = out.shape[0], out.shape[1]
    for r in range(n):
        for t in range(N):
            out[r, t, 0], out[r, t, 1] = positions[r, 0], positions[r, 1]
    for q in range(r_idx.shape[0]):
        r = r_idx[q]
        for t in range(N):
            a, b = g_lo[t], g_hi[t]
            for c in range(2):
                if interp:
                    out[r, t, c] = grid[q, a, c] * g_keep[t] + grid[q, b, c] * g_frac[t]
                else:
                    out[r, t, c] = grid[q, a, c]
    if not score:
        return
    R, J = pending.shape[1], h_steps.shape[0]
    for j in range(J):
        issued_at = step - h_steps[j]
        slot = issued_at % R
        acc0, acc1, valid = 0.0, 0.0, 0
        for r in range(n):
            row = rows[r]
            if issued[row, slot] != issued_at:
                continue
            valid += 1
            ex = pending[row, slot, j, 0, 0] - positions[r, 0]
            ey = pending[row, slot, j, 0, 1] - positions[r, 1]
            acc0 += ex * ex + ey * ey
            ex = pending[row, slot, j, 1, 0] - positions[r, 0]
            ey = pending[row, slot, j, 1, 1] - positions[r, 1]
            acc1 += ex * ex + ey * ey
        sse[j, 0] += acc0
        sse[j, 1] += acc1
        count[j] += valid
    slot = step % R
    hist = pos_hist.shape[1]
    for q in range(r_idx.shape[0]):
        r = r_idx[q]
        row = rows[r]
        prev = (age[r] - 1) % hist
        px, py = positions[r, 0], positions[r, 1]
        vx, vy = px - pos_hist[row, prev, 0], py - pos_hist[row, prev, 1]  # last difference, per step
        for j in range(J):
            h = h_steps[j]
            pending[row, slot, j, 0, 0], pending[row, slot, j, 0, 1] = out[r, h - 1, 0], out[r, h - 1, 1]
            pending[row, slot, j, 1, 0], pending[row, slot, j, 1, 1] = px + h * vx, py + h * vy
        issued[row, slot] = step
