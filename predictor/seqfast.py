"""The sequence MNN's forward-only inference pass, compiled: what the live look-ahead runs every step.

`SeqInference(model, steps).predict_into(...)` gives what `SeqMNN.predict` gives (the NumPy
reference, the training model's own `seqmnn.forward`; tests/test_predictor_seqfast.py checks
them equal to 1e-9) for a batch of windows, in four compiled passes and two BLAS products on
buffers allocated once:

1. normalise the sequences and run the input memory neurons: x and v_i rows (n T, F);
2. x W_i (online: computed once per frame when the frame is pushed, `project`, and gathered from
   the feature ring's cache) and one product v_i F_i;
3. tanh and the hidden memory neurons, keeping h(T) and v_h(T) (no backward cache);
4. one product with [W_h; F_h], plus b_o;
5. spreads, mode probabilities, interpolation from the knots onto every step and constant velocity,
   written straight into the caller's output rows (stand-ins for rows not ready).

tanh is computed from a polynomial exp (absolute error about 2e-16, against NumPy's tanh): the
library tanh costs 20-30 ns a value here and the pass needs n x T x H of them (38,400 for 20
vehicles). Kernels are cached on disk (`predictor.kernel_cache`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir
from roguesim.predictor.seqmnn import LOG_SIGMA_RANGE, SeqMNN

_LN2_HI = 6.93147180369123816490e-01  # ln 2 split in two (fdlibm's), so n ln2 subtracts exactly
_LN2_LO = 1.90821492927058770002e-10
_LOG2E = 1.4426950408889634
_TANH_ONE = 20.0  # |x| beyond which tanh(x) rounds to +-1 in float64
_EXP_MAGIC = 1023.0 + 2.0**52  # k + this holds k + 1023 as the integer of its mantissa
_SIGMA_FLOOR = 1e-6  # SeqMNN.predict's floor on the interpolated spread


def _memory_inputs(src, at, slot, x_mean, x_scale, a_i, xs, vs):
    """xs (n T, F) the normalised x(t), vs (n T, F) the input memory v_i(t), of every window.

    Window b's sample t is src[at[t], slot[b]] (a feature ring: frames x vehicles x F; or a batch
    of sequences seen as T x n x F).
    """
    T, n, F = at.shape[0], slot.shape[0], src.shape[2]
    for b in range(n):
        base = b * T
        row = src[at[0], slot[b]]
        for f in range(F):
            x = (row[f] - x_mean[f]) / x_scale[f]
            xs[base, f] = x
            vs[base, f] = x  # settled on the first sample
        for t in range(1, T):
            r = base + t
            row = src[at[t], slot[b]]
            for f in range(F):
                xs[r, f] = (row[f] - x_mean[f]) / x_scale[f]
                vs[r, f] = a_i[f] * xs[r - 1, f] + (1.0 - a_i[f]) * vs[r - 1, f]


def _gather_rows(extra, at, slot, out):
    """out (n T, H): extra[at[t], slot[b]] in window order (the projections x W_i cached per frame)."""
    T, n, H = at.shape[0], slot.shape[0], extra.shape[2]
    for b in range(n):
        for t in range(T):
            row = extra[at[t], slot[b]]
            for j in range(H):
                out[b * T + t, j] = row[j]


def _hidden(m, xw, b_h, a_h, T, hv, pbuf, kbuf):
    """hv (n, 2H): h(T) and the hidden memory v_h(T) from the pre-activations m + xw + b_h, with
    m = v_i F_i and xw = x W_i, each (n T, H) (m becomes h).

    tanh(x) = sign(x) (1 - e) / (1 + e), e = exp(-2|x|) = 2^k p(q), in three flat loops without
    calls or float-to-integer conversions, so that each vectorises (the library tanh does not).
    """
    n = hv.shape[0]
    H = b_h.shape[0]
    x = m.reshape(-1)
    w = xw.reshape(-1)
    p = pbuf.reshape(-1)
    kf = kbuf.reshape(-1)
    ki = kbuf.reshape(-1).view(np.int64)
    size = n * T * H
    for r in range(n * T):
        for j in range(H):
            x[r * H + j] = w[r * H + j] + x[r * H + j] + b_h[j]
    for i in range(size):
        z = -2.0 * min(abs(x[i]), _TANH_ONE)
        k = np.floor(z * _LOG2E + 0.5)
        q = (z - k * _LN2_HI) - k * _LN2_LO
        # exp(q) to degree 12 in Estrin's scheme (half the dependent steps of Horner's)
        q2 = q * q
        q4 = q2 * q2
        b0 = (1.0 + q) + q2 * (1.0 / 2.0 + q * (1.0 / 6.0))
        b1 = (1.0 / 24.0 + q * (1.0 / 120.0)) + q2 * (1.0 / 720.0 + q * (1.0 / 5040.0))
        b2 = (1.0 / 40320.0 + q * (1.0 / 362880.0)) + q2 * (1.0 / 3628800.0 + q * (1.0 / 39916800.0))
        p[i] = b0 + q4 * b1 + q4 * q4 * (b2 + q4 * (1.0 / 479001600.0))
        kf[i] = k + _EXP_MAGIC  # the integer k + 1023 in the low bits of the mantissa
    for i in range(size):
        ki[i] = ki[i] << 52  # now the float64 2^k
    for i in range(size):
        e = p[i] * kf[i]
        th = (1.0 - e) / (1.0 + e)
        x[i] = th if x[i] >= 0.0 else -th
    for b in range(n):
        base = b * T * H
        for j in range(H):
            hv[b, H + j] = x[base + j]  # v_h(1) = h(1): settled on the first sample
        for t in range(1, T):
            prev = base + (t - 1) * H
            for j in range(H):
                hv[b, H + j] = a_h[j] * x[prev + j] + (1.0 - a_h[j]) * hv[b, H + j]
        for j in range(H):
            hv[b, j] = x[base + (T - 1) * H + j]


def _outputs(  # noqa: C901  (numba kernel, held equal to SeqMNN.predict)
    z, src, K, J, y_scale, sigma_scale, lo, hi, frac, last, u_last, lo_s, hi_s, positions, modes, probs, sigma
):
    """Output rows: row i from window src[i] (z row), or the stand-in (current position) when src[i] < 0."""
    n, steps = positions.shape[0], positions.shape[1]
    mu = np.empty((K, J + 1, 2))
    sg = np.empty((K, J + 1, 2))
    w = np.empty(K)
    for i in range(n):
        b = src[i]
        if b < 0:
            for k in range(K):
                probs[i, k] = 1.0 if k == 0 else 0.0
                for s in range(steps):
                    for d in range(2):
                        modes[i, k, s, d] = last[i, d]
                        sigma[i, k, s, d] = 0.0
            for s in range(steps):
                for d in range(2):
                    positions[i, s, d] = last[i, d]
            continue
        top = -np.inf
        for k in range(K):
            top = max(top, z[b, K * J * 4 + k])
        total = 0.0
        for k in range(K):
            w[k] = np.exp(z[b, K * J * 4 + k] - top)
            total += w[k]
        for k in range(K):
            w[k] /= total
            probs[i, k] = w[k]
            for d in range(2):
                mu[k, 0, d] = 0.0
                sg[k, 0, d] = 0.0
            for j in range(J):
                c = k * J * 4 + j * 4
                for d in range(2):
                    mu[k, j + 1, d] = z[b, c + d] * y_scale[j, d]
                    s = min(max(z[b, c + 2 + d], lo_s), hi_s)
                    sg[k, j + 1, d] = np.exp(s) * y_scale[j, d] * sigma_scale[j, d]
        for s in range(steps):
            for d in range(2):
                positions[i, s, d] = 0.0
        for k in range(K):
            for s in range(steps):
                a, c, f = lo[s], hi[s], frac[s]
                for d in range(2):
                    p = (last[i, d] + (s + 1.0) * u_last[i, d]) + (mu[k, a, d] * (1.0 - f) + mu[k, c, d] * f)
                    modes[i, k, s, d] = p
                    positions[i, s, d] += w[k] * p
                    sigma[i, k, s, d] = max(sg[k, a, d] * (1.0 - f) + sg[k, c, d] * f, _SIGMA_FLOOR)


@functools.cache
def _compiled() -> tuple[Callable, Callable, Callable, Callable]:
    """The passes compiled by numba (cached on disk in the user cache directory)."""
    numba_cache_dir()
    import numba

    jit = numba.njit(fastmath=False, nogil=True, cache=True)
    return jit(_memory_inputs), jit(_gather_rows), jit(_hidden), jit(_outputs)


def knot_plan(knots: tuple[int, ...], steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per step 1..steps: the knot indices below and above (0 = the origin) and the fraction between."""
    grid = np.array((0, *knots), dtype=np.float64)
    k = np.arange(1, int(steps) + 1, dtype=np.float64)
    if steps < 1 or k[-1] > grid[-1] + 1e-9:
        raise PredictorError(f"sequence MNN predicts {grid[-1]:g} steps ahead, {steps} asked")
    hi = np.searchsorted(grid, k)
    lo = hi - 1
    return lo.astype(np.int64), hi.astype(np.int64), (k - grid[lo]) / (grid[hi] - grid[lo])


class SeqInference:
    """A SeqMNN's forward-only pass onto `steps` steps, buffers kept between calls (grown on demand)."""

    def __init__(self, model: SeqMNN, steps: int) -> None:
        p = model.params
        self.model = model
        self.steps = int(steps)
        self.T = model.features.seq_steps
        self._w_i = np.ascontiguousarray(p["W_i"], np.float64)
        self._f_i = np.ascontiguousarray(p["F_i"], np.float64)
        self._wh = np.ascontiguousarray(np.vstack([p["W_h"], p["F_h"]]), np.float64)
        self._b_h = np.ascontiguousarray(p["b_h"], np.float64)
        self._b_o = np.ascontiguousarray(p["b_o"], np.float64)
        self._a_i = 1.0 / (1.0 + np.exp(-np.asarray(p["theta_i"], np.float64)))
        self._a_h = 1.0 / (1.0 + np.exp(-np.asarray(p["theta_h"], np.float64)))
        self._x_mean = np.ascontiguousarray(model.x_mean, np.float64)
        self._x_scale = np.ascontiguousarray(model.x_scale, np.float64)
        self._y_scale = np.ascontiguousarray(model.y_scale, np.float64)
        self._sigma_scale = np.ascontiguousarray(model.sigma_scale, np.float64)
        self._lo, self._hi, self._frac = knot_plan(model.knots, self.steps)
        self._rows = 0
        self._grow(8)

    def _grow(self, n: int) -> None:
        """Buffers for n windows."""
        F, H, n_out = self._w_i.shape[0], self._w_i.shape[1], self._wh.shape[1]
        self._xs = np.empty((n * self.T, F))
        self._vs = np.empty((n * self.T, F))
        self._m = np.empty((n * self.T, H))
        self._xw = np.empty((n * self.T, H))
        self._p = np.empty((n * self.T, H))
        self._k = np.empty((n * self.T, H))
        self._hv = np.empty((n, 2 * H))
        self._z = np.empty((n, n_out))
        self._rows = n

    @property
    def hidden_size(self) -> int:
        """Hidden neurons H (the width of `project`'s rows)."""
        return int(self._w_i.shape[1])

    def project(self, feats: np.ndarray) -> np.ndarray:
        """x W_i (r, H) of raw feature rows (r, F): what a feature ring caches per frame (`extra`)."""
        x = (np.asarray(feats, np.float64) - self._x_mean) / self._x_scale
        return x @ self._w_i

    def outputs_z(self, seq: np.ndarray) -> np.ndarray:
        """The network's raw outputs z (n, O) of raw feature sequences (n, T, F) (a view of a buffer)."""
        seq = np.asarray(seq, np.float64)
        if seq.ndim != 3 or seq.shape[1:] != (self.T, len(self._x_mean)):
            raise PredictorError(f"SeqInference: sequences of shape {seq.shape}, expected (n, {self.T}, F)")
        return self._forward(seq.transpose(1, 0, 2), None, np.arange(self.T), np.arange(len(seq)))

    def _forward(
        self, src: np.ndarray, extra: np.ndarray | None, at: np.ndarray, slot: np.ndarray
    ) -> np.ndarray:
        """z (n, O) of the windows src[at[t], slot[b]] (see `_memory_inputs`); `extra` holds their
        x W_i at the same places (a ring's cache), or None to compute it here."""
        memory, gather, hidden, _ = _compiled()
        n = len(slot)
        if n > self._rows:
            self._grow(max(n, 2 * self._rows))
        nt = n * self.T
        xs, vs, m, xw = self._xs[:nt], self._vs[:nt], self._m[:nt], self._xw[:nt]
        hv, z = self._hv[:n], self._z[:n]
        if n:
            memory(src, at, slot, self._x_mean, self._x_scale, self._a_i, xs, vs)
            if extra is None:
                np.matmul(xs, self._w_i, out=xw)
            else:
                gather(extra, at, slot, xw)
            np.matmul(vs, self._f_i, out=m)
            hidden(m, xw, self._b_h, self._a_h, self.T, hv, self._p[:nt], self._k[:nt])
            np.matmul(hv, self._wh, out=z)
            z += self._b_o
        return z

    def _fill(self, z: np.ndarray, src: np.ndarray, last: np.ndarray, u_last: np.ndarray, out: dict) -> None:
        """The output pass (see `predict_into`)."""
        outputs = _compiled()[3]
        lo_s, hi_s = LOG_SIGMA_RANGE
        outputs(
            z, np.ascontiguousarray(src, np.int64), self.model.modes, len(self.model.knots),
            self._y_scale, self._sigma_scale, self._lo, self._hi, self._frac,
            np.ascontiguousarray(last, np.float64), np.ascontiguousarray(u_last, np.float64),
            lo_s, hi_s, out["positions"], out["modes"], out["mode_probs"], out["sigma"],
        )  # fmt: skip

    def predict_into(
        self,
        seq: np.ndarray,
        src: np.ndarray,
        last: np.ndarray,
        u_last: np.ndarray,
        out: dict[str, np.ndarray],
    ) -> None:
        """Fill out["positions"|"modes"|"mode_probs"|"sigma"] (n rows) in place.

        Row i is the distribution of window src[i] of `seq` (from last[i], u_last[i], as in
        `SeqMNN.predict`), or, where src[i] < 0, the stand-in: the current position last[i] at every
        step, probability 1 on mode 0, zero spread.
        """
        self._fill(self.outputs_z(seq), src, last, u_last, out)

    def predict_ring_into(
        self,
        ring: np.ndarray,
        extra: np.ndarray,
        at: np.ndarray,
        slots: np.ndarray,
        src: np.ndarray,
        last: np.ndarray,
        u_last: np.ndarray,
        out: dict[str, np.ndarray],
    ) -> None:
        """`predict_into` with window b read from a feature ring: sample t = ring[at[t], slots[b]],
        its x W_i = extra[at[t], slots[b]] (`project`, cached when the frame was pushed).

        What `FeatureRing.sequences` would gather, without the copy (`FeatureRing.sample_rows`).
        """
        at, slots = np.ascontiguousarray(at, np.int64), np.ascontiguousarray(slots, np.int64)
        z = self._forward(ring, extra, at, slots)
        self._fill(z, src, last, u_last, out)

    def empty_outputs(self, n: int) -> dict[str, np.ndarray]:
        """Uninitialised output arrays for n rows (what `predict_into` fills)."""
        K, N = self.model.modes, self.steps
        return {
            "positions": np.empty((n, N, 2)),
            "modes": np.empty((n, K, N, 2)),
            "mode_probs": np.empty((n, K)),
            "sigma": np.empty((n, K, N, 2)),
        }

    def predict(self, seq: np.ndarray, last: np.ndarray, u_last: np.ndarray) -> dict[str, np.ndarray]:
        """What `SeqMNN.predict(seq, last, u_last, steps)` returns, from the compiled pass."""
        out = self.empty_outputs(len(seq))
        self.predict_into(seq, np.arange(len(seq)), last, u_last, out)
        return out
