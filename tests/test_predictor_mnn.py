"""The MNN forward step, roll-out and state handling, checked against hand-computed values."""

import math

import numpy as np
import pytest

from roguesim.predictor import MNNParams, MNNState, PredictorError, mnn_rollout, mnn_step
from roguesim.predictor.mnn import mnn_forecast, mnn_prime


def tiny_params(scale=(1.0, 1.0)) -> MNNParams:
    """One hidden neuron, a = 2, values chosen so every term of the forward pass is visible."""
    return MNNParams(
        W_i=[[0.5], [-0.25]],
        F_i=[[0.1], [0.2]],
        W_h=[[1.0, 0.5]],
        F_h=[[0.3, -0.2]],
        alpha_i=[0.5, 0.25],
        alpha_h=[0.5],
        alpha_L=[0.5, 1.0],
        beta=[0.5, 0.25],
        a=2.0,
        norm_scale=scale,
        dt=0.1,
    )


def tiny_state() -> MNNState:
    # Row layout [n_i(2), v_i(2), n_h(1), v_h(1), n_L(2), v_L(2)].
    return MNNState(np.array([[1.0, 2.0, 0.0, 0.4, 0.2, 0.6, 0.4, -0.2, 0.2, 0.4]]))


def test_forward_step_matches_hand_computation():
    params, state = tiny_params(), tiny_state()
    out = mnn_step(params, state, np.array([[2.0, -4.0]]))
    # v_i = (0.5*1 + 0.5*0, 0.25*2 + 0.75*0.4) = (0.5, 0.8); v_h = 0.5*0.2 + 0.5*0.6 = 0.4;
    # v_L = (0.5*0.4 + 0.5*0.2, 1.0*(-0.2) + 0*0.4) = (0.3, -0.2)
    # m_h = 0.5*2 - 0.25*(-4) + 0.1*0.5 + 0.2*0.8 = 2.21; n_h = 2 tanh(2.21 / 2)
    n_h = 2.0 * math.tanh(1.105)
    expected = [n_h * 1.0 + 0.3 * 0.4 + 0.5 * 0.3, n_h * 0.5 - 0.2 * 0.4 + 0.25 * (-0.2)]
    np.testing.assert_allclose(out, [expected], rtol=0, atol=1e-14)
    np.testing.assert_allclose(state.n_i, [[2.0, -4.0]], atol=0)
    np.testing.assert_allclose(state.v_i, [[0.5, 0.8]], atol=1e-15)
    np.testing.assert_allclose(state.n_h, [[n_h]], atol=1e-15)
    np.testing.assert_allclose(state.v_h, [[0.4]], atol=1e-15)
    np.testing.assert_allclose(state.n_L, [expected], atol=1e-14)
    np.testing.assert_allclose(state.v_L, [[0.3, -0.2]], atol=1e-15)


def test_normalisation_is_applied_inside_the_step():
    plain = mnn_step(tiny_params(), tiny_state(), np.array([[2.0, -4.0]]))
    state = MNNState(tiny_state().data)  # same normalised state
    scaled = mnn_step(tiny_params(scale=(3.0, 0.5)), state, np.array([[6.0, -2.0]]))
    np.testing.assert_allclose(scaled, plain * [3.0, 0.5], atol=1e-13)


def random_params(seed=0, hidden=6) -> MNNParams:
    rng = np.random.default_rng(seed)
    base = MNNParams.initial(hidden, a=3.0, seed=seed, init_scale=0.4, norm_scale=(1.5, 0.2))
    return base.replace(
        alpha_i=rng.uniform(0, 1, 2),
        alpha_h=rng.uniform(0, 1, hidden),
        alpha_L=rng.uniform(0, 1, 2),
        beta=rng.uniform(0, 1, 2),
    )


def test_rollout_does_not_touch_state_and_equals_fed_back_steps():
    params = random_params()
    rng = np.random.default_rng(1)
    state = params.new_state(4)
    for _ in range(7):
        mnn_step(params, state, rng.normal(size=(4, 2)))
    before = state.data.copy()
    ahead = mnn_rollout(params, state, 12)
    np.testing.assert_array_equal(state.data, before)
    # The same thing done by hand on a copy: element 0 is the last prediction, then feed back.
    copy = state.copy()
    expected = [params.denormalise(copy.n_L)]
    for _ in range(11):
        expected.append(mnn_step(params, copy, expected[-1]))
    np.testing.assert_allclose(ahead, np.stack(expected, axis=1), rtol=1e-12, atol=1e-12)
    # And the running state carries on exactly as if no roll-out had happened.
    u = rng.normal(size=(4, 2))
    twin = MNNState(before.copy())
    np.testing.assert_array_equal(mnn_step(params, state, u), mnn_step(params, twin, u))


def test_vehicles_are_independent_rows():
    params = random_params(2)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(5, 3, 2))
    batch = params.new_state(3)
    singles = [params.new_state(1) for _ in range(3)]
    for t in range(5):
        out = mnn_step(params, batch, u[t])
        for i in range(3):
            np.testing.assert_allclose(out[i], mnn_step(params, singles[i], u[t, i : i + 1])[0], atol=1e-14)


def test_take_and_concat():
    params = random_params()
    state = params.new_state(3)
    mnn_step(params, state, np.arange(6.0).reshape(3, 2))
    picked = state.take([2, 0])
    np.testing.assert_array_equal(picked.data, state.data[[2, 0]])
    picked.data[0, 0] = 99.0
    assert state.data[2, 0] != 99.0  # take copies
    joined = MNNState.concat([state.take([1]), picked])
    assert len(joined) == 3 and joined.data[1, 0] == 99.0
    assert len(state.take(np.array([True, False, True]))) == 2
    with pytest.raises(PredictorError, match="different sizes"):
        MNNState.concat([state, random_params(hidden=3).new_state(1)])
    with pytest.raises(PredictorError, match="no states"):
        MNNState.concat([])


def test_new_state_is_the_zero_input_fixed_point():
    params = random_params()
    state = params.new_state(2)
    np.testing.assert_array_equal(state.data, 0.0)
    assert state.data.shape == (2, params.state_size)
    mnn_step(params, state, np.zeros((2, 2)))
    np.testing.assert_array_equal(state.data, 0.0)


def test_forecast_follows_the_prediction_procedure():
    params = random_params().replace(settings={"warmup": 3})
    rng = np.random.default_rng(4)
    history = np.cumsum(rng.normal(size=(2, 6, 2)), axis=1)
    du = np.diff(history, axis=1)
    state = params.new_state(2)
    mnn_prime(params, state, du[:, 0])
    for t in range(du.shape[1]):
        mnn_step(params, state, du[:, t])
    expected = history[:, -1:] + np.cumsum(mnn_rollout(params, state, 8), axis=1)
    np.testing.assert_allclose(mnn_forecast(params, history, 8), expected, atol=1e-12)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"W_h": np.zeros((5, 2))}, "parameter W_h: shape"),
        ({"alpha_h": np.full(6, 1.5)}, "alpha_h: value 1.5 outside"),
        ({"beta": np.array([-0.1, 0.0])}, "beta: value -0.1 outside"),
        ({"F_i": np.full((2, 6), np.nan)}, "F_i: contains a non-finite"),
        ({"a": 0.0}, "parameter a: 0.0"),
        ({"dt": -1.0}, "parameter dt"),
        ({"norm_scale": np.array([1.0, 0.0])}, "norm_scale"),
    ],
)
def test_params_refuse_bad_values(change, message):
    with pytest.raises(PredictorError, match=message):
        random_params().replace(**change)


def test_step_refuses_wrong_shapes():
    params = random_params()
    with pytest.raises(PredictorError, match=r"u has shape \(3, 2\), expected \(2, 2\)"):
        mnn_step(params, params.new_state(2), np.zeros((3, 2)))
    with pytest.raises(PredictorError, match="hidden size 3, network has 6"):
        mnn_rollout(params, random_params(hidden=3).new_state(1), 5)


def test_compiled_rollout_equals_the_numpy_reference():
    """predictor.kernels' one compiled roll-out == mnn_rollout summed into positions."""
    from roguesim.predictor.kernels import rollout_positions

    params = random_params(seed=5, hidden=5)
    rng = np.random.default_rng(2)
    state = params.new_state(7)
    for _ in range(9):
        mnn_step(params, state, rng.normal(size=(7, 2)))
    origin = rng.normal(size=(7, 2)) * 100
    before = state.data.copy()
    fast = rollout_positions(params, state, origin, 60, "numba")
    ref = origin[:, None] + np.concatenate(
        [np.zeros((7, 1, 2)), np.cumsum(mnn_rollout(params, state, 60), 1)], 1
    )
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(state.data, before)


@pytest.mark.parametrize("n", [0, 1, 2, 7, 20])
def test_step_rows_and_horizon_positions_equal_the_numpy_reference_bit_for_bit(n):
    """predictor.kernels.mnn_step_rows (the step on rows of a state table) and horizon_positions
    equal their NumPy references to the bit, for the paper and the horizon network."""
    from roguesim.predictor.kernels import horizon_positions, mnn_step_rows

    rng = np.random.default_rng(n)
    horizon = MNNParams.initial(
        5, 3.0, seed=1, init_scale=0.4, inputs=("dx", "dy", "lead_dv"), horizon=(2, 4, 6, 8, 10)
    ).replace(
        norm_scale=(1.5, 0.2, 2.0),
        alpha_i=rng.uniform(0.05, 0.6, 3),
        alpha_h=rng.uniform(0.05, 0.6, 5),
        alpha_L=rng.uniform(0.05, 0.6, 10),
        beta=rng.uniform(0.0, 0.5, 10),
        out_scale=rng.uniform(0.5, 2.0, 10),
    )
    for params in (random_params(seed=5, hidden=5), horizon):
        table = rng.normal(size=(30, params.state_size))
        flat = rng.choice(30, n, replace=False)
        fast, ref = table.copy(), table.copy()
        for _ in range(4):
            u = rng.normal(size=(n, params.n_inputs)) * 3
            mnn_step_rows(params, fast, flat, u)
            mnn_step_rows(params, ref, flat, u, backend="numpy")
            assert fast.tobytes() == ref.tobytes()
        if params.kind == "horizon":
            u_last, origin = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)) * 100
            for steps in (10, 7):
                a = horizon_positions(params, fast, flat, u_last, origin, steps)
                b = horizon_positions(params, fast, flat, u_last, origin, steps, backend="numpy")
                assert a.shape == (n, steps + 1, 2) and a.tobytes() == b.tobytes()
    with pytest.raises(PredictorError, match="out of range"):
        mnn_step_rows(horizon, np.zeros((3, horizon.state_size)), np.array([3]), np.zeros((1, 3)))
    with pytest.raises(PredictorError, match="u has shape"):
        mnn_step_rows(horizon, np.zeros((3, horizon.state_size)), np.array([0]), np.zeros((1, 2)))
