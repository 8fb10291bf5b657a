"""The object engine's fast road gives the same trajectories as highway-env's stock classes."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim import envs


def _episode(fast: bool, steps: int, seed: int, **config) -> tuple[list, list]:
    env = envs.RogueHighwayEnv(
        config={"engine": "objects", "fast": fast, "prediction": False, "duration": 1000, **config}
    )
    obs, _ = env.reset(seed=seed)
    snaps, observations = [envs.traffic_snapshot(env)], [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(1)
        snaps.append(envs.traffic_snapshot(env))
        observations.append(obs)
        assert not (terminated or truncated)
    return snaps, observations


@pytest.mark.slow
def test_fast_and_stock_trajectories_are_identical_for_400_steps():
    """60 vehicles at the default density (stock highway-env is O(N^2): 100 would take ~30-50 s here):
    positions, speeds, lanes and crash flags bit for bit, through collisions and recycling. The
    calibrated traffic hardly ever crashes: a driven ego that does not brake and reckless cut-ins
    force some."""
    config = {
        "terminate_on_ego_crash": False,
        "normal_vehicles_count": 48,
        "rogue_vehicles_count": 12,
        "traffic_length": 900.0,
        "wreck_clear_time": 5.0,
        "speed_limit": 15.0,  # the driven ego keeps 25 m/s (IDLE) and runs into the traffic
        "rogue": {"cutin": {"rate": 1.0, "min_clearance": 0.0, "min_time_gap": 0.0, "duration": 1.0}},
    }
    stock, stock_obs = _episode(False, 400, seed=2, **config)
    fast, fast_obs = _episode(True, 400, seed=2, **config)
    crashed = 0
    for t, (a, b) in enumerate(zip(stock, fast)):
        assert np.array_equal(a.vehicle_id, b.vehicle_id), t  # same recycling, same ids
        normal = a.behaviour == "normal"
        assert normal.sum() == 48
        for field in ("x", "y", "speed", "heading", "lane", "crashed"):
            assert np.array_equal(getattr(a, field)[normal], getattr(b, field)[normal]), (t, field)
        # rogues and the ego too: otherwise the normal cars could not stay identical for long
        for field in ("x", "y", "speed", "crashed"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (t, field)
        crashed = max(crashed, int(a.crashed.sum()))
    assert crashed >= 2  # the comparison covered collisions too
    assert stock[-1].vehicle_id.max() > 60  # ... and recycled vehicles
    for t, (a, b) in enumerate(zip(stock_obs, fast_obs)):
        assert np.array_equal(a, b), t  # the pandas-free Kinematics observation


@pytest.mark.slow
def test_fast_and_stock_agree_with_a_driven_ego():
    """MDPVehicle ego with lane and speed actions; the observation path follows it."""
    config = {
        "normal_vehicles_count": 24,
        "rogue_vehicles_count": 6,
        "traffic_length": 400.0,
        "terminate_on_ego_crash": False,
    }
    actions = [3, 3, 0, 1, 1, 2, 4, 1] * 15

    def run(fast):
        env = envs.RogueHighwayEnv(config={"engine": "objects", "fast": fast, "prediction": False, **config})
        obs, _ = env.reset(seed=12)
        out = [(obs, envs.traffic_snapshot(env))]
        for a in actions:
            obs, *_ = env.step(a)
            out.append((obs, envs.traffic_snapshot(env)))
        return out

    for t, ((oa, sa), (ob, sb)) in enumerate(zip(run(False), run(True))):
        assert np.array_equal(oa, ob), t
        for field in ("vehicle_id", "x", "y", "speed", "lane", "crashed"):
            assert np.array_equal(getattr(sa, field), getattr(sb, field)), (t, field)


def test_stock_variant_uses_highway_env_classes():
    """Stock road, lanes and observation; drivers are the scenario's own classes on IDMVehicle."""
    from highway_env.envs.common.observation import KinematicObservation
    from highway_env.road.lane import StraightLane
    from highway_env.road.road import Road
    from highway_env.vehicle.behavior import IDMVehicle

    from roguesim.envs.fast_vehicle import FastIDMVehicle
    from roguesim.envs.vehicles import NormalVehicle

    env = envs.RogueHighwayEnv(
        config={
            "engine": "objects",
            "fast": False,
            "prediction": False,
            "normal_vehicles_count": 5,
            "rogue_vehicles_count": 0,
            "traffic_length": 200.0,
        }
    )
    env.reset(seed=0)
    assert type(env.road) is Road and type(env.road.network.get_lane(("0", "1", 0))) is StraightLane
    assert type(env.observation_type) is KinematicObservation
    assert all(type(v) is NormalVehicle for v in env.road.vehicles[1:])
    assert all(isinstance(v, IDMVehicle) and not isinstance(v, FastIDMVehicle) for v in env.road.vehicles[1:])
