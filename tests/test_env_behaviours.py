"""Each rogue behaviour measurably happens; normal drivers stay within their own limits."""

from __future__ import annotations

import collections

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from roguesim import envs
from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import CUTIN_FOLLOWER_BRAKING


def run(steps: int, seed: int, **config) -> tuple[envs.RogueHighwayEnv, dict[int, list], list[dict]]:
    """Drive an autopilot scenario; per vehicle id a list of (snapshot index, row) and all cut-ins."""
    env = envs.RogueHighwayEnv(
        config={"ego_autopilot": True, "terminate_on_ego_crash": False, "prediction": False, **config}
    )
    env.reset(seed=seed)
    tracks: dict[int, list] = collections.defaultdict(list)
    cut_ins = []
    for t in range(steps):
        _, _, terminated, truncated, info = env.step(1)
        cut_ins += info["cut_ins"]
        snap = envs.traffic_snapshot(env)
        for k in range(len(snap)):
            tracks[int(snap.vehicle_id[k])].append(
                (
                    t,
                    snap.behaviour[k],
                    snap.lane[k],
                    snap.x[k],
                    snap.y[k],
                    snap.speed[k],
                    snap.length[k],
                    snap.leader_id[k],
                    snap.crashed[k],
                )
            )
        assert not (terminated or truncated)
    return env, tracks, cut_ins


def test_zigzag_lateral_spectrum_peaks_at_the_configured_period():
    period, amplitude = 2.5, 0.8
    env, tracks, _ = run(
        400,
        seed=0,
        normal_vehicles_count=12,
        rogue_vehicles_count=6,
        traffic_length=400.0,
        rogue={"behaviours": {"zigzag": 1.0}, "zigzag": {"period": period, "amplitude": amplitude}},
    )
    dt = 1 / env.config["simulation_frequency"]
    peaks, normal_std, zigzag_std = [], [], []
    for rows in tracks.values():
        if len(rows) < 400 or len({r[2] for r in rows}) != 1 or rows[0][1] not in ("zigzag", "normal"):
            continue  # whole episode in one lane only
        offset = np.array([r[4] for r in rows]) - 4.0 * rows[0][2]  # lateral offset from the lane centre
        offset = offset[40:] - offset[40:].mean()  # after the start-up transient
        if rows[0][1] == "normal":
            normal_std.append(offset.std())
            continue
        spectrum = np.abs(np.fft.rfft(offset * np.hanning(offset.size)))
        freqs = np.fft.rfftfreq(offset.size, dt)
        peaks.append(freqs[1 + np.argmax(spectrum[1:])])
        zigzag_std.append(offset.std())
    assert len(peaks) >= 3
    resolution = 1 / (360 * dt)
    np.testing.assert_allclose(peaks, 1 / period, atol=resolution)
    assert min(zigzag_std) > 0.3 * amplitude  # a real oscillation, inside the lane
    assert max(zigzag_std) < amplitude
    # Normal drivers wander a little (human lane keeping), far less than the weavers.
    assert normal_std and 0.05 < np.median(normal_std) < 0.25 and max(normal_std) < 0.5 * amplitude


def test_cut_ins_take_gaps_mobil_would_refuse():
    env, tracks, cut_ins = run(
        300,
        seed=1,
        normal_vehicles_count=40,
        rogue_vehicles_count=10,
        traffic_length=500.0,
        rogue={"behaviours": {"cutin": 1.0}, "cutin": {"rate": 0.5}},
    )
    assert len(cut_ins) >= 10  # 0.5 attempts/s each; only into gaps whose follower need not brake hard
    limit = -envs.RogueHighwayEnv.default_config()["rogue"]["cutin"]["min_clearance"]
    for c in cut_ins:
        assert abs(c["to_lane"] - c["from_lane"]) == 1
        assert c["gap_front"] >= -limit and c["gap_rear"] >= -limit
        assert c["follower_braking"] >= -CUTIN_FOLLOWER_BRAKING - 1e-9  # firm braking at most
    refused = [c for c in cut_ins if not c["mobil_accepts"]]
    unsafe = [c for c in cut_ins if not c["mobil_safe"]]
    # MOBIL refuses most of them, many because of the braking they impose on the new follower.
    assert len(refused) >= len(cut_ins) // 2
    assert unsafe and all(c["follower_braking"] < -2.0 for c in unsafe)
    # The cut-ins are carried out: the vehicle ends up in the target lane.
    done = 0
    for c in cut_ins:
        lanes = [r[2] for r in tracks[c["vehicle_id"]]]
        done += c["to_lane"] in lanes
    assert done >= 0.8 * len(cut_ins)


def test_speeders_exceed_the_lane_limit_and_max_speed_normal_cars_do_not():
    env, tracks, _ = run(
        400,
        seed=2,
        normal_vehicles_count=10,
        rogue_vehicles_count=6,
        traffic_length=1200.0,
        rogue={
            "behaviours": {"speeding": 1.0},
            "speeding": {"speed_factor": [1.45, 1.55], "max_speed": 60.0},
        },
        recycle_margin=400.0,
    )
    limit = env.config["speed_limit"]
    speeds = collections.defaultdict(list)
    for rows in tracks.values():
        speeds[rows[0][1]] += [r[5] for r in rows]
    assert max(speeds["speeding"]) > Vehicle.MAX_SPEED  # above highway-env's 40 m/s cap
    assert np.mean(np.array(speeds["speeding"]) > limit) > 0.5
    # Normal drivers' desired speeds reach their classes' highest fraction of the limit at most.
    top = max(c.speed_fraction[1] for c in VEHICLE_CLASSES.values())
    assert top == 1.2
    assert max(speeds["normal"]) <= top * limit + 1e-6 < max(speeds["speeding"])


def _headways(tracks: dict[int, list], behaviour: str) -> np.ndarray:
    """Bumper-to-bumper time gaps to the leader in the same lane, while following it steadily
    (within 60 m, speeds within 1 m/s)."""
    by_time = {}
    for vid, rows in tracks.items():
        for r in rows:
            by_time[(vid, r[0])] = r
    out = []
    for _vid, rows in tracks.items():
        if rows[0][1] != behaviour:
            continue
        for t, _, _lane, x, _, speed, length, leader, crashed in rows[40:]:
            lead = by_time.get((int(leader), t))
            if lead is None or crashed or speed < 5:
                continue
            gap = lead[3] - x - (lead[6] + length) / 2
            if 0 < gap < 60 and abs(lead[5] - speed) < 1.0:
                out.append(gap / speed)
    return np.array(out)


def test_tailgaters_keep_much_shorter_headways():
    _, tracks, _ = run(
        300,
        seed=3,
        normal_vehicles_count=50,
        rogue_vehicles_count=12,
        traffic_length=700.0,
        rogue={"behaviours": {"tailgating": 1.0}},
    )
    tail, normal = _headways(tracks, "tailgating"), _headways(tracks, "normal")
    assert tail.size > 200 and normal.size > 200
    assert 0.7 < np.median(normal) < 2.0  # drawn per driver, median 0.85 s plus the jam distance
    # Much shorter at the short end; the median less so since tailgaters also follow vehicles that
    # signal into their lane (issue 23) and normal cars drive nearly as fast as they want to.
    assert np.median(tail) < 0.8 * np.median(normal)
    assert np.percentile(tail, 25) < 0.6 * np.percentile(normal, 25)
    assert np.percentile(tail, 10) < 0.3
