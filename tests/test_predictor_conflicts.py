"""roguesim.predictor.conflicts and conflict_scoring: predicted conflicts and how warnings score."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.predictor.conflict_scoring import following_conflicts, score_warnings
from roguesim.predictor.conflicts import (
    Conflicts,
    boxes_overlap,
    constant_velocity_paths,
    first_conflicts,
    first_conflicts_with_cv,
    lookahead_conflicts,
    path_headings,
)
from roguesim.predictor.errors import PredictorError

CAR = np.array([[5.0, 2.0]])
TIMES = np.arange(1, 101) * 0.05  # 5 s at 20 Hz


def test_boxes_overlap_aligned_and_turned() -> None:
    half = np.array([2.0, 1.0])
    zero = np.zeros(2)
    assert boxes_overlap(zero, 0.0, half, np.array([3.9, 0.0]), 0.0, half)
    assert not boxes_overlap(zero, 0.0, half, np.array([4.1, 0.0]), 0.0, half)
    # A car turned across the road: its 2 m half-length now reaches sideways.
    assert boxes_overlap(zero, 0.0, half, np.array([0.0, 2.9]), np.pi / 2, half)
    assert not boxes_overlap(zero, 0.0, half, np.array([0.0, 3.1]), np.pi / 2, half)
    # Side by side on a diagonal: the axis-aligned bounds overlap, the bodies are 0.2 m apart.
    beside = 2.2 * np.array([-np.sin(np.pi / 4), np.cos(np.pi / 4)])
    assert not boxes_overlap(zero, np.pi / 4, half, beside, np.pi / 4, half)
    assert boxes_overlap(zero, np.pi / 4, half, 0.9 * beside, np.pi / 4, half)


def test_closing_on_a_standing_car_conflicts_when_the_gap_falls_below_the_margin() -> None:
    a = constant_velocity_paths(np.array([[0.0, 0.0]]), np.array([[20.0, 0.0]]), TIMES)
    b = constant_velocity_paths(np.array([[50.5, 0.0]]), np.zeros((1, 2)), TIMES)
    found = first_conflicts(a, np.zeros(1), CAR, b, np.zeros(1), CAR, TIMES, margin=1.0)
    # Bumper gap 45.5 m; below 1 m once 20 t > 44.5, i.e. first at t = 2.25 s on the 0.05 s grid.
    assert len(found) == 1
    assert found.a.tolist() == [0] and found.b.tolist() == [0]
    assert found.time[0] == pytest.approx(2.25)
    np.testing.assert_allclose(found.point[0], [(45.0 + 50.5) / 2, 0.0])
    # Without a margin the bodies must touch: 20 t >= 45.5, first at t = 2.3 s.
    touching = first_conflicts(a, np.zeros(1), CAR, b, np.zeros(1), CAR, TIMES, margin=0.0)
    assert touching.time[0] == pytest.approx(2.3)


def test_neighbours_passing_in_the_next_lane_do_not_conflict() -> None:
    a = constant_velocity_paths(np.array([[0.0, 0.0]]), np.array([[30.0, 0.0]]), TIMES)
    b = constant_velocity_paths(np.array([[20.0, 4.0]]), np.array([[20.0, 0.0]]), TIMES)
    assert len(first_conflicts(a, np.zeros(1), CAR, b, np.zeros(1), CAR, TIMES)) == 0


def test_a_cut_in_is_found_at_its_first_overlap_and_self_pairs_can_be_excluded() -> None:
    # A rogue 0.5 m (bumper to bumper) behind, one lane over, moves into the lane of b at 2 m/s;
    # both drive at 25 m/s.
    rogue = np.array([[-5.5, 4.0]]) + np.stack([25.0 * TIMES, -2.0 * TIMES], axis=1)[None]
    b = constant_velocity_paths(np.array([[0.0, 0.0]]), np.array([[25.0, 0.0]]), TIMES)
    heads = path_headings(rogue, np.array([[-5.5, 4.0]]), np.zeros(1))
    found = first_conflicts(rogue, heads, CAR, b, np.zeros(1), CAR, TIMES, margin=1.0)
    assert len(found) == 1 and 0.5 < found.time[0] < 2.0
    both = np.concatenate([rogue, b])
    dims = np.concatenate([CAR, CAR])
    same = first_conflicts(
        both, np.zeros(2), dims, both, np.zeros(2), dims, TIMES, exclude=np.eye(2, dtype=bool)
    )
    assert sorted(zip(same.a.tolist(), same.b.tolist())) == [(0, 1), (1, 0)]


def test_path_headings_follow_the_path_and_hold_while_standing() -> None:
    paths = np.array([[[1.0, 0.0], [1.0, 1.0], [1.0, 1.0]]])
    heads = path_headings(paths, np.zeros((1, 2)), np.array([0.3]))
    np.testing.assert_allclose(heads, [[0.0, np.pi / 2, np.pi / 2]])
    standing = path_headings(np.zeros((1, 3, 2)), np.zeros((1, 2)), np.array([0.3]))
    np.testing.assert_allclose(standing, 0.3)


def test_bad_shapes_name_the_input() -> None:
    with pytest.raises(PredictorError, match="b_dims has shape"):
        first_conflicts(
            np.zeros((1, 3, 2)), np.zeros(1), CAR, np.zeros((2, 3, 2)), np.zeros(2), CAR, TIMES[:3]
        )
    with pytest.raises(PredictorError, match="non-finite"):
        first_conflicts(
            np.full((1, 3, 2), np.nan), np.zeros(1), CAR, np.zeros((1, 3, 2)), np.zeros(1), CAR, TIMES[:3]
        )


def test_following_conflicts_by_gap_and_time_to_collision() -> None:
    x = np.array([0.0, 10.0, 100.0, 105.5])
    speed = np.array([30.0, 20.0, 20.0, 20.0])
    length = np.full(4, 5.0)
    leader = np.array([1, -1, 3, -1])
    f, lead, ttc = following_conflicts(x, speed, length, leader)
    # Row 0: gap 5 m closing at 10 m/s, TTC 0.5 s. Row 2: gap 0.5 m at equal speeds.
    assert f.tolist() == [0, 2] and lead.tolist() == [1, 3]
    assert ttc[0] == pytest.approx(0.5) and np.isinf(ttc[1])


def test_score_warnings_recall_lead_and_false_alarms() -> None:
    real_t = np.array([10.0, 10.05, 30.0])
    real_a, real_b = np.array([1, 1, 5]), np.array([2, 2, 6])
    warn_t = np.concatenate([np.arange(7.5, 10.01, 0.05), [20.0], [29.5]])
    warn_a = np.concatenate([np.full(51, 2), [3], [6]])
    warn_b = np.concatenate([np.full(51, 1), [4], [5]])
    out = score_warnings(real_t, real_a, real_b, warn_t, warn_a, warn_b, minutes=1.0)
    assert out["events"] == 2
    assert out["recall"] == {"1s": 0.5, "2s": 0.5}
    assert out["median_lead_s"] == pytest.approx((2.5 + 0.5) / 2)
    assert out["false_alarms_per_min"] == 1.0  # the (3, 4) warning at 20 s
    assert out["alarms"] == 3
    none = score_warnings(real_t, real_a, real_b, np.zeros(0), np.zeros(0), np.zeros(0), minutes=2.0)
    assert none["recall"] == {"1s": 0.0, "2s": 0.0} and none["median_lead_s"] is None
    assert none["false_alarms_per_min"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(8))
def test_compiled_loop_agrees_with_the_reference_on_busy_random_scenes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m = 101
    pos = np.stack([rng.uniform(0, 500, m), rng.integers(0, 4, m) * 4.0 + rng.normal(0, 0.5, m)], axis=1)
    vel = np.stack([rng.uniform(15, 35, m), rng.normal(0, 0.5, m)], axis=1)
    dims = np.stack([rng.uniform(4, 16, m), rng.uniform(1.8, 2.6, m)], axis=1)
    heads = rng.normal(0, 0.05, m)
    others = constant_velocity_paths(pos, vel, TIMES)
    rogues = rng.choice(m, 20, replace=False)
    looks = others[rogues] + np.cumsum(rng.normal(0, 0.5, (20, 100, 2)), axis=1) * 0.1
    exclude = rogues[:, None] == np.arange(m)[None]
    heads_a = path_headings(looks, pos[rogues], heads[rogues])
    args = (looks, heads_a, dims[rogues], others, heads, dims, TIMES)
    ref = first_conflicts(*args, exclude=exclude)
    assert len(ref) > 0
    assert not np.any(exclude[ref.a, ref.b])
    # Against vehicles at constant velocity, without building their paths: the same answers.
    cv = first_conflicts_with_cv(looks, heads_a, dims[rogues], pos, vel, heads, dims, TIMES, exclude=exclude)
    assert cv.a.size == ref.a.size
    same = first_conflicts_with_cv(
        looks, heads_a, dims[rogues], pos, vel, heads, dims, TIMES, exclude=exclude, backend="numpy"
    )
    np.testing.assert_array_equal(same.time, ref.time)
    np.testing.assert_array_equal(cv.a, ref.a)
    np.testing.assert_array_equal(cv.b, ref.b)
    np.testing.assert_array_equal(cv.time, ref.time)
    np.testing.assert_allclose(cv.point, ref.point)


def _live_scene(rng: np.random.Generator, m: int, n: int, K: int) -> tuple:
    """A random scene for lookahead_conflicts: lanes, speeds, turned and standing vehicles, look-aheads
    that wander off constant velocity or stand still, rows not on the road (own -1) or not used."""
    times = np.arange(1, K + 1) * 0.05
    pos = np.stack([rng.uniform(0, 300, m), rng.integers(0, 4, m) * 4.0 + rng.normal(0, 0.5, m)], axis=1)
    speed = rng.uniform(-2, 35, m) * (rng.random(m) > 0.15)
    heads = rng.normal(0, 0.1, m) + rng.choice([0.0, 0.0, 0.0, np.pi / 2, np.pi], m)
    vel = np.stack([speed * np.cos(heads), speed * np.sin(heads)], axis=1)
    dims = np.stack([rng.uniform(3, 16, m), rng.uniform(1.6, 2.6, m)], axis=1)
    n = min(n, m)
    own = rng.choice(m, n, replace=False)
    own[rng.random(n) < 0.15] = -1
    use = rng.random(n) < 0.9
    start = pos[np.maximum(own, 0)]
    looks = constant_velocity_paths(start, vel[np.maximum(own, 0)], times)
    looks += np.cumsum(rng.normal(0, 0.4, (n, K, 2)), axis=1) * rng.choice([0.0, 0.1, 1.0], (n, 1, 1))
    stand = rng.random(n) < 0.2  # barely moving: headings held, steps around min_step
    looks[stand] = start[stand][:, None] + np.cumsum(
        rng.choice([0.0, 0.049, 0.05, 0.051], (stand.sum(), K, 1)), 1
    )
    return looks, use, own, pos, vel, heads, dims, times


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_lookahead_conflicts_compiled_equals_the_references_bit_for_bit(seed: int) -> None:
    """The live search == path_headings + first_conflicts_with_cv, NumPy reference and compiled loop
    alike, to the bit (pairs, times, places), with or without a margin."""
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(12):
        scene = _live_scene(
            rng, int(rng.integers(2, 120)), int(rng.integers(1, 21)), int(rng.choice([1, 7, 100]))
        )
        looks, use, own, pos, vel, heads, dims, times = scene
        margin = float(rng.choice([0.0, 1.0, 4.0]))
        fast = lookahead_conflicts(*scene, margin=margin)
        ref = lookahead_conflicts(*scene, margin=margin, backend="numpy")
        sel = np.flatnonzero(use & (own >= 0))
        if sel.size == 0:  # nothing to test (the reference loop refuses empty inputs)
            assert len(fast) == 0 and len(ref) == 0
            continue
        rows = own[sel]
        loop = first_conflicts_with_cv(
            looks[sel],
            path_headings(looks[sel], pos[rows], heads[rows]),
            dims[rows],
            pos,
            vel,
            heads,
            dims,
            times,
            margin,
            exclude=rows[:, None] == np.arange(len(pos))[None],
        )
        for other in (ref, Conflicts(sel[loop.a], loop.b, loop.time, loop.point)):
            assert np.array_equal(fast.a, other.a) and np.array_equal(fast.b, other.b)
            assert (
                fast.time.tobytes() == other.time.tobytes() and fast.point.tobytes() == other.point.tobytes()
            )
        assert not np.any(own[fast.a] == fast.b)
        hits += len(fast)
    assert hits > 0


def test_lookahead_conflicts_refuses_bad_inputs() -> None:
    looks, use, own, pos, vel, heads, dims, times = _live_scene(np.random.default_rng(0), 10, 3, 5)
    bad = pos.copy()
    bad[4, 0] = np.inf
    with pytest.raises(PredictorError, match="non-finite"):
        lookahead_conflicts(looks, use, own, bad, vel, heads, dims, times)
    with pytest.raises(PredictorError, match="beyond"):
        lookahead_conflicts(looks, use, np.array([0, 1, 10]), pos, vel, heads, dims, times)
    with pytest.raises(PredictorError, match="points for"):
        lookahead_conflicts(looks, use, own, pos, vel, heads, dims, times[:4])
    assert len(lookahead_conflicts(looks, np.zeros(3, bool), own, pos, vel, heads, dims, times)) == 0
