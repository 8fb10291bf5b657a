"""The learning rule: one hand-computed update, NumPy/numba equality, schedules, settings."""

import math

import numpy as np
import pytest

from roguesim.predictor import PredictorError, Track
from roguesim.predictor.learning import reference_update, train_numba, train_reference
from roguesim.predictor.train import TrainSettings, train_mnn, visit_chunks


def tiny_arrays():
    """One hidden neuron, a = 2 (the same network as the forward-step test)."""
    return dict(
        W_i=np.array([[0.5], [-0.25]]),
        F_i=np.array([[0.1], [0.2]]),
        W_h=np.array([[1.0, 0.5]]),
        F_h=np.array([[0.3, -0.2]]),
        alpha_i=np.array([0.5, 0.25]),
        alpha_h=np.array([0.5]),
        alpha_L=np.array([0.5, 1.0]),
        beta=np.array([0.5, 0.25]),
        a=2.0,
    )


def test_one_learning_update_matches_hand_computation():
    p = tiny_arrays()
    state = (
        np.array([1.0, 2.0]),
        np.array([0.0, 0.4]),
        np.array([0.2]),
        np.array([0.6]),
        np.array([0.4, -0.2]),
        np.array([0.2, 0.4]),
    )
    x, d = np.array([2.0, -4.0]), np.array([1.0, 0.5])
    eta, eta_m = 0.1, 0.2
    _, out, e_L = reference_update(*p.values(), state, x, d, eta, eta_m)

    # Forward (see test_predictor_mnn): v_i = (0.5, 0.8), v_h = 0.4, v_L = (0.3, -0.2), m = 2.21
    th = math.tanh(1.105)
    n_h = 2 * th
    n_L = np.array([n_h + 0.27, 0.5 * n_h - 0.13])
    e = n_L - d
    np.testing.assert_allclose(out, n_L, atol=1e-14)
    np.testing.assert_allclose(e_L, e, atol=1e-14)
    # Backward: e_h = g'(m) (W_h e_L) with g'(m) = 1 - tanh^2(m / a)
    e_h = (1 - th**2) * (1.0 * e[0] + 0.5 * e[1])
    np.testing.assert_allclose(p["W_h"], [[1.0 - eta * n_h * e[0], 0.5 - eta * n_h * e[1]]])
    np.testing.assert_allclose(p["F_h"], [[0.3 - eta * 0.4 * e[0], -0.2 - eta * 0.4 * e[1]]])
    np.testing.assert_allclose(p["W_i"], [[0.5 - eta * 2.0 * e_h], [-0.25 + eta * 4.0 * e_h]])
    np.testing.assert_allclose(p["F_i"], [[0.1 - eta * 0.5 * e_h], [0.2 - eta * 0.8 * e_h]])
    # alpha_h -= eta' (F_h e_L) (n_h(t-1) - v_h(t-1)) with the old F_h; likewise alpha_i.
    np.testing.assert_allclose(p["alpha_h"], [0.5 - eta_m * (0.3 * e[0] - 0.2 * e[1]) * (0.2 - 0.6)])
    np.testing.assert_allclose(
        p["alpha_i"],
        [
            np.clip(0.5 - eta_m * (0.1 * e_h) * (1.0 - 0.0), 0, 1),
            np.clip(0.25 - eta_m * (0.2 * e_h) * (2.0 - 0.4), 0, 1),
        ],
    )
    # alpha_L -= eta' (beta e_L)(n_L(t-1) - v_L(t-1)); the second is pushed above 1 and clipped.
    raw_alpha_L = np.array([0.5 - eta_m * 0.5 * e[0] * (0.4 - 0.2), 1.0 - eta_m * 0.25 * e[1] * (-0.2 - 0.4)])
    assert raw_alpha_L[1] > 1.0
    np.testing.assert_allclose(p["alpha_L"], np.clip(raw_alpha_L, 0, 1))
    np.testing.assert_allclose(
        p["beta"], np.clip([0.5 - eta_m * e[0] * 0.3, 0.25 - eta_m * e[1] * (-0.2)], 0, 1)
    )


def kernel_inputs(seed=0, hidden=6, n_tracks=4):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(15, 40, size=n_tracks).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    x = 1.0 + np.cumsum(rng.normal(scale=0.1, size=(int(lengths.sum()), 2)), axis=0)
    arrays = [
        rng.uniform(-0.3, 0.3, (2, hidden)),
        rng.uniform(-0.3, 0.3, (2, hidden)),
        rng.uniform(-0.3, 0.3, (hidden, 2)),
        rng.uniform(-0.3, 0.3, (hidden, 2)),
        np.full(2, 0.3),
        np.full(hidden, 0.4),
        np.full(2, 0.2),
        np.full(2, 0.5),
    ]
    return arrays, x, starts, lengths


@pytest.mark.parametrize("hidden, hw", [(6, np.ones(2)), (2, np.array([1.0, 0.3]))])
def test_numba_kernel_equals_numpy_reference(hidden, hw):
    arrays, x, starts, lengths = kernel_inputs(hidden=hidden)
    order = np.array([0, 1, 2, 3, 2, 0, 1, 3, 3, 0], dtype=np.int64)
    ref = [a.copy() for a in arrays]
    jit = [a.copy() for a in arrays]
    sse_ref, sse_jit = np.zeros(2), np.zeros(2)
    n_ref = train_reference(*ref, 1.7, x, starts, lengths, order, 4, 2e-2, 5e-2, hw, sse_ref)
    n_jit = train_numba(hidden)(*jit, 1.7, x, starts, lengths, order, 4, 2e-2, 5e-2, hw, sse_jit)
    assert n_ref == n_jit == int(sum(lengths[k] - 1 for k in order))
    moved = max(np.max(np.abs(a - b)) for a, b in zip(ref, arrays))
    assert moved > 1e-3  # the test exercises real learning, not a no-op
    for a, b in zip(ref, jit):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sse_jit, sse_ref, rtol=1e-12)


def make_tracks(n=5, length=40, seed=1):
    rng = np.random.default_rng(seed)
    tracks = []
    for i in range(n):
        speed = rng.uniform(1.0, 2.0)
        u = np.column_stack(
            [speed + 0.05 * np.sin(np.arange(length) / 3 + i), 0.02 * rng.normal(size=length)]
        )
        tracks.append(Track(f"t:veh={i}", np.cumsum(u, axis=0), 0.1, meta={"vehicle": f"v{i}"}))
    return tracks


@pytest.mark.parametrize("schedule", ["paper", "interleaved"])
def test_train_mnn_backends_agree(schedule):
    tracks = make_tracks()
    common = dict(epochs=3, schedule=schedule, eta=1e-2, eta_mem=1e-2, warmup=2, seed=5)
    a = train_mnn(tracks, TrainSettings(backend="numpy", **common), progress=False)
    b = train_mnn(tracks, TrainSettings(backend="numba", **common), progress=False)
    for name in ("W_i", "F_i", "W_h", "F_h", "alpha_i", "alpha_h", "alpha_L", "beta"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-12)
    assert a.settings["updates"] == b.settings["updates"] == 3 * 5 * 38
    assert b.settings["schedule"] == schedule and b.warmup == 2
    assert b.provenance["train_keys"] == [t.key for t in tracks]
    assert b.provenance["train_vehicles"] == [f"v{i}" for i in range(5)]


def test_training_lowers_the_one_step_error():
    tracks = make_tracks()
    short = train_mnn(tracks, TrainSettings(epochs=1, eta=1e-3, eta_mem=1e-3), progress=False)
    long = train_mnn(tracks, TrainSettings(epochs=300, eta=1e-3, eta_mem=1e-3), progress=False)
    assert long.settings["final_one_step_rmse"] < 0.5 * short.settings["final_one_step_rmse"]


def test_schedules_visit_orders():
    lengths = np.array([11, 21, 6])
    paper = np.concatenate(list(visit_chunks(3, lengths, 4, "paper", 0, chunk_updates=25)))
    np.testing.assert_array_equal(paper, [0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])
    inter = np.concatenate(list(visit_chunks(3, lengths, 4, "interleaved", 0, chunk_updates=50)))
    assert len(inter) == 12
    for epoch in inter.reshape(4, 3):
        assert sorted(epoch) == [0, 1, 2]
    again = np.concatenate(list(visit_chunks(3, lengths, 4, "interleaved", 0, chunk_updates=50)))
    np.testing.assert_array_equal(inter, again)


def test_divergence_is_reported():
    with pytest.raises(PredictorError, match="training diverged"):
        train_mnn(
            make_tracks(),
            TrainSettings(epochs=50, eta=50.0, eta_mem=0.0, activation_factor=1e6),
            progress=False,
        )


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("hidden", 0, "setting hidden: 0"),
        ("eta", -1.0, "setting eta: -1.0"),
        ("eta_mem", float("nan"), "setting eta_mem"),
        ("epochs", 0, "setting epochs: 0"),
        ("schedule", "random", "setting schedule: 'random', expected one of paper, interleaved"),
        ("normalise", "yes", "setting normalise"),
        ("activation_range", -2.0, "setting activation_range"),
        ("warmup", -1, "setting warmup"),
        ("backend", "gpu", "setting backend"),
    ],
)
def test_settings_refuse_bad_values(field, value, message):
    with pytest.raises(PredictorError, match=message):
        TrainSettings(**{field: value})


def test_training_data_refusals():
    with pytest.raises(PredictorError, match="no track has at least 3 samples"):
        train_mnn([Track("a", np.zeros((2, 2)), 0.1)], progress=False)
    mixed = [Track("a", np.cumsum(np.ones((9, 2)), 0), 0.1), Track("b", np.cumsum(np.ones((9, 2)), 0), 0.05)]
    with pytest.raises(PredictorError, match="different dt"):
        train_mnn(mixed, progress=False)
    with pytest.raises(PredictorError, match="cannot normalise"):
        train_mnn([Track("a", np.zeros((9, 2)), 0.1)], progress=False)


def test_paper_settings():
    s = TrainSettings.paper()
    assert (s.eta, s.eta_mem, s.epochs, s.schedule, s.normalise, s.hidden_error) == (
        4e-6,
        4e-6,
        100_000,
        "paper",
        "off",
        "normalised",
    )


def test_any_size_kernel_equals_its_reference_and_the_paper_rule():
    """The n-input, m-output rule: numba == NumPy, and with the paper's targets == the paper's kernel."""
    from roguesim.predictor.learning import paper_targets, train_reference_targets, train_targets_numba

    arrays, x, starts, lengths = kernel_inputs(hidden=4)
    order = np.array([0, 1, 2, 3, 2, 0], dtype=np.int64)
    y, has = paper_targets(x, starts, lengths)
    hw = np.array([1.0, 0.5])
    paper = [a.copy() for a in arrays]
    general = [a.copy() for a in arrays]
    sse_p, sse_g = np.zeros(2), np.zeros(2)
    train_reference(*paper, 1.7, x, starts, lengths, order, 3, 2e-2, 5e-2, hw, sse_p)
    train_targets_numba()(*general, 1.7, x, y, has, starts, lengths, order, 3, 2e-2, 5e-2, hw, sse_g)
    for a, b in zip(paper, general):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    # Five inputs, six outputs, arbitrary targets, some samples without a target.
    rng = np.random.default_rng(4)
    shapes = [(5, 3), (5, 3), (3, 6), (3, 6), (5,), (3,), (6,), (6,)]
    arrays = [rng.uniform(-0.3, 0.3, s) if i < 4 else np.full(s, 0.3) for i, s in enumerate(shapes)]
    x5, y6 = rng.normal(size=(60, 5)), rng.normal(size=(60, 6))
    has = rng.uniform(size=60) < 0.7
    starts5, lengths5 = np.array([0, 25], dtype=np.int64), np.array([25, 35], dtype=np.int64)
    order5 = np.array([1, 0, 1], dtype=np.int64)
    ref, jit = [a.copy() for a in arrays], [a.copy() for a in arrays]
    s_ref, s_jit = np.zeros(6), np.zeros(6)
    args = (x5, y6, has, starts5, lengths5, order5, 2, 1e-2, 5e-2, np.ones(6))
    n_ref = train_reference_targets(*ref, 2.0, *args, s_ref)
    n_jit = train_targets_numba()(*jit, 2.0, *args, s_jit)
    assert n_ref == n_jit == int(sum(has[starts5[k] : starts5[k] + lengths5[k]].sum() for k in order5))
    assert max(np.max(np.abs(a - b)) for a, b in zip(ref, arrays)) > 1e-3
    for a, b in zip(ref, jit):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_jit, s_ref, rtol=1e-11)


def test_a_paper_network_too_wide_for_its_unrolled_kernel_is_refused_before_compiling():
    from roguesim.predictor.train import MAX_UNROLLED_HIDDEN, TrainSettings

    with pytest.raises(
        PredictorError, match=r"setting hidden: 128, expected at most 32 .* use backend 'numpy'"
    ):
        TrainSettings(model="paper", hidden=128)
    assert TrainSettings(model="paper", hidden=MAX_UNROLLED_HIDDEN).hidden == 32
    assert TrainSettings(model="paper", hidden=128, backend="numpy").hidden == 128  # no unrolled kernel
    assert TrainSettings(model="horizon", hidden=128).hidden == 128  # its kernel is not unrolled
