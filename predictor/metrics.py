"""Displacement metrics over windows (vectorised): field RMSE, the paper's RMSE, ADE, FDE."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.windows import steps_for

HORIZONS_S = (1.0, 2.0, 3.0, 4.0, 5.0)


def horizon_steps(dt: float, horizons_s: Sequence[float] = HORIZONS_S) -> np.ndarray:
    """Horizon k (in samples, 1-based) for each horizon in seconds."""
    return np.array([steps_for(h, dt, "horizon") for h in horizons_s], dtype=np.int64)


def _errors(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    if pred.shape != truth.shape or pred.ndim != 3 or pred.shape[2] != 2 or pred.shape[0] == 0:
        raise PredictorError(
            f"metrics: prediction {pred.shape} and truth {truth.shape} must both be (n >= 1, steps, 2)"
        )
    return np.sum((pred - truth) ** 2, axis=2)  # (n, steps) squared displacement


def rmse_at(pred: np.ndarray, truth: np.ndarray, steps: Sequence[int] | np.ndarray) -> np.ndarray:
    """Field convention: sqrt(mean over windows of ||p_hat(t_k) - p(t_k)||^2) at each step k."""
    sq = _errors(pred, truth)
    return np.sqrt(np.mean(sq[:, np.asarray(steps) - 1], axis=0))


def rmse_paper(pred: np.ndarray, truth: np.ndarray, steps: Sequence[int] | np.ndarray) -> np.ndarray:
    """The paper's formula: mean over windows of sqrt(mean over t <= t_k of ||p_hat - p||^2)."""
    sq = _errors(pred, truth)
    cum = np.cumsum(sq, axis=1)
    k = np.asarray(steps)
    return np.mean(np.sqrt(cum[:, k - 1] / k), axis=0)


def ade(pred: np.ndarray, truth: np.ndarray) -> float:
    """Average displacement error over every window and horizon step."""
    return float(np.mean(np.sqrt(_errors(pred, truth))))


def fde(pred: np.ndarray, truth: np.ndarray) -> float:
    """Final displacement error: mean over windows of the error at the last horizon step."""
    return float(np.mean(np.sqrt(_errors(pred, truth)[:, -1])))


def score(pred: np.ndarray, truth: np.ndarray, dt: float, horizons_s: Sequence[float] = HORIZONS_S) -> dict:
    """Every metric for one predictor: rmse and rmse_paper at each horizon, ade, fde (metres)."""
    steps = horizon_steps(dt, horizons_s)
    if steps.max() > np.asarray(pred).shape[1]:
        raise PredictorError(
            f"metrics: horizon {max(horizons_s):g} s needs {steps.max()} steps, "
            f"prediction has {np.asarray(pred).shape[1]}"
        )
    return {
        "rmse": rmse_at(pred, truth, steps).tolist(),
        "rmse_paper": rmse_paper(pred, truth, steps).tolist(),
        "ade": ade(pred, truth),
        "fde": fde(pred, truth),
    }


# Distribution metrics. A predictive distribution at each step is a mixture of K bivariate
# Gaussians with diagonal covariances: means `modes` (n, K, steps, 2), standard deviations
# `sigma` (same shape), weights `probs` (n, K); a single Gaussian is K = 1 with probs 1.


def min_ade(modes: np.ndarray, truth: np.ndarray) -> float:
    """Mean over windows of the smallest (over the K modes) average displacement over the horizon."""
    d = np.linalg.norm(np.asarray(modes) - np.asarray(truth)[:, None], axis=-1)  # (n, K, steps)
    return float(np.mean(np.min(np.mean(d, axis=2), axis=1)))


def min_fde(modes: np.ndarray, truth: np.ndarray) -> float:
    """Mean over windows of the smallest (over the K modes) displacement at the last step."""
    d = np.linalg.norm(np.asarray(modes)[:, :, -1] - np.asarray(truth)[:, None, -1], axis=-1)
    return float(np.mean(np.min(d, axis=1)))


def log_density(point: np.ndarray, modes: np.ndarray, sigma: np.ndarray, probs: np.ndarray) -> np.ndarray:
    """log of the mixture density at point (n, 2) of components modes/sigma (n, K, 2), probs (n, K)."""
    r = (point[:, None] - modes) / sigma
    comp = -0.5 * np.sum(r * r, axis=-1) - np.sum(np.log(sigma), axis=-1) - np.log(2.0 * np.pi)
    logw = np.log(np.maximum(probs, 1e-300)) + comp
    top = logw.max(axis=1)
    return top + np.log(np.sum(np.exp(logw - top[:, None]), axis=1))


def nll_at(modes, sigma, probs, truth, steps: Sequence[int] | np.ndarray) -> np.ndarray:
    """Mean negative log-likelihood (nats) of the true 2-D position at each step k (1-based)."""
    modes, sigma, truth = np.asarray(modes), np.asarray(sigma), np.asarray(truth)
    return np.array(
        [-np.mean(log_density(truth[:, k - 1], modes[:, :, k - 1], sigma[:, :, k - 1], probs)) for k in steps]
    )


def coverage_at(
    modes,
    sigma,
    probs,
    truth,
    steps: Sequence[int] | np.ndarray,
    levels=(0.5, 0.9),
    samples: int = 200,
    seed: int = 0,
) -> dict[str, list[float]]:
    """Share of windows whose true position lies in the predicted highest-density region of each level.

    The region of level p is {z: f(z) >= c_p} holding probability p. The truth is inside it when
    P(f(Z) > f(truth)) <= p; for one Gaussian that is the Mahalanobis test against the chi-square
    (2) quantile -2 ln(1 - p), exactly; for a mixture P is estimated from `samples` draws per
    window (seeded). Returns {"50": [...], "90": [...]} (one value per step).
    """
    modes, sigma, truth = np.asarray(modes), np.asarray(sigma), np.asarray(truth)
    probs = np.asarray(probs)
    n, K = probs.shape
    out: dict[str, list[float]] = {f"{round(100 * p)}": [] for p in levels}
    rng = np.random.default_rng(seed)
    for k in steps:
        mu, sg, tr = modes[:, :, k - 1], sigma[:, :, k - 1], truth[:, k - 1]
        if K == 1:
            d2 = np.sum(((tr - mu[:, 0]) / sg[:, 0]) ** 2, axis=1)
            for p in levels:
                out[f"{round(100 * p)}"].append(float(np.mean(d2 <= -2.0 * np.log(1.0 - p))))
            continue
        level = np.empty(n)
        f_true = log_density(tr, mu, sg, probs)
        for a in range(0, n, 2048):
            b = min(a + 2048, n)
            cum = np.cumsum(probs[a:b], axis=1)
            u = rng.random((b - a, samples))
            comp = np.minimum((u[:, :, None] > cum[:, None, :]).sum(axis=2), K - 1)  # (m, S)
            rows = np.arange(b - a)[:, None]
            z = mu[a:b][rows, comp] + sg[a:b][rows, comp] * rng.standard_normal((b - a, samples, 2))
            fz = np.stack(
                [log_density(z[:, s], mu[a:b], sg[a:b], probs[a:b]) for s in range(samples)], axis=1
            )
            level[a:b] = np.mean(fz > f_true[a:b, None], axis=1)
        for p in levels:
            out[f"{round(100 * p)}"].append(float(np.mean(level <= p)))
    return out


def distribution_score(
    modes, sigma, probs, truth, dt: float, horizons_s: Sequence[float] = HORIZONS_S, seed: int = 0
) -> dict:
    """min_ade, min_fde (with "modes": K), nll and coverage at each horizon for one predictor."""
    steps = horizon_steps(dt, horizons_s)
    return {
        "modes": int(np.asarray(probs).shape[1]),
        "min_ade": min_ade(modes, truth),
        "min_fde": min_fde(modes, truth),
        "nll": nll_at(modes, sigma, probs, truth, steps).tolist(),
        "coverage": coverage_at(modes, sigma, probs, truth, steps, seed=seed),
    }
