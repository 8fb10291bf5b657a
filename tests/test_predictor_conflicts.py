"""roguesim.predictor.conflict_criterion and conflict_scoring: what a conflict is, its risk, and scoring."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.predictor.conflict_criterion import (
    constant_velocity_paths,
    gap_and_ttc,
    in_conflict,
    lookahead_risk,
    path_conflicts,
    severity,
)
from roguesim.predictor.conflict_scoring import (
    at_budgets,
    count_events,
    following_conflicts,
    recall_interval,
    reliability,
    score_curve,
    score_warnings,
)
from roguesim.predictor.errors import PredictorError

CAR = np.array([[5.0, 2.0]])
TIMES = np.arange(1, 101) * 0.05  # 5 s at 20 Hz


def _cv(x: float, y: float, vx: float) -> tuple[np.ndarray, np.ndarray]:
    """(path (1, N, 2), start (1, 2)) of a vehicle at (x, y) keeping vx."""
    start = np.array([[x, y]])
    return constant_velocity_paths(start, np.array([[vx, 0.0]]), TIMES), start


def test_closing_on_a_standing_car_conflicts_once_the_time_to_collision_drops_below_1_5_s() -> None:
    a, a0 = _cv(0.0, 0.0, 20.0)
    b, b0 = _cv(50.5, 0.0, 0.0)
    found = path_conflicts(a, a0, CAR, b, b0, CAR, TIMES)
    # Gap 45.5 - 20 t closing at 20 m/s: TTC = 2.275 - t < 1.5 from t > 0.775 s; they meet at 2.275 s.
    assert TIMES[found.first[0]] == pytest.approx(0.8)
    assert found.severity[0] == -np.inf  # the bodies overlap later: below every scale
    # The same from the other side (b is the follower when it is behind).
    again = path_conflicts(b, b0, CAR, a, a0, CAR, TIMES)
    assert again.first[0] == found.first[0]


def test_the_next_lane_and_a_steady_gap_are_no_conflict() -> None:
    a, a0 = _cv(0.0, 0.0, 20.0)
    beside, s0 = _cv(0.0, 4.0, 10.0)  # passes right through a's x, one lane over
    steady, t0 = _cv(10.0, 0.0, 20.0)  # 5 m ahead at the same speed
    close, c0 = _cv(5.5, 0.0, 20.0)  # 0.5 m ahead at the same speed
    found = path_conflicts(
        np.concatenate([a, a, a]),
        np.concatenate([a0, a0, a0]),
        np.repeat(CAR, 3, axis=0),
        np.concatenate([beside, steady, close]),
        np.concatenate([s0, t0, c0]),
        np.repeat(CAR, 3, axis=0),
        TIMES,
    )
    assert found.first.tolist() == [-1, -1, 0]
    assert found.severity[0] == np.inf  # never in one lane
    assert found.severity[1] == pytest.approx(5.0)  # a 5 m gap is 5x the 1 m threshold
    assert found.severity[2] == pytest.approx(0.5)


def test_severity_below_one_is_exactly_a_conflict_and_scales_both_thresholds() -> None:
    rng = np.random.default_rng(0)
    gap = rng.uniform(-2, 20, 10_000)
    ttc = np.where(rng.random(10_000) < 0.3, np.inf, rng.uniform(0, 6, 10_000))
    s = severity(gap, ttc)
    np.testing.assert_array_equal(s < 1, in_conflict(gap, ttc))
    np.testing.assert_array_equal(s < 2, in_conflict(gap, ttc, gap_min=2.0, ttc_max=3.0))


def test_the_scorer_and_the_warnings_share_one_definition() -> None:
    """Real followers in conflict (following_conflicts on the same-lane leader) are exactly the pairs
    whose constant-velocity paths conflict at once (path_conflicts an instant ahead)."""
    rng = np.random.default_rng(3)
    n = 400
    x = rng.uniform(0, 2000, n)
    speed = rng.uniform(10, 35, n)
    length = rng.uniform(4, 12, n)
    lane = rng.integers(0, 4, n)
    order = np.lexsort((x, lane))
    leader = np.full(n, -1)
    same = lane[order][1:] == lane[order][:-1]
    leader[order[:-1][same]] = order[1:][same]
    f, lead, _ = following_conflicts(x, speed, length, leader)
    real = set(zip(f.tolist(), lead.tolist()))
    fol = np.flatnonzero(leader >= 0)
    times = np.array([1e-9])
    pos = np.stack([x, lane * 4.0], axis=1)
    paths = constant_velocity_paths(pos, np.stack([speed, np.zeros(n)], axis=1), times)
    dims = np.stack([length, np.full(n, 2.0)], axis=1)
    found = path_conflicts(
        paths[fol], pos[fol], dims[fol], paths[leader[fol]], pos[leader[fol]], dims[leader[fol]], times
    )
    predicted = {(int(a), int(leader[a])) for a in fol[found.first == 0]}
    assert len(real) > 10 and predicted == real


def _two_modes(brake_prob: float) -> tuple[np.ndarray, ...]:
    """A rogue 30 m (bumper to bumper) behind a car at 20 m/s: one mode keeps 30 m/s, the other
    brakes gently and never comes within 26 m (its TTC stays above 2.6 s)."""
    rogue0 = np.array([0.0, 0.0])
    keep = rogue0 + np.array([30.0, 0.0]) * TIMES[:, None]
    brake = rogue0 + np.stack([30 * TIMES - 2.0 * TIMES**2, np.zeros_like(TIMES)], axis=1)
    brake[:, 0] = np.minimum(brake[:, 0], 20.0 * TIMES + 4.0)
    modes = np.stack([keep, brake])[None]  # (1, 2, N, 2)
    probs = np.array([[1 - brake_prob, brake_prob]])
    positions = np.array([[0.0, 0.0], [35.0, 0.0]])
    velocities = np.array([[30.0, 0.0], [20.0, 0.0]])
    dims = np.array([[5.0, 2.0], [5.0, 2.0]])
    mean = (probs[0, :, None, None] * modes[0]).sum(axis=0)[None]
    return modes, probs, mean, np.array([0]), positions, velocities, dims


def test_risk_is_the_probability_of_the_modes_in_conflict() -> None:
    modes, probs, mean, own, pos, vel, dims = _two_modes(0.4)
    r = lookahead_risk(modes, probs, mean, own, pos, vel, dims, TIMES)
    assert r.a.tolist() == [0] and r.b.tolist() == [1]
    assert r.risk[0] == pytest.approx(0.6)  # only the mode that keeps its speed conflicts
    # A 30 m gap closing at 10 m/s: TTC 3 - t below 1.5 s from t > 1.5 s.
    assert r.time[0] == pytest.approx(1.55)
    np.testing.assert_allclose(r.point[0], (modes[0, 0, 30] + pos[1] + vel[1] * TIMES[30]) / 2)
    # A point predictor on the safe mode alone: no pair below severity 1; kept when asked up to 3.
    safe = modes[:, 1:]
    assert len(lookahead_risk(safe, np.ones((1, 1)), safe[:, 0], own, pos, vel, dims, TIMES)) == 0
    wide = lookahead_risk(safe, np.ones((1, 1)), safe[:, 0], own, pos, vel, dims, TIMES, max_severity=3.0)
    assert wide.risk.tolist() == [0.0] and np.isinf(wide.time[0]) and 1 <= wide.severity[0] < 3


def _busy_scene(seed: int) -> tuple:
    """Random traffic on 4 lanes: 100 vehicles, 20 of them with 6 wandering modes each."""
    rng = np.random.default_rng(seed)
    m, n, K = 100, 20, 6
    pos = np.stack([rng.uniform(0, 800, m), rng.integers(0, 4, m) * 4.0 + rng.normal(0, 0.5, m)], axis=1)
    vel = np.stack([rng.uniform(15, 35, m), rng.normal(0, 0.3, m)], axis=1)
    dims = np.stack([rng.uniform(4, 16, m), rng.uniform(1.8, 2.6, m)], axis=1)
    own = rng.choice(m, n, replace=False)
    own[:2] = -1  # not ready
    rows = np.maximum(own, 0)
    accel = rng.normal(0, 2.0, (n, K, 1, 2)) * np.array([1.0, 0.2])
    modes = (
        constant_velocity_paths(pos[rows], vel[rows], TIMES)[:, None]
        + accel * TIMES[None, None, :, None] ** 2
    )
    probs = rng.dirichlet(np.ones(K), n)
    mean = np.einsum("nk,nkts->nts", probs, modes)
    return modes, probs, mean, own, pos, vel, dims


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("max_severity", [1.0, 0.5, 2.0])
def test_compiled_risk_equals_the_numpy_reference_bit_for_bit(seed: int, max_severity: float) -> None:
    scene = _busy_scene(seed)
    fast = lookahead_risk(*scene, TIMES, max_severity=max_severity)
    ref = lookahead_risk(*scene, TIMES, max_severity=max_severity, backend="numpy")
    for name in ("a", "b", "risk", "time", "point", "severity"):
        x, y = getattr(fast, name), getattr(ref, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert len(ref) > 0
    assert np.all((ref.risk >= 0) & (ref.risk <= 1 + 1e-12)) and np.all(ref.severity < max_severity)
    assert not np.any(np.isin(ref.a, [0, 1]))  # the two rows without a vehicle never warn


def test_lookahead_risk_refuses_bad_inputs_in_one_line() -> None:
    modes, probs, mean, own, pos, vel, dims = _busy_scene(0)
    bad = pos.copy()
    bad[3, 0] = np.nan
    cases = [
        ((modes, probs[:, :3], mean, own, pos, vel, dims, TIMES), "mode_probs"),
        ((modes, probs, mean, own, bad, vel, dims, TIMES), "positions hold a non-finite value"),
        ((modes, probs, mean, own, pos, vel, dims, TIMES[::-1]), "times must be positive and increasing"),
        ((modes, probs, mean, np.full(20, 100), pos, vel, dims, TIMES), "own names row 100 of 100"),
    ]
    for args, message in cases:
        with pytest.raises(PredictorError, match=message) as err:
            lookahead_risk(*args)
        assert "\n" not in str(err.value)
    with pytest.raises(PredictorError, match="backend = 'gpu'"):
        lookahead_risk(modes, probs, mean, own, pos, vel, dims, TIMES, backend="gpu")
    assert len(lookahead_risk(modes, probs, mean, np.full(20, -1), pos, vel, dims, TIMES)) == 0


def test_following_conflicts_by_gap_and_time_to_collision() -> None:
    x = np.array([0.0, 10.0, 100.0, 105.5])
    speed = np.array([30.0, 20.0, 20.0, 20.0])
    length = np.full(4, 5.0)
    leader = np.array([1, -1, 3, -1])
    f, lead, ttc = following_conflicts(x, speed, length, leader)
    # Row 0: gap 5 m closing at 10 m/s, TTC 0.5 s. Row 2: gap 0.5 m at equal speeds.
    assert f.tolist() == [0, 2] and lead.tolist() == [1, 3]
    assert ttc[0] == pytest.approx(0.5) and np.isinf(ttc[1])
    gap, ttc = gap_and_ttc(x[:1], length[:1], speed[:1], x[1:2], length[1:2], speed[1:2])
    assert gap.tolist() == [5.0] and ttc.tolist() == [0.5]


REAL_T = np.array([10.0, 10.05, 30.0])
REAL_A, REAL_B = np.array([1, 1, 5]), np.array([2, 2, 6])


def test_score_warnings_recall_lead_and_false_alarms() -> None:
    warn_t = np.concatenate([np.arange(7.5, 10.01, 0.05), [20.0], [29.5]])
    warn_a = np.concatenate([np.full(51, 2), [3], [6]])
    warn_b = np.concatenate([np.full(51, 1), [4], [5]])
    out = score_warnings(REAL_T, REAL_A, REAL_B, warn_t, warn_a, warn_b, minutes=1.0, bootstrap=200)
    assert out["events"] == 2 == count_events(REAL_T, REAL_A, REAL_B)
    assert out["recall"] == {"1s": 0.5, "2s": 0.5}
    assert out["median_lead_s"] == pytest.approx((2.5 + 0.5) / 2)
    assert out["false_alarms_per_min"] == 1.0  # the (3, 4) warning at 20 s
    assert out["alarms"] == 3
    low, high = out["recall_interval"]["2s"]
    assert 0.0 <= low <= 0.5 <= high <= 1.0 and low < high  # 2 events: a wide interval
    none = score_warnings(REAL_T, REAL_A, REAL_B, np.zeros(0), np.zeros(0), np.zeros(0), minutes=2.0)
    assert none["recall"] == {"1s": 0.0, "2s": 0.0} and none["median_lead_s"] is None
    assert none["false_alarms_per_min"] == 0.0 and "recall_interval" not in none


def test_recall_interval_narrows_with_more_events() -> None:
    rng = np.random.default_rng(1)
    few = np.where(rng.random(20) < 0.6, 3.0, np.nan)
    many = np.where(rng.random(2000) < 0.6, 3.0, np.nan)
    a, b = recall_interval(few, 2.0), recall_interval(many, 2.0)
    assert a is not None and b is not None
    assert b[1] - b[0] < (a[1] - a[0]) / 4
    assert b[0] < np.mean(~np.isnan(many)) < b[1]
    assert recall_interval(np.zeros(0), 2.0) is None


def test_score_curve_and_budgets() -> None:
    # Warnings of the pair (1, 2) 2.5 s and 0.5 s before its event with risks 0.2 and 0.9, and a
    # false one of (3, 4) with risk 0.5.
    warn_t = np.array([7.5, 9.5, 20.0])
    warn_a, warn_b = np.array([1, 1, 3]), np.array([2, 2, 4])
    risk = np.array([0.2, 0.9, 0.5])
    curve = score_curve(
        REAL_T, REAL_A, REAL_B, warn_t, warn_a, warn_b, lambda t: risk >= t, np.array([0.1, 0.6, 0.95]), 1.0
    )
    assert [p["recall"]["2s"] for p in curve] == [0.5, 0.0, 0.0]
    assert [p["recall"]["1s"] for p in curve] == [0.5, 0.0, 0.0]  # 0.5 s is below a 1 s lead
    assert [p["false_alarms_per_min"] for p in curve] == [1.0, 0.0, 0.0]
    best = at_budgets(curve, (0.0, 1.0))
    assert best[0]["recall"] == 0.0 and best[0]["threshold"] == 0.6  # the lowest false alarms wins a tie
    assert best[1]["recall"] == 0.5 and best[1]["threshold"] == 0.1
    assert at_budgets([], (5.0,))[0]["recall"] is None


def test_reliability_bins_risks_and_counts_the_warnings_followed_by_a_conflict() -> None:
    warn_t = np.array([4.0, 9.0, 9.5, 20.0, 28.0])
    warn_a, warn_b = np.array([1, 2, 1, 3, 5]), np.array([2, 1, 2, 4, 6])
    risk = np.array([0.05, 0.95, 1.0, 0.97, 0.55])
    table = reliability(REAL_T, REAL_A, REAL_B, warn_t, warn_a, warn_b, risk)
    assert [b["warnings"] for b in table] == [1, 0, 0, 0, 0, 1, 0, 0, 0, 3]
    assert table[0]["followed"] == 0.0  # 4.0 s: its conflict at 10 s is more than 5 s later
    assert table[5]["followed"] == 1.0 and table[5]["mean_risk"] == pytest.approx(0.55)
    assert table[9]["followed"] == pytest.approx(2 / 3) and table[9]["mean_risk"] == pytest.approx(
        (0.95 + 1.0 + 0.97) / 3
    )
    assert table[1]["mean_risk"] is None and table[9]["bin"] == [0.9, 1.0]


def test_drac_and_pet_of_known_following_pairs():
    from roguesim.predictor.conflict_criterion import DRAC_CRITICAL, drac, pet

    # 10 m gap, closing at 10 m/s: braking 5 m/s^2 relative to the leader just avoids the crash.
    assert drac(np.array([10.0, 10.0, 0.0, 5.0]), np.array([10.0, -3.0, 2.0, 0.0])).tolist() == [
        5.0,
        0.0,  # opening: nothing to avoid
        np.inf,  # touching and still closing
        0.0,
    ]
    assert (
        drac(np.array([20.0]), np.array([10.0]))[0]
        < DRAC_CRITICAL
        < drac(np.array([10.0]), np.array([10.0]))[0]
    )
    # 25 m behind the leader's rear at 25 m/s: the front reaches that point 1 s later.
    assert pet(np.array([25.0, -1.0, 10.0]), np.array([25.0, 10.0, 0.0])).tolist() == [1.0, 0.0, np.inf]
