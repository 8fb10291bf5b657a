"""Property-based: for any finite input in range, the MNN's outputs stay finite and its memory
coefficients stay in [0, 1] through forward steps, roll-outs, learning updates and online use."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from roguesim.envs.online import OnlinePredictor
from roguesim.predictor import MNNParams, PredictorError, Track, mnn_forecast, mnn_rollout, mnn_step
from roguesim.predictor.kernels import rollout_positions
from roguesim.predictor.learning import reference_update, train_numba, train_reference
from roguesim.predictor.train import TrainSettings, train_mnn

PROPS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
COEFFICIENTS = ("alpha_i", "alpha_h", "alpha_L", "beta")
WEIGHTS = ("W_i", "F_i", "W_h", "F_h")

unit = st.floats(0.0, 1.0)  # memory coefficients: the whole closed interval, ends included
weight = st.floats(-2.0, 2.0)
HIDDEN = st.integers(1, 8)


@st.composite
def networks(draw, hidden: st.SearchStrategy = HIDDEN) -> MNNParams:
    """A valid network (1-8 hidden neurons) with any weights, coefficients, range and scale in range."""
    H = draw(hidden)

    def arr(shape: tuple[int, ...], elements) -> np.ndarray:
        return draw(hnp.arrays(np.float64, shape, elements=elements))

    return MNNParams(
        W_i=arr((2, H), weight),
        F_i=arr((2, H), weight),
        W_h=arr((H, 2), weight),
        F_h=arr((H, 2), weight),
        alpha_i=arr((2,), unit),
        alpha_h=arr((H,), unit),
        alpha_L=arr((2,), unit),
        beta=arr((2,), unit),
        a=draw(st.floats(0.05, 50.0)),
        norm_scale=arr((2,), st.floats(0.05, 10.0)),
        dt=draw(st.sampled_from([0.05, 0.1])),
        settings={"warmup": draw(st.integers(0, 10))},
    )


def differences(n_vehicles: int, steps: int) -> st.SearchStrategy:
    """Observed position differences in metres: up to 5 m per step (180 km/h at 10 Hz), any sign."""
    return hnp.arrays(np.float64, (steps, n_vehicles, 2), elements=st.floats(-5.0, 5.0))


@pytest.mark.slow
@PROPS
@given(params=networks(), data=st.data())
def test_forward_steps_and_rollouts_stay_finite(params, data):
    n = data.draw(st.integers(1, 4))
    u = data.draw(differences(n, data.draw(st.integers(1, 40))))
    state = params.new_state(n)
    for step in u:
        out = mnn_step(params, state, step)
        assert np.all(np.isfinite(out))
    assert np.all(np.isfinite(state.data))
    before = state.data.copy()
    roll = mnn_rollout(params, state, 100)
    assert roll.shape == (n, 100, 2) and np.all(np.isfinite(roll))
    np.testing.assert_array_equal(state.data, before)  # the roll-out never touches the state
    # The compiled online kernel agrees and is finite too.
    pos = rollout_positions(params, state, np.zeros((n, 2)), 100, backend="numba")
    assert np.all(np.isfinite(pos))
    history = np.concatenate([np.zeros((1, n, 2)), np.cumsum(u, axis=0)], axis=0).transpose(1, 0, 2)
    if history.shape[1] >= 2:
        assert np.all(np.isfinite(mnn_forecast(params, history, 50)))


def _arrays(params: MNNParams) -> list[np.ndarray]:
    return [np.array(getattr(params, name)) for name in WEIGHTS + COEFFICIENTS]


def _check_learned(arrays: list[np.ndarray]) -> None:
    for name, arr in zip(WEIGHTS + COEFFICIENTS, arrays):
        assert np.all(np.isfinite(arr)), name
        if name in COEFFICIENTS:
            assert np.all((arr >= 0.0) & (arr <= 1.0)), (name, arr)


@PROPS
# The numba kernel is compiled once per hidden size (seconds each): the sizes other tests use.
@pytest.mark.slow
@given(
    params=networks(hidden=st.sampled_from([2, 6])),
    x=hnp.arrays(np.float64, (30, 2), elements=st.floats(-5.0, 5.0)),
    eta=st.floats(0.0, 5e-5),
    eta_mem=st.floats(0.0, 1.0),
    hidden_weight=hnp.arrays(np.float64, (2,), elements=st.floats(0.0, 1.0)),
)
def test_learning_updates_keep_coefficients_in_unit_interval(params, x, eta, eta_mem, hidden_weight):
    """The paper's rule, one update per sample (NumPy reference and numba kernel), on normalised input.

    "In range" includes the weight learning rate: plain gradient descent diverges once eta times the
    squared hidden activity passes about 2 (a property of the method, which train_mnn reports; see
    the next test), so eta stays at most 5e-5 (the default is 3e-5) for activations up to a = 50.
    """
    arrays = _arrays(params)
    H = params.hidden_size
    state = (np.zeros(2), np.zeros(2), np.zeros(H), np.zeros(H), np.zeros(2), np.zeros(2))
    for t in range(len(x) - 1):
        state, out, e_L = reference_update(
            *arrays, params.a, state, x[t], x[t + 1], eta, eta_mem, hidden_weight
        )
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(e_L))
        _check_learned(arrays)
    kernel_arrays = _arrays(params)
    starts, lengths = np.array([0], np.int64), np.array([len(x)], np.int64)
    order = np.zeros(3, np.int64)  # three passes over the track
    sse = np.zeros(2)
    updates = train_numba(H)(
        *kernel_arrays,
        params.a,
        np.ascontiguousarray(x),
        starts,
        lengths,
        order,
        params.warmup,
        eta,
        eta_mem,
        hidden_weight,
        sse,
    )
    assert updates == 3 * (len(x) - 1) and np.all(np.isfinite(sse))
    _check_learned(kernel_arrays)
    ref_arrays = _arrays(params)
    train_reference(
        *ref_arrays,
        params.a,
        x,
        starts,
        lengths,
        order,
        params.warmup,
        eta,
        eta_mem,
        hidden_weight,
        np.zeros(2),
    )
    _check_learned(ref_arrays)


@st.composite
def track_sets(draw) -> list[Track]:
    """2-5 vehicles, each a random walk of 10-60 samples at 10 Hz with differences up to 5 m."""
    tracks = []
    for i in range(draw(st.integers(2, 5))):
        steps = draw(hnp.arrays(np.float64, (draw(st.integers(9, 59)), 2), elements=st.floats(-5.0, 5.0)))
        steps[0] += 0.01  # not all zero: the per-axis RMS scale must exist
        positions = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
        tracks.append(Track(f"walk:veh={i}", positions, 0.1, meta={"vehicle": f"veh={i}"}))
    return tracks


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tracks=track_sets(),
    hidden=st.sampled_from([2, 6]),
    normalise=st.sampled_from(["off", "common", "axis"]),
    eta=st.floats(1e-6, 1e-4),
    eta_mem=st.floats(0.0, 0.5),
    seed=st.integers(0, 2**31),
)
def test_training_returns_valid_finite_weights(tracks, hidden, normalise, eta, eta_mem, seed):
    """train_mnn on in-range data and rates returns valid weights that forecast finitely."""
    params = train_mnn(
        tracks,
        TrainSettings(hidden=hidden, epochs=2, eta=eta, eta_mem=eta_mem, normalise=normalise, seed=seed),
        progress=False,
    )
    _check_learned(_arrays(params))
    history = np.stack([t.positions[:10] for t in tracks])
    assert np.all(np.isfinite(mnn_forecast(params, history, 50)))


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tracks=track_sets(), eta=st.floats(1e-4, 1e3), init_scale=st.floats(0.1, 5.0), factor=st.floats(1.0, 1e4)
)
def test_training_at_any_rate_never_returns_broken_weights(tracks, eta, init_scale, factor):
    """Out of range (rates up to 1000, wide init, near-linear tanh): either valid weights or a
    PredictorError saying training diverged; never NaN or coefficients outside [0, 1]."""
    try:
        params = train_mnn(
            tracks,
            TrainSettings(
                hidden=3, epochs=3, eta=eta, eta_mem=1.0, init_scale=init_scale, activation_factor=factor
            ),
            progress=False,
        )
    except PredictorError as exc:
        assert "training diverged" in str(exc) and "\n" not in str(exc)
    else:
        _check_learned(_arrays(params))


@pytest.mark.slow
@PROPS
@given(params=networks(), data=st.data())
def test_online_predictor_reports_finite_lookaheads(params, data):
    """Vehicles appearing and leaving, any in-range motion: every reported position is finite."""
    n_ids = data.draw(st.integers(1, 5))
    steps = data.draw(st.integers(1, 90))
    u = data.draw(differences(n_ids, steps))
    present = data.draw(hnp.arrays(bool, (steps, n_ids)))
    pred = OnlinePredictor(params, 0.05, horizon=2.0, history=0.5, backend="numba")
    positions = np.cumsum(u, axis=0) + np.array([100.0, 4.0])
    for k in range(steps):
        ids = np.flatnonzero(present[k]).astype(np.int64) + 1
        out = pred.observe(ids, positions[k, ids - 1], k * 0.05)
        assert out.positions.shape == (len(ids), 40, 2)
        assert np.all(np.isfinite(out.positions))
    acc = pred.accuracy()
    assert all(v is None or np.isfinite(v) for v in acc["mnn"] + acc["cv"])
