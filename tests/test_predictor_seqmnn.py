"""The sequence MNN: exact gradients, mode outputs, distribution metrics, weights format 3."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.features import FRAME_FEATURES, FeatureConfig
from roguesim.predictor.metrics import coverage_at, min_ade, min_fde, nll_at
from roguesim.predictor.seqmnn import (
    FitSettings,
    SeqMNN,
    fit,
    init_params,
    loss_and_grad,
    n_outputs,
)
from roguesim.predictor.weights_io import load_model, load_weights, save_model


def test_gradient_equals_finite_differences():
    rng = np.random.default_rng(1)
    B, T, F, H, K, J = 5, 4, 3, 4, 3, 2
    x = rng.normal(size=(B, T, F))
    y = rng.normal(size=(B, J, 2))
    p = init_params(F, H, n_outputs(K, J), 0)
    for name in p:  # away from the initial symmetric point
        p[name] = p[name] + rng.normal(scale=0.3, size=p[name].shape)
    _, grad, _ = loss_and_grad(p, x, y, K, 0.7)
    for name in p:
        num = np.zeros_like(p[name])
        for i in np.ndindex(p[name].shape):
            old = p[name][i]
            p[name][i] = old + 1e-6
            up = loss_and_grad(p, x, y, K, 0.7)[0]
            p[name][i] = old - 1e-6
            down = loss_and_grad(p, x, y, K, 0.7)[0]
            p[name][i] = old
            num[i] = (up - down) / 2e-6
        assert np.max(np.abs(num - grad[name])) <= 1e-6 * max(np.max(np.abs(num)), 1e-3), name


def small_model(modes: int = 3, hidden: int = 5, seed: int = 0) -> SeqMNN:
    F = len(FRAME_FEATURES)
    knots = (2, 4, 6)
    rng = np.random.default_rng(seed)
    p = init_params(F, hidden, n_outputs(modes, len(knots)), seed)
    p["b_o"] = rng.normal(size=p["b_o"].shape)
    return SeqMNN(
        params=p,
        x_mean=np.zeros(F),
        x_scale=np.ones(F),
        y_scale=np.full((len(knots), 2), 0.5),
        knots=knots,
        modes=modes,
        dt=0.1,
        features=FeatureConfig(),
    )


def test_mode_outputs_shapes_and_probabilities():
    model = small_model()
    rng = np.random.default_rng(2)
    n, T, steps = 7, FeatureConfig().seq_steps, 6
    seq = rng.normal(size=(n, T, len(FRAME_FEATURES)))
    last, u = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    out = model.predict(seq, last, u, steps)
    assert out["modes"].shape == (n, 3, steps, 2)
    assert out["sigma"].shape == (n, 3, steps, 2) and np.all(out["sigma"] > 0)
    assert out["mode_probs"].shape == (n, 3)
    np.testing.assert_allclose(out["mode_probs"].sum(axis=1), 1.0, atol=1e-12)
    # The returned path is the probability-weighted mean of the modes.
    mean = np.einsum("nk,nksd->nsd", out["mode_probs"], out["modes"])
    np.testing.assert_allclose(out["positions"], mean, atol=1e-12)


def test_fit_lowers_validation_loss_and_keeps_the_best_epoch():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 4, 3))
    y = np.stack([x[:, -1, :2] * 0.8, x[:, -1, 1:] * -0.5], axis=1)  # (400, 2 knots, 2)
    res = fit(x[:300], y[:300], x[300:], y[300:], FitSettings(hidden=8, modes=2, max_epochs=15, batch=32))
    losses = [row["val_loss"] for row in res.trace]
    assert res.val_loss == min(losses) < losses[0]
    assert res.trace[res.best_epoch - 1]["val_loss"] == res.val_loss


def test_min_ade_fde_on_known_arrays():
    truth = np.zeros((2, 3, 2))
    modes = np.zeros((2, 2, 3, 2))
    modes[0, 0] = 3.0 / np.sqrt(2)  # distance 3 at every step
    modes[0, 1, :, 0] = [1.0, 1.0, 4.0]  # distances 1, 1, 4
    modes[1, 0, :, 1] = 2.0  # distances 2, 2, 2
    modes[1, 1, :, 1] = [0.0, 0.0, 5.0]
    # Window 0: ADEs 3 and 2 -> 2; window 1: ADEs 2 and 5/3 -> 5/3.
    assert min_ade(modes, truth) == pytest.approx((2.0 + 5.0 / 3.0) / 2)
    # FDE: window 0 min(3, 4) = 3; window 1 min(2, 5) = 2.
    assert min_fde(modes, truth) == pytest.approx(2.5)


def test_nll_of_a_known_gaussian():
    # Unit isotropic Gaussian at the origin, truth at (1, 0): -log N = log(2 pi) + 1/2.
    modes = np.zeros((1, 1, 1, 2))
    sigma = np.ones((1, 1, 1, 2))
    truth = np.array([[[1.0, 0.0]]])
    assert nll_at(modes, sigma, np.ones((1, 1)), truth, [1])[0] == pytest.approx(np.log(2 * np.pi) + 0.5)
    # sigma 2 on both axes: log(2 pi) + 2 log 2 + 1/8.
    assert nll_at(modes, 2 * sigma, np.ones((1, 1)), truth, [1])[0] == pytest.approx(
        np.log(2 * np.pi) + 2 * np.log(2.0) + 0.125
    )
    # Two equal modes at the same place: the same density.
    two = np.zeros((1, 2, 1, 2))
    assert nll_at(two, np.ones((1, 2, 1, 2)), np.full((1, 2), 0.5), truth, [1])[0] == pytest.approx(
        np.log(2 * np.pi) + 0.5
    )


def test_coverage_of_calibrated_gaussians_and_mixtures():
    rng = np.random.default_rng(5)
    n = 4000
    truth = rng.normal(size=(n, 1, 2)) * [2.0, 0.5]
    sigma1 = np.broadcast_to(np.array([2.0, 0.5]), (n, 1, 1, 2))
    cov = coverage_at(np.zeros((n, 1, 1, 2)), sigma1, np.ones((n, 1)), truth, [1])
    assert cov["50"][0] == pytest.approx(0.5, abs=0.03)
    assert cov["90"][0] == pytest.approx(0.9, abs=0.02)
    # The same Gaussian split into two identical modes: the Monte-Carlo path agrees.
    two = np.zeros((n, 2, 1, 2))
    cov2 = coverage_at(
        two, np.broadcast_to(sigma1, (n, 2, 1, 2)), np.full((n, 2), 0.5), truth, [1], samples=300
    )
    assert cov2["90"][0] == pytest.approx(0.9, abs=0.03)
    # Far too narrow a spread covers almost nothing.
    narrow = coverage_at(np.zeros((n, 1, 1, 2)), sigma1 * 0.05, np.ones((n, 1)), truth, [1])
    assert narrow["90"][0] < 0.05


def test_weights_format_3_round_trip(tmp_path):
    model = small_model()
    path = save_model(model, tmp_path / "seq.npz")
    back = load_model(path)
    assert isinstance(back, SeqMNN) and back.modes == 3 and back.knots == (2, 4, 6)
    for name, arr in model.params.items():
        np.testing.assert_array_equal(back.params[name], arr)
    # The paper/horizon reader refuses version 3 in one line naming the version.
    with pytest.raises(PredictorError, match=r"format version 3 holds the sequence MNN") as err:
        load_weights(path)
    assert "\n" not in str(err.value)


def rewrite_meta(path, out, change) -> None:
    with np.load(path, allow_pickle=False) as npz:
        entries = {k: npz[k] for k in npz.files}
    meta = json.loads(str(entries["meta"].item()))
    change(meta, entries)
    entries["meta"] = np.array(json.dumps(meta))
    np.savez(out, **entries)


def test_feature_set_mismatch_refused_in_one_line(tmp_path):
    path = save_model(small_model(), tmp_path / "seq.npz")

    def older(meta, entries):
        meta["features"]["feature_set"] = "seq-v0"
        meta["features"]["names"] = meta["features"]["names"][:-1]

    rewrite_meta(path, tmp_path / "old.npz", older)
    with pytest.raises(PredictorError, match=r"feature set 'seq-v0' \(44 features\) does not match") as err:
        load_model(tmp_path / "old.npz")
    assert "\n" not in str(err.value) and "old.npz" in str(err.value)


def test_unknown_format_version_refused_in_one_line(tmp_path):
    path = save_model(small_model(), tmp_path / "seq.npz")

    def newer(meta, entries):
        entries["format_version"] = np.array(7, dtype=np.int64)

    rewrite_meta(path, tmp_path / "v7.npz", newer)
    with pytest.raises(PredictorError, match=r"format version 7 is not supported") as err:
        load_model(tmp_path / "v7.npz")
    assert "\n" not in str(err.value)
    assert zipfile.is_zipfile(tmp_path / "v7.npz")


def test_older_format_weights_still_load_through_load_model():
    params = load_model("synthetic")  # the packaged horizon network, format version 2
    assert params.kind == "horizon"
    assert load_model("ngsim-paper").kind == "paper"


def test_spread_calibration_recovers_a_known_factor():
    from roguesim.predictor.seqtrain import calibrate_spread

    model = small_model(modes=1)
    for name in ("W_h", "F_h", "b_o"):  # zero offsets, unit log-spread: sigma = y_scale = 0.5 m
        model.params[name][:] = 0.0
    rng = np.random.default_rng(3)
    n = 3000
    seq = rng.normal(size=(n, FeatureConfig().seq_steps, len(FRAME_FEATURES)))
    y = rng.normal(size=(n, 3, 2)) * np.array([1.0, 0.25])  # twice / half the predicted 0.5 m
    scale = calibrate_spread(model, seq, y)
    np.testing.assert_allclose(scale[:, 0], 2.0, rtol=0.1)
    np.testing.assert_allclose(scale[:, 1], 0.5, rtol=0.1)
