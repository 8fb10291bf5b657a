"""The realism metrics on small hand-built trajectories whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.realism import Trajectories, lane_changes, leaders, report

DT = 0.1


def _traj(rows: list[tuple], speed_limit: float = 30.0) -> Trajectories:
    """rows of (vehicle_id, time, x, y, speed, lane, length, class, behaviour, crashed)."""
    cols = list(zip(*rows))
    return Trajectories(
        dt=DT,
        speed_limit=speed_limit,
        episode=np.zeros(len(rows), dtype=np.int64),
        time=np.array(cols[1], dtype=float),
        vehicle_id=np.array(cols[0], dtype=np.int64),
        x=np.array(cols[2], dtype=float),
        y=np.array(cols[3], dtype=float),
        speed=np.array(cols[4], dtype=float),
        lane=np.array(cols[5], dtype=np.int64),
        length=np.array(cols[6], dtype=float),
        vehicle_class=np.array(cols[7]),
        behaviour=np.array(cols[8]),
        crashed=np.array(cols[9], dtype=bool),
    )


def _pair(steps: int, gap0: float, v_follow: float, v_lead: float, lead_behaviour: str = "normal"):
    """A follower (id 1) behind a leader (id 2), both 5 m long, in lane 0."""
    rows = []
    for k in range(steps):
        t = k * DT
        x_f, x_l = v_follow * t, gap0 + 5.0 + v_lead * t
        rows.append((1, t, x_f, 0.0, v_follow, 0, 5.0, "car", "normal", False))
        rows.append((2, t, x_l, 0.0, v_lead, 0, 5.0, "car", lead_behaviour, False))
    return rows


def test_headway_is_front_to_front_time_and_ttc_only_while_closing():
    t = _traj(_pair(3, gap0=15.0, v_follow=20.0, v_lead=20.0))
    lead = leaders(t)
    follower = t.vehicle_id == 1
    np.testing.assert_allclose(lead.gap[follower], 15.0)
    np.testing.assert_allclose(lead.headway[follower], (15.0 + 5.0) / 20.0)
    assert np.all(np.isinf(lead.ttc))  # not closing
    assert np.all(lead.row[~follower] == -1)  # nobody ahead of the leader


def test_near_miss_is_counted_once_per_entry_and_made_by_the_closing_follower():
    # 10 m/s closing from a 30 m gap: TTC drops below 1.5 s after 1.5 s and stays there.
    t = _traj(_pair(25, gap0=30.0, v_follow=25.0, v_lead=15.0))
    rep = report(t)
    by = rep["by_behaviour"]["normal"]
    assert by["near_misses_made"]["count"] == 1
    assert by["near_misses_involved"]["count"] == 2


def test_a_leader_that_just_entered_the_lane_made_the_near_miss():
    rows = _pair(25, gap0=30.0, v_follow=25.0, v_lead=15.0, lead_behaviour="cutin")
    rows = [(*r[:5], 1 if (r[0] == 2 and r[1] < 0.55) else r[5], *r[6:]) for r in rows]  # it came from lane 1
    rep = report(_traj(rows))
    assert rep["by_behaviour"]["cutin"]["near_misses_made"]["count"] == 1
    assert rep["by_behaviour"]["normal"]["near_misses_made"]["count"] == 0
    assert rep["near_misses_made_per_vehicle_km"]["normal"] == 0.0


def test_lane_changes_need_both_lanes_held_and_flicker_does_not_count():
    rows = []
    for k in range(60):
        lane = 0 if k < 30 else 1
        flicker = 1 if k == 10 else 0  # one sample across the line and back
        rows.append((1, k * DT, 20.0 * k * DT, 0.0, 20.0, lane, 5.0, "car", "normal", False))
        rows.append((2, k * DT, 500 + 20.0 * k * DT, 0.0, 20.0, flicker, 5.0, "car", "normal", False))
    t = _traj(rows)
    changes = lane_changes(t)
    assert changes[t.vehicle_id == 1].sum() == 1
    assert changes[t.vehicle_id == 2].sum() == 0


def test_lateral_sd_of_a_sinusoidal_wander_and_a_crash_counted_once():
    rows = []
    amplitude = 0.3
    for k in range(200):
        t = k * DT
        y = amplitude * np.sin(2 * np.pi * t / 5.0)
        crashed = k >= 150
        rows.append((1, t, 20.0 * t, y, 0.0 if crashed else 20.0, 0, 5.0, "car", "normal", crashed))
    rep = report(_traj(rows))
    assert rep["normal_lateral_sd"]["stays"] == 1
    # Up to the crash (150 samples = 3 full periods): SD of a sinusoid is amplitude / sqrt(2).
    assert rep["normal_lateral_sd"]["median"] == pytest.approx(amplitude / np.sqrt(2), rel=0.02)
    assert rep["by_behaviour"]["normal"]["crashes"]["count"] == 1
    assert rep["crashes_per_episode"] == 1.0


def test_speeding_signature_uses_free_flow_samples_only():
    rows = []
    for k in range(50):
        t = k * DT
        # Free: no leader at all, 36 m/s. The normal car behind it keeps up in its own lane.
        rows.append((1, t, 1000 + 36.0 * t, 0.0, 36.0, 0, 5.0, "car", "speeding", False))
        rows.append((2, t, 20.0 * t, 4.0, 20.0, 1, 5.0, "car", "normal", False))
    rep = report(_traj(rows))
    sp = rep["rogue"]["speeding"]
    assert sp["free_flow_share_above_limit"] == 1.0
    assert sp["free_flow_mean_over_limit"] == pytest.approx(36.0 / 30.0)
    assert sp["heavy_speeders"] == 0


def test_drac_and_pet_of_a_closing_follower_are_reported_beside_ttc():
    # 10 m/s closing from a 30 m gap over 2.5 s: the gap shrinks from 30 to 6 m.
    t = _traj(_pair(25, gap0=30.0, v_follow=25.0, v_lead=15.0))
    lead = leaders(t)
    follower = t.vehicle_id == 1
    gap = lead.gap[follower]
    np.testing.assert_allclose(lead.drac[follower], 10.0**2 / (2 * gap))
    np.testing.assert_allclose(lead.pet[follower], gap / 25.0)
    m = report(t)["surrogate"]["normal"]
    assert m["following_samples"] == 25
    # DRAC above 3.35 m/s^2 once the gap is under 100 / 6.7 = 14.9 m (samples with gap 14.0 .. 6.0).
    assert m["drac_above_critical"] == pytest.approx(np.mean(gap < 100 / 6.7))
    assert m["pet_below_1s"] == pytest.approx(np.mean(gap < 25.0))  # 1 s at 25 m/s
    assert m["pet_median"] == pytest.approx(np.median(gap) / 25.0)
    assert m["ttc_below_1.5s"] == pytest.approx(np.mean(gap / 10.0 < 1.5))
