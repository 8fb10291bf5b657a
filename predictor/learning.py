"""The learning rule (docs/mnn.md, "Learning rule"): NumPy references and numba kernels.

One update per sample with teacher forcing: the input is the observed u_{t-1}, the target u_t.
Sastry's truncated gradients (no back-propagation through time):

    e^L      = n^L(t) - d
    e^h      = g'(m^h(t)) * (W_h e^L)
    W_h     -= eta * outer(n^h(t), e^L)        F_h -= eta * outer(v^h(t), e^L)
    W_i     -= eta * outer(n^i(t), e^h)        F_i -= eta * outer(v^i(t), e^h)
    alpha^h -= eta' * (F_h e^L)      * (n^h(t-1) - v^h(t-1))
    alpha^i -= eta' * (F_i e^h)      * (n^i(t-1) - v^i(t-1))
    alpha^L -= eta' * (beta * e^L)   * (n^L(t-1) - v^L(t-1))
    beta    -= eta' * e^L * v^L(t)
    clip alpha, beta to [0, 1]

Reading chosen where the paper is silent: every gradient is evaluated with the parameters as they
were before this sample (a simultaneous update), and the memory state is reset to zero at the
start of each pass over a track, followed by `warmup` forward-only presentations of the track's
first difference (the paper's "initial values ... fed multiple times" so the memories settle).

The paper network's two implementations (train_reference, train_numba(H)) share one signature
and work in place on the parameter arrays:
    fn(W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta, a, x, starts, lengths, order,
       warmup, eta, eta_mem, hidden_weight, sse) -> number of updates
where x (N, 2) holds every track's normalised differences back to back, track k is
x[starts[k] : starts[k] + lengths[k]], `order` lists the tracks to pass over in turn, and the
per-axis sum of squared one-step errors is added into sse (2,). `hidden_weight` (2,) scales each
output's error where it is propagated into the hidden layer (e^h and the alpha^h gradient);
(1, 1) is the paper's rule. With per-axis normalisation, weights proportional to each axis'
squared scale make the shared hidden layer minimise the error in metres while each output
neuron still learns at the pace of its own normalised units (an option; see predictor.train).

Any network (the horizon network: n inputs, m outputs, targets given per sample) uses
train_reference_targets / train_targets_numba(), the same rule with the arguments x (N, I),
y (N, O) and has_target (N,) in place of x alone; with the paper's targets (y[t] = x[t + 1]) it
equals the paper network's kernels (tests/test_predictor_learning.py).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.kernel_cache import numba_cache_dir
from roguesim.predictor.mnn import forward


def reference_update(
    W_i,
    F_i,
    W_h,
    F_h,
    alpha_i,
    alpha_h,
    alpha_L,
    beta,
    a,
    state,
    inp,
    d,
    eta,
    eta_mem,
    hidden_weight=None,
):
    """One forward step from `state` on input `inp`; if target d is not None, one learning update.

    `state` is the tuple (n_i, v_i, n_h, v_h, n_L, v_L) of previous outputs; the parameter arrays
    are updated in place. The forward step is `mnn.forward`. Returns (new_state, output, e_L or None).
    """
    weights = (W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta)
    n_i, v_i, n_h, v_h, n_L, v_L = state
    new_state, th = forward(weights, a, state, np.asarray(inp, dtype=np.float64))
    _, new_v_i, new_n_h, new_v_h, new_n_L, new_v_L = new_state
    e_L = None
    if d is not None:
        e_L = new_n_L - d
        e_back = e_L if hidden_weight is None else np.asarray(hidden_weight) * e_L
        e_h = (1.0 - th * th) * (W_h @ e_back)  # g'(m) = 1 - tanh^2(m / a)
        # Every gradient uses the parameters as they were before this sample.
        d_alpha_h = (F_h @ e_back) * (n_h - v_h)
        d_alpha_i = (F_i @ e_h) * (n_i - v_i)
        d_alpha_L = beta * e_L * (n_L - v_L)
        d_beta = e_L * new_v_L
        W_h -= eta * np.outer(new_n_h, e_L)
        F_h -= eta * np.outer(new_v_h, e_L)
        W_i -= eta * np.outer(inp, e_h)
        F_i -= eta * np.outer(new_v_i, e_h)
        alpha_h[:] = np.clip(alpha_h - eta_mem * d_alpha_h, 0.0, 1.0)
        alpha_i[:] = np.clip(alpha_i - eta_mem * d_alpha_i, 0.0, 1.0)
        alpha_L[:] = np.clip(alpha_L - eta_mem * d_alpha_L, 0.0, 1.0)
        beta[:] = np.clip(beta - eta_mem * d_beta, 0.0, 1.0)
    return new_state, new_n_L, e_L


def train_reference_targets(
    W_i,
    F_i,
    W_h,
    F_h,
    alpha_i,
    alpha_h,
    alpha_L,
    beta,
    a,
    x,
    y,
    has_target,
    starts,
    lengths,
    order,
    warmup,
    eta,
    eta_mem,
    hidden_weight,
    sse,
) -> int:
    """The learning rule in plain NumPy for any network: input x[t], target y[t] where has_target[t].

    x (N, I), y (N, O), has_target (N,) bool; the slow reference of `train_targets_numba`.
    """
    n_in, H = W_i.shape
    n_out = W_h.shape[1]
    weights = (W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta, a)
    updates = 0
    for k in order:
        rows = range(starts[k], starts[k] + lengths[k])
        state = (np.zeros(n_in), np.zeros(n_in), np.zeros(H), np.zeros(H), np.zeros(n_out), np.zeros(n_out))
        for _ in range(warmup):  # forward-only presentations of the first input
            state, _, _ = reference_update(*weights, state, x[rows[0]], None, eta, eta_mem)
        for t in rows:
            d = y[t] if has_target[t] else None
            state, _, e_L = reference_update(*weights, state, x[t], d, eta, eta_mem, hidden_weight)
            if e_L is not None:
                sse += e_L * e_L
                updates += 1
    return updates


def paper_targets(x: np.ndarray, starts: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper network's targets in the general form: y[t] = x[t + 1] within each track."""
    y = np.zeros_like(x)
    has = np.zeros(x.shape[0], dtype=bool)
    for s, n in zip(starts, lengths):
        y[s : s + n - 1] = x[s + 1 : s + n]
        has[s : s + n - 1] = True
    return y, has


def train_reference(
    W_i,
    F_i,
    W_h,
    F_h,
    alpha_i,
    alpha_h,
    alpha_L,
    beta,
    a,
    x,
    starts,
    lengths,
    order,
    warmup,
    eta,
    eta_mem,
    hidden_weight,
    sse,
) -> int:
    """The paper network's learning rule in plain NumPy (teacher forcing: input u_t, target u_{t+1})."""
    y, has = paper_targets(x, starts, lengths)
    return train_reference_targets(
        W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta, a, x, y, has, starts, lengths, order,
        warmup, eta, eta_mem, hidden_weight, sse,
    )  # fmt: skip


def _train_targets_kernel(  # noqa: C901  (numba kernel, held equal to the NumPy rule)
    W_i,
    F_i,
    W_h,
    F_h,
    alpha_i,
    alpha_h,
    alpha_L,
    beta,
    a,
    x,
    y,
    has_target,
    starts,
    lengths,
    order,
    warmup,
    eta,
    eta_mem,
    hidden_weight,
    sse,
):
    """`train_reference_targets` as loops over arrays, for numba (any I, H, O)."""
    n_in, H = W_i.shape
    n_out = W_h.shape[1]
    ni, vi, nvi = np.zeros(n_in), np.zeros(n_in), np.zeros(n_in)
    nh, vh, nvh, nnh, th = np.zeros(H), np.zeros(H), np.zeros(H), np.zeros(H), np.zeros(H)
    nl, vl, nvl, nnl = np.zeros(n_out), np.zeros(n_out), np.zeros(n_out), np.zeros(n_out)
    eL, eb, eh = np.zeros(n_out), np.zeros(n_out), np.zeros(H)
    dah, dai = np.zeros(H), np.zeros(n_in)
    inv_a = 1.0 / a
    updates = 0
    for visit in range(order.shape[0]):
        k = order[visit]
        s0 = starts[k]
        length = lengths[k]
        ni[:] = 0.0
        vi[:] = 0.0
        nh[:] = 0.0
        vh[:] = 0.0
        nl[:] = 0.0
        vl[:] = 0.0
        for t in range(warmup + length):
            row = s0 if t < warmup else s0 + t - warmup
            for p in range(n_in):
                nvi[p] = alpha_i[p] * ni[p] + (1.0 - alpha_i[p]) * vi[p]
            for j in range(H):
                nvh[j] = alpha_h[j] * nh[j] + (1.0 - alpha_h[j]) * vh[j]
                m = 0.0
                for p in range(n_in):
                    m += x[row, p] * W_i[p, j] + nvi[p] * F_i[p, j]
                th[j] = np.tanh(m * inv_a)
                nnh[j] = a * th[j]
            for q in range(n_out):
                nvl[q] = alpha_L[q] * nl[q] + (1.0 - alpha_L[q]) * vl[q]
                acc = beta[q] * nvl[q]
                for j in range(H):
                    acc += nnh[j] * W_h[j, q] + nvh[j] * F_h[j, q]
                nnl[q] = acc
            if t >= warmup and has_target[row]:
                for q in range(n_out):
                    eL[q] = nnl[q] - y[row, q]
                    sse[q] += eL[q] * eL[q]
                    eb[q] = hidden_weight[q] * eL[q]
                for j in range(H):
                    back = 0.0
                    fback = 0.0
                    for q in range(n_out):
                        back += W_h[j, q] * eb[q]
                        fback += F_h[j, q] * eb[q]
                    eh[j] = (1.0 - th[j] * th[j]) * back
                    dah[j] = fback * (nh[j] - vh[j])
                for p in range(n_in):
                    fe = 0.0
                    for j in range(H):
                        fe += F_i[p, j] * eh[j]
                    dai[p] = fe * (ni[p] - vi[p])
                for q in range(n_out):
                    daL = beta[q] * eL[q] * (nl[q] - vl[q])
                    db = eL[q] * nvl[q]
                    alpha_L[q] = min(max(alpha_L[q] - eta_mem * daL, 0.0), 1.0)
                    beta[q] = min(max(beta[q] - eta_mem * db, 0.0), 1.0)
                for j in range(H):
                    for q in range(n_out):
                        W_h[j, q] -= eta * (nnh[j] * eL[q])
                        F_h[j, q] -= eta * (nvh[j] * eL[q])
                    for p in range(n_in):
                        W_i[p, j] -= eta * (x[row, p] * eh[j])
                        F_i[p, j] -= eta * (nvi[p] * eh[j])
                    alpha_h[j] = min(max(alpha_h[j] - eta_mem * dah[j], 0.0), 1.0)
                for p in range(n_in):
                    alpha_i[p] = min(max(alpha_i[p] - eta_mem * dai[p], 0.0), 1.0)
                updates += 1
            for p in range(n_in):
                ni[p] = x[row, p]
                vi[p] = nvi[p]
            for j in range(H):
                nh[j] = nnh[j]
                vh[j] = nvh[j]
            for q in range(n_out):
                nl[q] = nnl[q]
                vl[q] = nvl[q]
    return updates


_TARGETS_JIT: list[Callable] = []


def train_targets_numba() -> Callable:
    """`train_reference_targets` compiled with numba (once per process; cached on disk)."""
    if not _TARGETS_JIT:
        numba_cache_dir()
        import numba

        _TARGETS_JIT.append(numba.njit(fastmath=_FASTMATH, cache=True)(_train_targets_kernel))
    return _TARGETS_JIT[0]


def targets_kernel(backend: str) -> Callable:
    """The any-size learning rule for a backend name ("numba" or "numpy")."""
    if backend == "numba":
        return train_targets_numba()
    if backend == "numpy":
        return train_reference_targets
    raise PredictorError(f"setting backend: {backend!r}, expected 'numba' or 'numpy'")


# The numba kernel is generated as straight-line scalar code for a given hidden size H: every
# weight, memory coefficient and state value lives in a local variable, so LLVM keeps them in
# registers across the per-sample loop (about 2x faster than the same rule over small arrays).
# The hidden tanh is an inlined Cephes-style evaluation (rational for |z| < 0.625, exp beyond),
# within 4e-16 of np.tanh, because libm's tanh call dominated the per-sample cost.
_TANH_SOURCE = """
def _tanh(z):
    az = abs(z)
    if az < 0.625:
        s = z * z
        p = ((-9.64399179425052238628e-1 * s - 9.92877231001918586564e1) * s
             - 1.61468768441708447952e3)
        q = (((s + 1.12811678491632931402e2) * s + 2.23548839060100448583e3) * s
             + 4.84406305325125486048e3)
        return z + z * (s * p / q)
    if az > 22.0:
        return 1.0 if z > 0.0 else -1.0
    r = 1.0 - 2.0 / (np.exp(2.0 * az) + 1.0)
    return r if z > 0.0 else -r
"""


class _Source:
    """Lines of generated Python source, each at an indentation depth."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def emit(self, depth: int, *statements: str) -> None:
        """Append `statements`, indented `depth` levels."""
        self.lines.extend("    " * depth + st for st in statements)


def _src_load(src: _Source, H: int) -> None:
    """The kernel's signature and its parameters read into locals."""
    P, J = range(2), range(H)  # input/output index p (2 of each), hidden index j
    src.emit(
        0,
        "def kernel(W_i, F_i, W_h, F_h, alpha_i, alpha_h, alpha_L, beta, a, x, starts, "
        "lengths, order, warmup, eta, eta_mem, hidden_weight, sse):",
    )
    for p in P:
        for j in J:
            src.emit(
                1,
                f"wi{p}_{j} = W_i[{p}, {j}]",
                f"fi{p}_{j} = F_i[{p}, {j}]",
                f"wh{j}_{p} = W_h[{j}, {p}]",
                f"fh{j}_{p} = F_h[{j}, {p}]",
            )
        src.emit(1, f"ai{p} = alpha_i[{p}]", f"aL{p} = alpha_L[{p}]", f"b{p} = beta[{p}]")
    src.emit(1, *(f"ah{j} = alpha_h[{j}]" for j in J))
    src.emit(
        1,
        "inv_a = 1.0 / a",
        "hw0 = hidden_weight[0]",
        "hw1 = hidden_weight[1]",
        "sse0 = 0.0",
        "sse1 = 0.0",
        "updates = 0",
    )


def _src_forward(src: _Source, H: int) -> None:
    """The loop over tracks and presentations, with fresh memories per track, and the forward pass."""
    P, J = range(2), range(H)
    src.emit(1, "for visit in range(order.shape[0]):")
    src.emit(2, "k = order[visit]", "s0 = starts[k]", "length = lengths[k]")
    # Fresh memories at the start of each pass over a track.
    for p in P:
        src.emit(2, f"ni{p} = 0.0", f"vi{p} = 0.0", f"nL{p} = 0.0", f"vL{p} = 0.0")
    for j in J:
        src.emit(2, f"nh{j} = 0.0", f"vh{j} = 0.0")
    src.emit(2, "for t in range(warmup + length - 1):")
    src.emit(3, "row = s0 if t < warmup else s0 + t - warmup", "x0 = x[row, 0]", "x1 = x[row, 1]")
    for p in P:
        src.emit(
            3,
            f"nvi{p} = ai{p} * ni{p} + (1.0 - ai{p}) * vi{p}",
            f"nvL{p} = aL{p} * nL{p} + (1.0 - aL{p}) * vL{p}",
        )
    for j in J:
        src.emit(
            3,
            f"nvh{j} = ah{j} * nh{j} + (1.0 - ah{j}) * vh{j}",
            f"th{j} = _tanh(((x0 * wi0_{j} + x1 * wi1_{j}) + (nvi0 * fi0_{j} + nvi1 * fi1_{j})) * inv_a)",
            f"nnh{j} = a * th{j}",
        )
    for p in P:
        w_sum = " + ".join(f"nnh{j} * wh{j}_{p}" for j in J)
        f_sum = " + ".join(f"nvh{j} * fh{j}_{p}" for j in J)
        src.emit(3, f"nnL{p} = ({w_sum}) + ({f_sum}) + b{p} * nvL{p}")


def _src_update(src: _Source, H: int) -> None:
    """The learning update (skipped during the warm-up presentations)."""
    P, J = range(2), range(H)
    src.emit(3, "if t >= warmup:")
    src.emit(
        4,
        "drow = s0 + t - warmup + 1",
        "eL0 = nnL0 - x[drow, 0]",
        "eL1 = nnL1 - x[drow, 1]",
        "sse0 += eL0 * eL0",
        "sse1 += eL1 * eL1",
        "eb0 = hw0 * eL0",
        "eb1 = hw1 * eL1",
    )
    for j in J:
        src.emit(
            4,
            f"eh{j} = (1.0 - th{j} * th{j}) * (wh{j}_0 * eb0 + wh{j}_1 * eb1)",
            f"dah{j} = (fh{j}_0 * eb0 + fh{j}_1 * eb1) * (nh{j} - vh{j})",
        )
    for p in P:
        fe_sum = " + ".join(f"fi{p}_{j} * eh{j}" for j in J)
        src.emit(
            4,
            f"dai{p} = ({fe_sum}) * (ni{p} - vi{p})",
            f"daL{p} = b{p} * eL{p} * (nL{p} - vL{p})",
            f"db{p} = eL{p} * nvL{p}",
        )
    for j in J:
        for p in P:
            src.emit(
                4,
                f"wh{j}_{p} -= eta * (nnh{j} * eL{p})",
                f"fh{j}_{p} -= eta * (nvh{j} * eL{p})",
                f"wi{p}_{j} -= eta * (x{p} * eh{j})",
                f"fi{p}_{j} -= eta * (nvi{p} * eh{j})",
            )
        src.emit(4, f"ah{j} = min(max(ah{j} - eta_mem * dah{j}, 0.0), 1.0)")
    for p in P:
        src.emit(
            4,
            f"ai{p} = min(max(ai{p} - eta_mem * dai{p}, 0.0), 1.0)",
            f"aL{p} = min(max(aL{p} - eta_mem * daL{p}, 0.0), 1.0)",
            f"b{p} = min(max(b{p} - eta_mem * db{p}, 0.0), 1.0)",
        )
    src.emit(4, "updates += 1")


def _src_store(src: _Source, H: int) -> None:
    """The state advanced each presentation, then the locals written back into the caller's arrays."""
    P, J = range(2), range(H)
    for p in P:
        src.emit(3, f"ni{p} = x{p}", f"vi{p} = nvi{p}", f"nL{p} = nnL{p}", f"vL{p} = nvL{p}")
    for j in J:
        src.emit(3, f"nh{j} = nnh{j}", f"vh{j} = nvh{j}")
    for p in P:
        for j in J:
            src.emit(
                1,
                f"W_i[{p}, {j}] = wi{p}_{j}",
                f"F_i[{p}, {j}] = fi{p}_{j}",
                f"W_h[{j}, {p}] = wh{j}_{p}",
                f"F_h[{j}, {p}] = fh{j}_{p}",
            )
        src.emit(1, f"alpha_i[{p}] = ai{p}", f"alpha_L[{p}] = aL{p}", f"beta[{p}] = b{p}")
    src.emit(1, *(f"alpha_h[{j}] = ah{j}" for j in J))
    src.emit(1, "sse[0] += sse0", "sse[1] += sse1", "return updates")


def _kernel_source(H: int) -> str:
    """Python source of the learning-rule kernel unrolled for H hidden neurons."""
    src = _Source()
    for part in (_src_load, _src_forward, _src_update, _src_store):
        part(src, H)
    return "\n".join(src.lines) + "\n"


_JIT: dict[int, Callable] = {}

# Reassociation and contraction (FMA) only; no nnan/ninf, so a diverging run still yields NaNs
# that the caller detects instead of undefined clipping.
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def train_numba(hidden: int) -> Callable:
    """The learning rule compiled with numba for `hidden` neurons (compiled once per process)."""
    if hidden not in _JIT:
        import numba

        namespace: dict = {"np": np}
        exec(_TANH_SOURCE, namespace)
        namespace["_tanh"] = numba.njit(inline="always")(namespace["_tanh"])
        exec(_kernel_source(hidden), namespace)
        _JIT[hidden] = numba.njit(fastmath=_FASTMATH)(namespace["kernel"])
    return _JIT[hidden]


def kernel(backend: str, hidden: int) -> Callable:
    """The learning-rule implementation for a backend name ("numba" or "numpy") and hidden size."""
    if backend == "numba":
        return train_numba(hidden)
    if backend == "numpy":
        return train_reference
    raise PredictorError(f"setting backend: {backend!r}, expected 'numba' or 'numpy'")
