"""Traffic context of one frame: leaders, gaps, traffic ahead; zero without interaction."""

import numpy as np
import pytest

from roguesim.predictor import PredictorError
from roguesim.predictor.context import CONTEXT_NAMES, frame_context, frames_context, track_speeds


def test_known_frame():
    # Vehicle 0 in lane 1 at x=0, 20 m/s; own-lane vehicles ahead at 40 m (15 m/s) and 120 m;
    # left lane (0) at 10 m (25 m/s); right lane (2) at 60 m (beyond 50 m ahead); one behind.
    x = np.array([0.0, 40.0, 120.0, 10.0, 60.0, -30.0])
    lane = np.array([1, 1, 1, 0, 2, 1])
    vx = np.array([20.0, 15.0, 30.0, 25.0, 10.0, 22.0])
    c = dict(zip(CONTEXT_NAMES, frame_context(x, lane, vx, rows=[0])[0]))
    assert c["lead_dv"] == pytest.approx(-5.0)
    assert c["lead_inv_gap"] == pytest.approx(1 / 40)
    assert c["lead_closing"] == pytest.approx(-5.0 / 40)
    assert c["ahead_dv"] == pytest.approx(((15 - 20) + (25 - 20)) / 2)  # 40 m own lane, 10 m left
    assert c["left_dv"] == pytest.approx(5.0)
    assert c["right_dv"] == 0.0  # the right-lane vehicle is 60 m ahead


def test_alone_on_the_road_is_zero_and_gaps_have_a_floor():
    assert np.all(frame_context([5.0], [0], [30.0]) == 0.0)
    c = frame_context([0.0, 1.0], [0, 0], [20.0, 20.0], rows=[0], names=("lead_inv_gap",))
    assert c[0, 0] == pytest.approx(1 / 5.0)  # a 1 m centre-to-centre gap counts as 5 m


def test_many_frames_at_once_equal_frame_by_frame():
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 5, 60)
    x, lane, vx = rng.uniform(0, 200, 60), rng.integers(0, 3, 60), rng.uniform(10, 30, 60)
    together = frames_context(frame, x, lane, vx)
    for f in range(5):
        m = frame == f
        np.testing.assert_array_equal(together[m], frame_context(x[m], lane[m], vx[m]))


def test_track_speeds_and_unknown_names():
    x = np.array([0.0, 2.0, 5.0, 100.0, 101.0])
    v = track_speeds(x, 0.5, np.array([True, False, False, True, False]))
    np.testing.assert_allclose(v, [4.0, 4.0, 6.0, 2.0, 2.0])
    with pytest.raises(PredictorError, match="unknown context input 'gap'"):
        frame_context([0.0], [0], [1.0], names=("gap",))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_compiled_context_equals_numpy_bit_for_bit(seed: int) -> None:
    """backend "numba" == the NumPy reference to the bit: frames on both sides of NumPy's 8-wide and
    128-long summation blocks, ties in position and speed, any subset and order of the inputs."""
    rng = np.random.default_rng(seed)
    for n in (1, 2, 7, 8, 9, 16, 101, 127, 128, 129, 200, 257, 300, 1000, 4001):
        x = rng.uniform(0, rng.choice([60.0, 400.0, 3000.0]), n)
        if n % 2:
            x = np.round(x)  # equal positions: argmin's first minimum decides the leader
        lane = rng.integers(-1 if seed % 2 else 0, 4, n)  # any lane ids (-1: the loader's unknown)
        vx = np.round(rng.uniform(10, 35, n), int(rng.integers(0, 3)))
        rows = rng.choice(n, min(n, 25), replace=False)
        if n > 2:
            rows[0] = -1  # a negative row counts from the end, as in NumPy
        k = int(rng.integers(1, len(CONTEXT_NAMES) + 1))
        names = tuple(rng.permutation(CONTEXT_NAMES)[:k])
        ref = frame_context(x, lane, vx, rows, names)
        fast = frame_context(x, lane, vx, rows, names, backend="numba")
        assert ref.shape == fast.shape and ref.tobytes() == fast.tobytes(), (n, names)
    with pytest.raises(PredictorError, match="rows out of range"):
        frame_context([0.0, 1.0], [0, 0], [1.0, 1.0], rows=[2], backend="numba")
    with pytest.raises(PredictorError, match="backend"):
        frame_context([0.0], [0], [1.0], backend="fast")
