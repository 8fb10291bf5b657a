"""The sequence MNN: memory neurons over the 3 s feature sequence, K modes with Gaussian spread.

The project's network grown up (docs/mnn.md, "Sequence MNN"). Inputs are the sequences of
`predictor.features` (T samples of F features, oldest first), standardised. Every input and
hidden neuron keeps its memory neuron, as in the paper's network (eqs. 1-4 of docs/mnn.md):

    v_i(t) = alpha_i * x(t-1) + (1 - alpha_i) * v_i(t-1)         v_i(1) = x(1) (settled)
    h(t)   = tanh(x(t) W_i + v_i(t) F_i + b_h)                   t = 1..T
    v_h(t) = alpha_h * h(t-1) + (1 - alpha_h) * v_h(t-1)          v_h(1) = h(0) = h on x(1) settled
    z      = h(T) W_h + v_h(T) F_h + b_o                          (read once, at the last sample)

alpha = sigmoid(theta) keeps every memory coefficient inside (0, 1) (the stability condition)
without clipping, so mini-batch Adam can move them. The memories start settled on the first
sample (the paper's warm-up presented infinitely often). `z` holds, for each of K modes, the mean
and log standard deviation of the displacement beyond constant velocity at the knots (every
`knot_s` up to 5 s, per axis, in units of the knots' RMS), then K mode logits. Between knots
(and from 0, where the offset and spread are 0) paths are interpolated linearly onto the data's
steps.

Training (`fit`) is mini-batch gradient descent with Adam on the exact gradient (back-propagation
through time over the whole sequence, `loss_and_grad`), loss = mixture negative log-likelihood
per target value + `mse_weight` x the squared error of the mixture mean, with early stopping on a
validation split by episode or recording window.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.features import FRAME_FEATURES, FeatureConfig

SEQ_PARAM_NAMES = ("W_i", "F_i", "b_h", "theta_i", "theta_h", "W_h", "F_h", "b_o")
LOG_SIGMA_RANGE = (-6.0, 4.0)  # normalised units: the spread is clipped to exp() of this range
HALF_LOG_2PI = 0.5 * np.log(2.0 * np.pi)


def seq_shapes(n_in: int, hidden: int, n_out: int) -> dict[str, tuple[int, ...]]:
    """Shape of every parameter array of the sequence MNN."""
    return {
        "W_i": (n_in, hidden),
        "F_i": (n_in, hidden),
        "b_h": (hidden,),
        "theta_i": (n_in,),
        "theta_h": (hidden,),
        "W_h": (hidden, n_out),
        "F_h": (hidden, n_out),
        "b_o": (n_out,),
    }


def _sigmoid(z: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-z))


def n_outputs(modes: int, knots: int) -> int:
    """Output neurons: per mode a mean and a log spread per knot and axis, then K logits."""
    return modes * knots * 4 + modes


def forward(p: dict[str, np.ndarray], x: np.ndarray) -> tuple[np.ndarray, dict]:
    """Output z (B, O) of normalised sequences x (B, T, F), and what the backward pass needs."""
    B, T, _ = x.shape
    a_i, a_h = _sigmoid(p["theta_i"]), _sigmoid(p["theta_h"])
    v_i = np.empty_like(x)
    v_i[:, 0] = x[:, 0]
    for t in range(1, T):
        v_i[:, t] = a_i * x[:, t - 1] + (1.0 - a_i) * v_i[:, t - 1]
    F = x.shape[2]
    # 2-D products: NumPy's stacked (3-D) matmul does not reach BLAS as well.
    m = (x.reshape(B * T, F) @ p["W_i"] + v_i.reshape(B * T, F) @ p["F_i"] + p["b_h"]).reshape(B, T, -1)
    h = np.tanh(m)
    h0 = np.tanh(x[:, 0] @ (p["W_i"] + p["F_i"]) + p["b_h"])  # settled on the first sample
    v_h = np.empty_like(h)
    v_h[:, 0] = h0
    for t in range(1, T):
        v_h[:, t] = a_h * h[:, t - 1] + (1.0 - a_h) * v_h[:, t - 1]
    z = h[:, -1] @ p["W_h"] + v_h[:, -1] @ p["F_h"] + p["b_o"]
    return z, {"x": x, "v_i": v_i, "h": h, "h0": h0, "v_h": v_h, "a_i": a_i, "a_h": a_h}


def backward(p: dict[str, np.ndarray], cache: dict, dz: np.ndarray) -> dict[str, np.ndarray]:
    """Exact gradients of sum(dz * z) with respect to every parameter (back-propagation through time)."""
    x, v_i, h, h0, v_h = cache["x"], cache["v_i"], cache["h"], cache["h0"], cache["v_h"]
    a_i, a_h = cache["a_i"], cache["a_h"]
    B, T, _ = x.shape
    g = {
        "W_h": h[:, -1].T @ dz,
        "F_h": v_h[:, -1].T @ dz,
        "b_o": dz.sum(axis=0),
    }
    dh = np.zeros_like(h)
    dh[:, -1] = dz @ p["W_h"].T
    dvh = dz @ p["F_h"].T  # gradient on v_h(t), walked back
    da_h = np.zeros_like(a_h)
    for t in range(T - 1, 0, -1):
        da_h += np.sum(dvh * (h[:, t - 1] - v_h[:, t - 1]), axis=0)
        dh[:, t - 1] += dvh * a_h
        dvh = dvh * (1.0 - a_h)
    dh0 = dvh  # v_h(0) = h0
    dm = dh * (1.0 - h * h)  # (B, T, H)
    dm0 = dh0 * (1.0 - h0 * h0)
    xf = x.reshape(B * T, -1)
    dmf = dm.reshape(B * T, -1)
    g["W_i"] = xf.T @ dmf + x[:, 0].T @ dm0
    g["F_i"] = v_i.reshape(B * T, -1).T @ dmf + x[:, 0].T @ dm0
    g["b_h"] = dmf.sum(axis=0) + dm0.sum(axis=0)
    dvi_all = (dmf @ p["F_i"].T).reshape(x.shape)  # direct gradient on each v_i(t)
    dvi = np.zeros_like(x[:, 0])
    da_i = np.zeros_like(a_i)
    for t in range(T - 1, 0, -1):
        dvi = dvi + dvi_all[:, t]
        da_i += np.sum(dvi * (x[:, t - 1] - v_i[:, t - 1]), axis=0)
        dvi = dvi * (1.0 - a_i)
    g["theta_i"] = da_i * a_i * (1.0 - a_i)
    g["theta_h"] = da_h * a_h * (1.0 - a_h)
    return g


def split_outputs(z: np.ndarray, modes: int, knots: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """z (B, O) -> means (B, K, knots, 2), log spreads (B, K, knots, 2) (normalised), logits (B, K)."""
    B = z.shape[0]
    body = z[:, : modes * knots * 4].reshape(B, modes, knots, 4)
    return body[..., :2], body[..., 2:], z[:, modes * knots * 4 :]


def mixture_loss(
    z: np.ndarray, y: np.ndarray, modes: int, mse_weight: float
) -> tuple[float, np.ndarray, dict[str, float]]:
    """Loss (mean over windows), its gradient on z, and parts (nll per value, mse of the mean).

    y (B, knots, 2): normalised targets. NLL of the mixture of K independent Gaussians over every
    knot and axis, divided by the number of values (knots x 2), plus mse_weight x the mean squared
    error of the mixture mean.
    """
    B, knots, _ = y.shape
    D = knots * 2
    mu, s_raw, logits = split_outputs(z, modes, knots)
    lo, hi = LOG_SIGMA_RANGE
    s = np.clip(s_raw, lo, hi)
    inside = (s_raw > lo) & (s_raw < hi)
    r = (y[:, None] - mu) * np.exp(-s)  # (B, K, knots, 2)
    logp = -np.sum(0.5 * r * r + s + HALF_LOG_2PI, axis=(2, 3))  # (B, K)
    lmax = logits.max(axis=1, keepdims=True)
    logpi = logits - lmax - np.log(np.sum(np.exp(logits - lmax), axis=1, keepdims=True))
    joint = logpi + logp
    jmax = joint.max(axis=1, keepdims=True)
    lse = jmax[:, 0] + np.log(np.sum(np.exp(joint - jmax), axis=1))
    resp = np.exp(joint - lse[:, None])  # (B, K) posterior of each mode
    pi = np.exp(logpi)
    nll = -np.mean(lse) / D
    mean = np.einsum("bk,bkjd->bjd", pi, mu)
    err = mean - y
    mse = float(np.mean(err * err))
    loss = nll + mse_weight * mse
    # Gradients (per window, divided by B).
    d_mu = -(resp[:, :, None, None] * r * np.exp(-s)) / (B * D)
    d_s = (resp[:, :, None, None] * (1.0 - r * r)) / (B * D) * inside
    d_logits = (pi - resp) / (B * D)
    if mse_weight:
        d_mean = 2.0 * mse_weight * err / err.size  # (B, knots, 2)
        d_mu = d_mu + pi[:, :, None, None] * d_mean[:, None]
        proj = np.einsum("bkjd,bjd->bk", mu, d_mean)  # <mu_k, d_mean>
        d_logits = d_logits + pi * (proj - np.sum(pi * proj, axis=1, keepdims=True))
    dz = np.zeros_like(z)
    body = np.concatenate([d_mu, d_s], axis=3).reshape(B, -1)
    dz[:, : modes * knots * 4] = body
    dz[:, modes * knots * 4 :] = d_logits
    return float(loss), dz, {"nll": float(nll), "mse": mse}


def loss_and_grad(
    p: dict[str, np.ndarray], x: np.ndarray, y: np.ndarray, modes: int, mse_weight: float
) -> tuple[float, dict[str, np.ndarray], dict[str, float]]:
    """The training loss on one batch and its exact gradient on every parameter."""
    z, cache = forward(p, x)
    loss, dz, parts = mixture_loss(z, y, modes, mse_weight)
    return loss, backward(p, cache, dz), parts


def init_params(n_in: int, hidden: int, n_out: int, seed: int) -> dict[str, np.ndarray]:
    """Glorot-uniform weights, zero biases, memory coefficients sigmoid(-2) = 0.12 (about 1 s)."""
    rng = np.random.default_rng(seed)
    shapes = seq_shapes(n_in, hidden, n_out)
    p: dict[str, np.ndarray] = {}
    for name in ("W_i", "F_i", "W_h", "F_h"):
        fan_in, fan_out = shapes[name]
        limit = np.sqrt(6.0 / (fan_in + fan_out)) * (0.5 if name.startswith("F") else 1.0)
        p[name] = rng.uniform(-limit, limit, size=shapes[name])
    p["W_h"] *= 0.1  # start near constant velocity with unit spread
    p["F_h"] *= 0.1
    for name in ("b_h", "b_o"):
        p[name] = np.zeros(shapes[name])
    p["theta_i"] = np.full(shapes["theta_i"], -2.0)
    p["theta_h"] = np.full(shapes["theta_h"], -2.0)
    return p


@dataclass(frozen=True)
class FitSettings:
    """Mini-batch Adam with early stopping."""

    hidden: int = 64
    modes: int = 6
    batch: int = 512
    lr: float = 3e-3
    max_epochs: int = 40
    patience: int = 6
    halve_every: int = 8  # epochs between two halvings of the learning rate
    mse_weight: float = 1.0
    seed: int = 0
    max_seconds: float = 900.0  # wall-clock bound on one fit (the best epoch so far is kept)


@dataclass
class FitResult:
    """The best parameters (by validation loss) and the training trace."""

    params: dict[str, np.ndarray]
    best_epoch: int
    val_loss: float
    trace: list[dict] = field(default_factory=list)
    seconds: float = 0.0


def fit(
    x: np.ndarray,
    y: np.ndarray,
    x_val: np.ndarray,
    y_val: np.ndarray,
    settings: FitSettings,
    progress: Callable[[dict], None] | None = None,
) -> FitResult:
    """Adam on mini-batches of (x, y); stop once validation has not improved for `patience` epochs."""
    rng = np.random.default_rng(settings.seed)
    knots = y.shape[1]
    n_out = n_outputs(settings.modes, knots)
    p = init_params(x.shape[2], settings.hidden, n_out, settings.seed)
    # Training runs in float32 (twice the speed of float64 here, tanh above all); the gradient
    # is the same function (checked in float64 by tests/test_predictor_seqmnn.py).
    x, y, x_val, y_val = (np.asarray(a, np.float32) for a in (x, y, x_val, y_val))
    # Mode means start spread apart along the road so that they do not all collapse on one path.
    if settings.modes > 1:
        spread = np.linspace(-1.0, 1.0, settings.modes)
        b = p["b_o"][: settings.modes * knots * 4].reshape(settings.modes, knots, 4)
        b[:, :, 0] = spread[:, None] * np.linspace(0.2, 1.0, knots)[None, :]
    p = {k: a.astype(np.float32) for k, a in p.items()}
    m = {k: np.zeros_like(v) for k, v in p.items()}
    v = {k: np.zeros_like(v) for k, v in p.items()}
    b1, b2, eps = 0.9, 0.999, 1e-8
    step = 0
    best = (np.inf, 0, {k: a.copy() for k, a in p.items()})
    trace: list[dict] = []
    started = time.perf_counter()
    n = len(x)
    since = 0
    for epoch in range(1, settings.max_epochs + 1):
        order = rng.permutation(n)
        lr = settings.lr * (0.5 ** (epoch // settings.halve_every))
        total, count = 0.0, 0
        for k in range(0, n, settings.batch):
            idx = order[k : k + settings.batch]
            loss, g, _ = loss_and_grad(p, x[idx], y[idx], settings.modes, settings.mse_weight)
            if not np.isfinite(loss):
                raise PredictorError(
                    f"training diverged at epoch {epoch} (loss {loss}); lower the learning rate"
                )
            step += 1
            for name in p:
                m[name] = b1 * m[name] + (1 - b1) * g[name]
                v[name] = b2 * v[name] + (1 - b2) * g[name] ** 2
                mh = m[name] / (1 - b1**step)
                vh = v[name] / (1 - b2**step)
                p[name] -= lr * mh / (np.sqrt(vh) + eps)
            total += loss * len(idx)
            count += len(idx)
        val = evaluate_loss(p, x_val, y_val, settings.modes, settings.mse_weight)
        row = {"epoch": epoch, "train_loss": total / count, "val_loss": val["loss"], "val_nll": val["nll"]}
        trace.append(row)
        if progress is not None:
            progress(row)
        if val["loss"] < best[0]:
            best = (val["loss"], epoch, {k: a.copy() for k, a in p.items()})
            since = 0
        else:
            since += 1
        if since >= settings.patience or time.perf_counter() - started > settings.max_seconds:
            break
    params = {k: a.astype(np.float64) for k, a in best[2].items()}
    return FitResult(params, best[1], float(best[0]), trace, time.perf_counter() - started)


def evaluate_loss(
    p: dict[str, np.ndarray], x: np.ndarray, y: np.ndarray, modes: int, mse_weight: float
) -> dict:
    """Loss parts on a whole set, in batches (no gradients)."""
    tot = {"loss": 0.0, "nll": 0.0, "mse": 0.0}
    for k in range(0, len(x), 4096):
        z, _ = forward(p, x[k : k + 4096])
        loss, _, parts = mixture_loss(z, y[k : k + 4096], modes, mse_weight)
        w = len(z) / len(x)
        tot["loss"] += loss * w
        tot["nll"] += parts["nll"] * w
        tot["mse"] += parts["mse"] * w
    return tot


@dataclass(frozen=True, eq=False)
class SeqMNN:
    """A trained sequence MNN: parameters, units, knots and the feature configuration it reads."""

    params: dict
    x_mean: np.ndarray  # (F,)
    x_scale: np.ndarray  # (F,)
    y_scale: np.ndarray  # (knots, 2) metres per normalised unit
    knots: tuple[int, ...]  # output knots, in data steps (dt) after the last known sample
    modes: int
    dt: float
    features: FeatureConfig
    settings: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    references: dict = field(default_factory=dict)
    # (knots, 2) factor on the predicted spread, fitted on the validation split after training
    # (seqtrain.calibrate_spread); None: ones.
    sigma_scale: np.ndarray | None = None  # None: 1 everywhere (set in __post_init__)

    kind = "seq"

    def __post_init__(self) -> None:
        F = len(FRAME_FEATURES)
        H = int(np.asarray(self.params["W_i"]).shape[1])
        shapes = seq_shapes(F, H, n_outputs(self.modes, len(self.knots)))
        for name, shape in shapes.items():
            arr = np.asarray(self.params.get(name))
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise PredictorError(
                    f"sequence MNN: parameter {name} shape {arr.shape}, expected finite {shape}"
                )
        if (
            self.x_mean.shape != (F,)
            or self.x_scale.shape != (F,)
            or self.y_scale.shape != (len(self.knots), 2)
        ):
            raise PredictorError("sequence MNN: units do not match the feature set and knots")
        scale = (
            np.ones((len(self.knots), 2)) if self.sigma_scale is None else np.asarray(self.sigma_scale, float)
        )
        if scale.shape != (len(self.knots), 2) or not np.all((scale > 0) & np.isfinite(scale)):
            raise PredictorError(
                f"sequence MNN: sigma_scale shape {scale.shape}, expected positive ({len(self.knots)}, 2)"
            )
        object.__setattr__(self, "sigma_scale", scale)

    @property
    def hidden_size(self) -> int:
        """Hidden neurons H."""
        return int(self.params["W_i"].shape[1])

    def outputs(self, seq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per window (n): mode offsets beyond CV at the knots (n, K, knots, 2) and their spread
        (same shape), metres, and mode probabilities (n, K)."""
        x = (np.asarray(seq, np.float64) - self.x_mean) / self.x_scale
        zs = [forward(self.params, x[k : k + 8192])[0] for k in range(0, len(x), 8192)]
        z = np.concatenate(zs) if zs else np.zeros((0, n_outputs(self.modes, len(self.knots))))
        mu, s, logits = split_outputs(z, self.modes, len(self.knots))
        sigma = np.exp(np.clip(s, *LOG_SIGMA_RANGE)) * self.y_scale * self.sigma_scale
        logits = logits - logits.max(axis=1, keepdims=True) if len(z) else logits
        probs = np.exp(logits)
        probs /= probs.sum(axis=1, keepdims=True)
        return mu * self.y_scale, sigma, probs

    def predict(
        self, seq: np.ndarray, last: np.ndarray, u_last: np.ndarray, steps: int
    ) -> dict[str, np.ndarray]:
        """The distribution over the next `steps` positions (the data's dt).

        seq (n, T, F) feature sequences, last (n, 2) last known positions, u_last (n, 2) the last
        position difference (constant velocity's step). Returns "positions" (n, steps, 2) the
        mixture mean (the path minimising the expected squared error), "modes" (n, K, steps, 2),
        "mode_probs" (n, K), "sigma" (n, K, steps, 2) (per-step, per-axis standard deviation).
        """
        mu, sigma, probs = self.outputs(seq)
        n = len(mu)
        k = np.arange(1, int(steps) + 1, dtype=np.float64)
        grid = np.array((0, *self.knots), dtype=np.float64)
        if k[-1] > grid[-1] + 1e-9:
            raise PredictorError(f"sequence MNN predicts {grid[-1]:g} steps ahead, {steps} asked")
        hi = np.searchsorted(grid, k)
        lo = hi - 1
        frac = ((k - grid[lo]) / (grid[hi] - grid[lo]))[None, None, :, None]
        zero = np.zeros((n, self.modes, 1, 2))
        mu0 = np.concatenate([zero, mu], axis=2)
        sg0 = np.concatenate([zero, sigma], axis=2)
        off = mu0[:, :, lo] * (1.0 - frac) + mu0[:, :, hi] * frac
        sig = sg0[:, :, lo] * (1.0 - frac) + sg0[:, :, hi] * frac
        cv = (
            np.asarray(last)[:, None, None, :] + k[None, None, :, None] * np.asarray(u_last)[:, None, None, :]
        )
        modes = cv + off
        positions = np.einsum("nk,nksd->nsd", probs, modes)
        return {"positions": positions, "modes": modes, "mode_probs": probs, "sigma": np.maximum(sig, 1e-6)}
