"""The calibrated traffic: safe car following, lane discipline, human noise and rogue signatures.

Short runs with a few seeds and tolerances; the figures over many episodes come from
`roguesim stats --episodes N` (docs/realism.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from roguesim import envs
from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import (
    DRIVER_MODEL,
    EMERGENCY_GAP,
    EMERGENCY_REST_GAP,
    HEAVY_MAX_SPEED,
    driver_row,
    emergency_deceleration,
    iidm,
    is_heavy,
)
from roguesim.envs.traffic_arrays import F
from roguesim.realism import leaders, report
from roguesim.stopping_test import stopping_margins
from roguesim.traffic_stats import simulate


@pytest.mark.slow
def test_every_class_pair_stops_at_least_1_m_short_of_a_standing_vehicle():
    margins = stopping_margins((20.0, 25.0, 30.0))
    assert len(margins) >= 6 * 6 * 2  # heavy classes are limited to 25 m/s
    worst = min(margins, key=margins.get)
    assert margins[worst] >= 1.0, f"{worst}: stopped {margins[worst]:.2f} m short"


def test_iidm_keeps_the_desired_gap_behind_a_slightly_slower_leader():
    # At s = s*, IDM would still brake (its free term is nearly zero near v0); IIDM holds speed.
    v, v0, a, b = 25.0, 26.0, 1.5, 2.0
    assert iidm(v, v0, 1.0, a, b) == pytest.approx(0.0, abs=1e-12)
    assert iidm(v, v0, 0.0, a, b) == pytest.approx(a * (1 - (v / v0) ** 4))
    assert iidm(v, v0, 1.2, a, b) < 0 < iidm(v, v0, 0.5, a, b)
    assert iidm(30.0, 25.0, 0.0, a, b) < 0  # above the desired speed: brakes gently
    assert iidm(0.0, 25.0, 0.0, a, b) == pytest.approx(a)


def test_emergency_layer_keeps_more_room_where_it_comes_to_rest():
    extra = EMERGENCY_REST_GAP - EMERGENCY_GAP
    assert extra > 0
    # Speeds meet while moving: the moving room as given.
    assert emergency_deceleration(25.0, 20.0, 0.0, 10.0) == pytest.approx(25.0 / 20.0)
    # A standing leader, and one that stops first (2 room b_lead >= dv v_lead): the rest room.
    assert emergency_deceleration(25.0, 0.0, 0.0, 30.0) == pytest.approx(625.0 / (2.0 * (30.0 - extra)))
    stop = 100.0 / 16.0  # a leader at 10 m/s braking at 8 m/s2 stops within 6.25 m
    assert emergency_deceleration(25.0, 10.0, 8.0, 20.0) == pytest.approx(
        625.0 / (2.0 * (20.0 - extra + stop))
    )
    assert emergency_deceleration(20.0, 25.0, 8.0, 5.0) == 0.0  # opening: no braking


def test_time_gaps_have_a_short_tail_and_faster_drivers_follow_closer():
    rng = np.random.default_rng(5)
    car, limit = VEHICLE_CLASSES["car"], 30.0
    lo, hi = car.speed_fraction
    v0 = rng.uniform(lo, hi, 4000) * limit
    rows = [driver_row(rng, car, "normal", float(v), {}, limit, 4.0) for v in v0]
    t = np.array([r[F.T] for r in rows])
    s0 = np.array([r[F.S0] for r in rows])
    preferred = t + (s0 + 5.0) / v0  # front to front behind a 5 m car at the desired speed
    assert t.min() >= DRIVER_MODEL.time_gap_min - 1e-12
    assert preferred[t > DRIVER_MODEL.time_gap_min].min() >= DRIVER_MODEL.headway_shift
    assert preferred.max() <= DRIVER_MODEL.headway_max + 1e-9
    assert 0.03 <= np.mean(preferred < 0.5) <= 0.15  # the tail that gives the headways under 0.5 s
    assert 0.8 <= np.median(preferred) <= DRIVER_MODEL.headway_max
    fast = v0 > np.median(v0)
    assert np.median(t[fast]) < np.median(t[~fast]) - 0.2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_start_up_placement_keeps_right_with_headways_of_at_least_1_s(seed):
    env = envs.RogueHighwayEnv(config={"prediction": False, "ego_autopilot": True})
    env.reset(seed=seed)
    snap = envs.traffic_snapshot(env)
    by_id = {int(i): k for k, i in enumerate(snap.vehicle_id)}
    for k in range(len(snap)):
        lead = int(snap.leader_id[k])
        if lead >= 0:
            j = by_id[lead]
            headway = (snap.x[j] - snap.x[k] + (snap.length[j] - snap.length[k]) / 2) / snap.speed[k]
            assert headway >= 1.0 - 1e-9
    heavy = np.array([is_heavy(VEHICLE_CLASSES[c]) for c in snap.vehicle_class])
    assert heavy.any() and not np.any(snap.lane[heavy] == 0)
    assert not np.any(heavy & np.isin(snap.behaviour, ["speeding", "tailgating"]))
    counts = np.bincount(snap.lane, minlength=4)
    assert counts[0] < counts[3]  # more traffic on the right


@pytest.mark.slow
def test_a_default_episode_flows_without_crashes_and_with_human_figures():
    traj, extra = simulate(2, seed=7, duration=30.0)
    rep = report(traj)
    assert rep["crashes_per_episode"] == 0
    assert rep["worst_window_share_below_1ms"] <= 0.03
    assert rep["normal_speed_over_desired"] >= 0.9
    hw = rep["normal_headway_above_15ms"]
    # Targets over many episodes: median 1.1-1.8 s, 5-35 % under 1 s (two short episodes vary more).
    assert 1.1 <= hw["median"] <= 2.0 and 0.03 <= hw["share_below_1s"] <= 0.35
    assert 0.10 <= rep["normal_lateral_sd"]["median"] <= 0.20
    assert rep["heavy_leftmost_share"] == 0 and rep["heavy_max_speed"] <= HEAVY_MAX_SPEED + 0.01
    assert rep["startup_min_headway"] >= 1.0
    assert 3.0 <= rep["lane_changes"]["normal_duration_median"] <= 8.0


@pytest.mark.slow
def test_rogue_behaviours_show_their_signatures():
    traj, extra = simulate(2, seed=100, duration=60.0)
    rep = report(traj)
    r = rep["rogue"]
    # Targets over many episodes: >= 80 % above the limit, mean >= 1.15 x limit (ten speeders vary).
    assert r["speeding"]["free_flow_share_above_limit"] >= 0.6
    assert r["speeding"]["free_flow_mean_over_limit"] >= 1.05
    assert r["speeding"]["heavy_speeders"] == 0
    assert r["zigzag"]["lateral_sd_median"] >= 0.3 and r["zigzag"]["lateral_accel_p95"] <= 2.0
    # Targets over many episodes: median <= 0.9 s, >= 10 % under 0.5 s (ten tailgaters catching up).
    assert r["tailgating"]["headway_median"] <= 1.0 and r["tailgating"]["share_below_0_5s"] >= 0.03
    assert 0 < extra["cut_ins"] / extra["cutin_vehicle_hours"] <= 80  # target over many episodes: <= 60
    assert extra["cut_ins"] == extra["cut_ins_mobil_refused"]  # every cut-in is one MOBIL refuses
    near = rep["near_misses_made_per_vehicle_km"]
    assert near["rogue"] > 5 * near["normal"]
    assert rep["crashes_per_episode"] <= 0.5


def test_tailgaters_come_close_without_hitting():
    traj, _ = simulate(1, seed=3, duration=30.0, rogue={"behaviours": {"tailgating": 1.0}})
    lead = leaders(traj)
    tail = (traj.behaviour == "tailgating") & np.isfinite(lead.ttc)
    assert np.min(lead.ttc[tail]) < 1.5  # near-misses ...
    assert not traj.crashed.any()  # ... not crashes
