"""Compiled MNN kernels: the paper network's roll-out, the step on rows of a state table, and a
horizon network's look-ahead.

`rollout_positions`: same arithmetic as `mnn.mnn_rollout` (the NumPy reference;
tests/test_predictor_mnn.py checks them equal) on the state row of `mnn.state_slices`, but one
compiled loop: the NumPy version pays ~10 us of call overhead per step, 1 ms for 20 vehicles x
100 steps. `mnn_step_rows` and `horizon_positions` (what the online predictor runs every step) are
equal to their NumPy references bit for bit. Compiled kernels are cached on disk in the user's
cache directory (`roguesim.predictor.kernel_cache`), not beside the package.
"""

from __future__ import annotations

import functools
import math
import weakref
from collections.abc import Callable

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir
from roguesim.predictor.mnn import (
    N_IO,
    PARAM_NAMES,
    MNNParams,
    MNNState,
    horizon_offsets,
    mnn_rollout,
    mnn_step,
    state_slices,
)

BACKENDS = ("numba", "numpy")


def _rollout_kernel(
    W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta, a, scale, state, origin, out, offsets
):  # noqa: E501
    """out (n, steps + 1, 2): origin, then origin + cumulative sum of the fed-back roll-out.

    `offsets` = start columns of (n_i, v_i, n_h, v_h, n_L, v_L) in a state row. Vehicles are the
    innermost loop (state transposed to (D, n)) so the linear parts vectorise.
    """
    n = state.shape[0]
    H = W_i.shape[1]
    steps = out.shape[1] - 1
    S = state.T.copy()  # (D, n): a working copy, the caller's state is never written
    o_ni, o_vi, o_nh, o_vh, o_nl, o_vl = (
        offsets[0],
        offsets[1],
        offsets[2],
        offsets[3],
        offsets[4],
        offsets[5],
    )
    ni, vi = S[o_ni : o_ni + 2], S[o_vi : o_vi + 2]
    nh, vh = S[o_nh : o_nh + H], S[o_vh : o_vh + H]
    nl, vl = S[o_nl : o_nl + 2], S[o_vl : o_vl + 2]
    px = origin[:, 0].copy()
    py = origin[:, 1].copy()
    for r in range(n):
        out[r, 0, 0] = px[r]
        out[r, 0, 1] = py[r]
    for k in range(steps):
        if k > 0:
            # One forward step with the last output as input (the parallel model).
            for c in range(2):
                ai, al = alpha_i[c], alpha_L[c]
                for r in range(n):
                    vi[c, r] = ai * ni[c, r] + (1.0 - ai) * vi[c, r]
                    vl[c, r] = al * nl[c, r] + (1.0 - al) * vl[c, r]
                    ni[c, r] = nl[c, r]
            for j in range(H):
                ah = alpha_h[j]
                w0, w1, f0, f1 = W_i[0, j], W_i[1, j], F_i[0, j], F_i[1, j]
                for r in range(n):
                    vh[j, r] = ah * nh[j, r] + (1.0 - ah) * vh[j, r]
                    z = (w0 * ni[0, r] + w1 * ni[1, r] + f0 * vi[0, r] + f1 * vi[1, r]) / a
                    # tanh(z) = expm1(2z) / (expm1(2z) + 2): within an ulp of math.tanh at half
                    # its cost (the tanh calls are most of the kernel's time); saturated beyond
                    # |z| = 20, where tanh is 1 to double precision.
                    if z > 20.0:
                        nh[j, r] = a
                    elif z < -20.0:
                        nh[j, r] = -a
                    else:
                        e = math.expm1(2.0 * z)
                        nh[j, r] = a * (e / (e + 2.0))
            for c in range(2):
                b = beta[c]
                for r in range(n):
                    nl[c, r] = b * vl[c, r]
                for j in range(H):
                    wh, fh = W_h[j, c], F_h[j, c]
                    for r in range(n):
                        nl[c, r] += wh * nh[j, r] + fh * vh[j, r]
        # Element k of the roll-out is the current output n_L: the next difference.
        s0, s1 = scale[0], scale[1]
        for r in range(n):
            px[r] += nl[0, r] * s0
            py[r] += nl[1, r] * s1
            out[r, k + 1, 0] = px[r]
            out[r, k + 1, 1] = py[r]


@functools.cache
def compiled_rollout() -> Callable:
    """The roll-out kernel compiled by numba (cached on disk in the user cache directory)."""
    numba_cache_dir()
    import numba

    return numba.njit(fastmath=False, nogil=True, cache=True)(_rollout_kernel)


def rollout_positions(
    params: MNNParams, state: MNNState, origin: np.ndarray, steps: int, backend: str = "numba"
) -> np.ndarray:
    """Predicted positions (n, steps + 1, 2) at the weights' rate from `origin` (n, 2); index 0 = origin.

    The paper network only; `state` is not modified. backend "numba" (compiled) or "numpy"
    (`mnn.mnn_rollout`, the reference).
    """
    if params.kind != "paper":
        raise PredictorError("rollout_positions: only the paper network is rolled out")
    if state.data.shape[1] != params.state_size:
        raise PredictorError(f"state has hidden size {state.hidden_size}, network has {params.hidden_size}")
    origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(len(state), N_IO)
    steps = int(steps)
    out = np.empty((len(state), steps + 1, N_IO))
    if backend == "numpy" or len(state) == 0:
        out[:, 0] = origin
        np.cumsum(mnn_rollout(params, state, steps), axis=1, out=out[:, 1:])
        out[:, 1:] += origin[:, None, :]
        return out
    if backend != "numba":
        raise PredictorError(f"rollout_positions: backend {backend!r}, expected one of {BACKENDS}")
    sl = state_slices(*params.sizes)
    offsets = np.array(
        [sl[name].start for name in ("n_i", "v_i", "n_h", "v_h", "n_L", "v_L")], dtype=np.int64
    )
    compiled_rollout()(
        *(getattr(params, name) for name in PARAM_NAMES),
        float(params.a),
        params.norm_scale,
        np.ascontiguousarray(state.data),
        origin,
        out,
        offsets,
    )
    return out


# ---- the forward step on rows of a state table, and a horizon network's look-ahead ----------------
#
# The step is split where NumPy must keep the arithmetic: the four matrix products (BLAS, whose
# summation order a loop would not reproduce) and the tanh (NumPy's SIMD tanh differs from libm's
# in the last bit) stay NumPy calls on arrays of the same shapes as `mnn.forward` makes; every
# elementwise part around them is one compiled loop, in the same order of operations. So the
# result equals `mnn_step` bit for bit (tests/test_predictor_mnn.py), at a third of its calls.


class _Plan:
    """What the row kernels need of one network, computed once (attribute look-ups on MNNParams
    cost about a microsecond each, as much as a kernel call)."""

    def __init__(self, params: MNNParams) -> None:
        self.sizes = params.sizes
        self.state_size = params.state_size
        sl = params.slices
        self.offsets = np.array(
            [sl[name].start for name in ("n_i", "v_i", "n_h", "v_h", "n_L", "v_L")], dtype=np.int64
        )
        self.weights = [getattr(params, name) for name in PARAM_NAMES]
        self.a = float(params.a)
        self.norm_scale, self.out_scale = params.norm_scale, params.out_scale
        self.horizon = params.horizon
        self.steps: dict[int, tuple[np.ndarray, ...]] = {}  # horizon_offsets' plan by step count


_PLANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _plan(params: MNNParams) -> _Plan:
    """The cached `_Plan` of `params` (kept while the params object lives)."""
    plan = _PLANS.get(params)
    if plan is None:
        plan = _PLANS[params] = _Plan(params)
    return plan


def _memory_kernel(table, flat, u, norm_scale, alpha_i, alpha_h, alpha_L, offsets, x, nvi, nvh, nvl):  # noqa: ANN001, ANN202
    """Normalised inputs x and the new memories (eq. 1 of each layer) of the rows table[flat];
    False (nothing written) if an index is outside the table."""
    for r in range(flat.shape[0]):
        if flat[r] < 0 or flat[r] >= table.shape[0]:
            return False
    n_in, H, n_out = x.shape[1], nvh.shape[1], nvl.shape[1]
    o_ni, o_vi, o_nh, o_vh, o_nl, o_vl = (
        offsets[0],
        offsets[1],
        offsets[2],
        offsets[3],
        offsets[4],
        offsets[5],
    )
    for r in range(flat.shape[0]):
        row = flat[r]
        for c in range(n_in):
            x[r, c] = u[r, c] / norm_scale[c]
            a = alpha_i[c]
            nvi[r, c] = a * table[row, o_ni + c] + (1.0 - a) * table[row, o_vi + c]
        for j in range(H):
            a = alpha_h[j]
            nvh[r, j] = a * table[row, o_nh + j] + (1.0 - a) * table[row, o_vh + j]
        for c in range(n_out):
            a = alpha_L[c]
            nvl[r, c] = a * table[row, o_nl + c] + (1.0 - a) * table[row, o_vl + c]
    return True


def _store_kernel(table, flat, x, nvi, nh, nvh, p_h, p_v, beta, nvl, offsets):  # noqa: ANN001, ANN202
    """Write the new state rows: n_L = (n_h W_h + v_h F_h) + beta v_L from the two products given."""
    n_in, H, n_out = x.shape[1], nh.shape[1], nvl.shape[1]
    o_ni, o_vi, o_nh, o_vh, o_nl, o_vl = (
        offsets[0],
        offsets[1],
        offsets[2],
        offsets[3],
        offsets[4],
        offsets[5],
    )
    for r in range(flat.shape[0]):
        row = flat[r]
        for c in range(n_in):
            table[row, o_ni + c] = x[r, c]
            table[row, o_vi + c] = nvi[r, c]
        for j in range(H):
            table[row, o_nh + j] = nh[r, j]
            table[row, o_vh + j] = nvh[r, j]
        for c in range(n_out):
            table[row, o_nl + c] = (p_h[r, c] + p_v[r, c]) + beta[c] * nvl[r, c]
            table[row, o_vl + c] = nvl[r, c]


@functools.cache
def _compiled_step() -> tuple[Callable, Callable]:
    """The two elementwise halves of the forward step, compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    jit = numba.njit(fastmath=False, nogil=True, cache=True)
    return jit(_memory_kernel), jit(_store_kernel)


def mnn_step_rows(
    params: MNNParams, table: np.ndarray, flat: np.ndarray, u: np.ndarray, backend: str = "numba"
) -> None:
    """`mnn_step` on the states held in rows `flat` of a state table (N, state_size), in place.

    u (n, I) inputs in their units, one row per index of `flat` (distinct indices). backend
    "numpy": gather, `mnn_step`, scatter (the reference); "numba": the same arithmetic with the
    elementwise parts compiled, equal bit for bit.
    """
    plan = _plan(params)
    n = flat.shape[0]
    n_in, H, n_out = plan.sizes
    if table.ndim != 2 or table.shape[1] != plan.state_size or table.dtype != np.float64:
        raise PredictorError(
            f"mnn_step_rows: table shape {table.shape}, expected (N, {plan.state_size}) floats"
        )
    if u.shape != (n, n_in) or flat.ndim != 1:
        raise PredictorError(f"mnn_step_rows: u has shape {u.shape}, expected ({n}, {n_in})")
    if backend == "numpy":
        state = MNNState(table[flat], plan.sizes)
        mnn_step(params, state, u)
        table[flat] = state.data
        return
    if backend != "numba":
        raise PredictorError(f"mnn_step_rows: backend {backend!r}, expected one of {BACKENDS}")
    if n == 0:
        return
    memory, store = _compiled_step()
    W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta = plan.weights
    x, nvi = np.empty((n, n_in)), np.empty((n, n_in))
    nvh, nvl = np.empty((n, H)), np.empty((n, n_out))
    flat = flat.astype(np.int64, copy=False)
    u = u.astype(np.float64, copy=False)
    if not memory(table, flat, u, plan.norm_scale, alpha_i, alpha_h, alpha_L, plan.offsets, x, nvi, nvh, nvl):
        raise PredictorError(f"mnn_step_rows: rows out of range for a table of {table.shape[0]}")
    # mnn.forward's NumPy calls, on arrays of its shapes: (x W_i + v_i F_i) / a, tanh, a * tanh.
    z = x @ W_i
    z += nvi @ F_i
    z /= plan.a
    np.tanh(z, out=z)
    nh = plan.a * z
    store(table, flat, x, nvi, nh, nvh, nh @ W_h, nvh @ F_h, beta, nvl, plan.offsets)


def _horizon_plan(horizon: tuple[int, ...], steps: int) -> tuple[np.ndarray, ...]:
    """`mnn.horizon_offsets`' interpolation indices and weights for `steps` steps, as it computes them."""
    grid = np.array((0, *horizon), dtype=np.float64)
    k = np.arange(1, int(steps) + 1, dtype=np.float64)
    if k[-1] > grid[-1] + 1e-9:
        raise PredictorError(f"horizon network predicts {grid[-1]:g} steps ahead, {steps} asked")
    hi = np.searchsorted(grid, k)
    lo = hi - 1
    frac = (k - grid[lo]) / (grid[hi] - grid[lo])
    return lo.astype(np.int64), hi.astype(np.int64), 1.0 - frac, frac, k


def _horizon_kernel(table, flat, o_nl, out_scale, u_last, origin, lo, hi, keep, frac, k, out):  # noqa: ANN001, ANN202
    """out (n, steps + 1, 2): origin, then origin + (interpolated excess + k * u_last), from the
    outputs n_L of rows table[flat] in metres (n_L * out_scale), in mnn.horizon_offsets' order of
    operations; False (nothing written) if an index is outside the table."""
    for r in range(flat.shape[0]):
        if flat[r] < 0 or flat[r] >= table.shape[0]:
            return False
    steps = out.shape[1] - 1
    blocks = out_scale.shape[0] // 2
    excess = np.zeros((blocks + 1, 2))  # block 0: the zero displacement now; q >= 1: output q - 1
    for r in range(flat.shape[0]):
        row = flat[r]
        for q in range(blocks):
            for c in range(2):
                excess[q + 1, c] = table[row, o_nl + 2 * q + c] * out_scale[2 * q + c]
        p0, p1 = origin[r, 0], origin[r, 1]
        u0, u1 = u_last[r, 0], u_last[r, 1]
        out[r, 0, 0], out[r, 0, 1] = p0, p1
        for t in range(steps):
            a, b, w_lo, w_hi, kt = lo[t], hi[t], keep[t], frac[t], k[t]
            out[r, t + 1, 0] = p0 + ((excess[a, 0] * w_lo + excess[b, 0] * w_hi) + kt * u0)
            out[r, t + 1, 1] = p1 + ((excess[a, 1] * w_lo + excess[b, 1] * w_hi) + kt * u1)
    return True


@functools.cache
def _compiled_horizon() -> Callable:
    """`_horizon_kernel` compiled by numba (cached on disk)."""
    numba_cache_dir()
    import numba

    return numba.njit(fastmath=False, nogil=True, cache=True)(_horizon_kernel)


def horizon_positions(
    params: MNNParams,
    table: np.ndarray,
    flat: np.ndarray,
    u_last: np.ndarray,
    origin: np.ndarray,
    steps: int,
    backend: str = "numba",
) -> np.ndarray:
    """A horizon network's look-ahead (n, steps + 1, 2) from the last outputs of states table[flat].

    Index 0 is `origin` (n, 2); then origin + `mnn.horizon_offsets` of the outputs (in metres) and
    the last differences u_last (n, 2). backend "numpy" (the reference) or "numba" (equal bit for bit).
    """
    plan = _plan(params)
    if not plan.horizon:
        raise PredictorError("horizon_positions: only a horizon network reads its horizon at once")
    n, steps = flat.shape[0], int(steps)
    if table.ndim != 2 or table.shape[1] != plan.state_size or table.dtype != np.float64:
        raise PredictorError(
            f"horizon_positions: table shape {table.shape}, expected (N, {plan.state_size}) floats"
        )
    if u_last.shape != (n, N_IO) or origin.shape != (n, N_IO):
        raise PredictorError(
            f"horizon_positions: u_last {u_last.shape} and origin {origin.shape}, expected ({n}, 2) each"
        )
    out = np.empty((n, steps + 1, N_IO))
    if backend == "numpy" and n:
        y = params.denormalise(table[flat][:, params.slices["n_L"]])
        out[:, 0] = origin
        out[:, 1:] = origin[:, None, :] + horizon_offsets(params, u_last, y, steps)
        return out
    if backend not in BACKENDS:
        raise PredictorError(f"horizon_positions: backend {backend!r}, expected one of {BACKENDS}")
    weights = plan.steps.get(steps)
    if weights is None:
        weights = plan.steps[steps] = _horizon_plan(plan.horizon, steps)
    ok = _compiled_horizon()(
        table,
        flat.astype(np.int64, copy=False),
        plan.offsets[4],
        plan.out_scale,
        u_last.astype(np.float64, copy=False),
        origin.astype(np.float64, copy=False),
        *weights,
        out,
    )
    if not ok:
        raise PredictorError(f"horizon_positions: rows out of range for a table of {table.shape[0]}")
    return out
