"""rogue-highway-v0: registration, gymnasium API, determinism, labels, vehicle mix, density, crashes."""

from __future__ import annotations

import collections

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import registry
from gymnasium.utils.env_checker import check_env

from roguesim import envs
from roguesim.envs.config import VEHICLE_CLASSES
from roguesim.envs.drivers import DRIVER_MODEL

SMALL = {"normal_vehicles_count": 16, "rogue_vehicles_count": 4, "traffic_length": 300.0, "prediction": False}


def make(**config) -> envs.RogueHighwayEnv:
    env = envs.RogueHighwayEnv(config={**SMALL, **config})
    return env


def test_gym_make_after_import_and_idempotent_registration():
    assert envs.ENV_ID == "rogue-highway-v0" and envs.ENV_ID in registry
    envs._register()  # a second registration is a no-op, as highway-env's own
    env = gym.make("rogue-highway-v0", config=SMALL)
    assert isinstance(env.unwrapped, envs.RogueHighwayEnv)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs) and isinstance(reward, float)
    env.close()


def test_default_config_keys():
    config = envs.RogueHighwayEnv.default_config()
    expected = {
        "lanes_count": 4,
        "normal_vehicles_count": 80,
        "rogue_vehicles_count": 20,
        "duration": 60,
        "simulation_frequency": 20,
        "policy_frequency": 20,
        "ego_autopilot": False,
    }
    assert {k: config[k] for k in expected} == expected
    assert set(config["rogue"]) >= {"behaviours", "zigzag", "cutin", "speeding", "tailgating", "color"}
    assert "vehicles_count" not in config  # replaced by the two counts


@pytest.mark.filterwarnings("ignore:.*Box observation space m")  # highway-env's unbounded Kinematics box
def test_check_env_passes():
    check_env(make().unwrapped, skip_render_check=True)


@pytest.mark.slow
def test_reset_with_seed_is_deterministic():
    def run(seed):
        env = make(ego_autopilot=True)
        env.reset(seed=seed)
        for _ in range(30):
            env.step(1)
        return envs.traffic_snapshot(env)

    a, b, c = run(5), run(5), run(6)
    for field in ("vehicle_id", "x", "y", "speed", "lane", "vehicle_class", "behaviour"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert not np.array_equal(a.x, c.x)


def test_labels_counts_and_ids():
    env = make(normal_vehicles_count=30, rogue_vehicles_count=10, traffic_length=500.0)
    env.reset(seed=1)
    vehicles = env.road.vehicles
    assert len(vehicles) == 41
    ego = vehicles[0]
    assert ego is env.vehicle
    assert (ego.vehicle_id, ego.is_rogue, ego.behaviour) == (0, False, "ego")
    ids = [v.vehicle_id for v in vehicles]
    assert len(set(ids)) == len(ids) == 41
    behaviours = collections.Counter(v.behaviour for v in vehicles[1:])
    assert behaviours == {"normal": 30, "zigzag": 3, "cutin": 3, "speeding": 2, "tailgating": 2}
    for v in vehicles[1:]:
        assert v.is_rogue == (v.behaviour != "normal")
        assert v.vehicle_class in VEHICLE_CLASSES
        if v.is_rogue:
            assert v.color == tuple(env.config["rogue"]["color"])
        else:
            assert getattr(v, "color", None) is None


def test_vehicle_mix_sizes_and_speeds_differ_by_class():
    env = make(normal_vehicles_count=150, rogue_vehicles_count=0, traffic_length=2000.0)
    env.reset(seed=2)
    by_class = collections.defaultdict(list)
    for v in env.road.vehicles[1:]:
        by_class[v.vehicle_class].append(v)
    assert len(by_class) >= 5
    for name, members in by_class.items():
        spec = VEHICLE_CLASSES[name]
        for v in members:
            assert (v.LENGTH, v.WIDTH, v.BRAKE_MAX) == (spec.length, spec.width, spec.brake_max)
            lo, hi = DRIVER_MODEL.acc_scale  # drawn per driver around the class's value
            assert lo * spec.comfort_acc_max <= v.COMFORT_ACC_MAX <= hi * spec.comfort_acc_max
            lo, hi = spec.speed_fraction
            assert lo * 30 - 1e-9 <= v.target_speed <= min(hi * 30, 25.0 if spec.mass > 3.5 else 99) + 1e-9
            assert spec.mass <= 3.5 or v.lane_index[2] != 0  # heavy vehicles keep out of the leftmost lane
    car = np.mean([v.target_speed for v in by_class["car"]])
    truck = np.mean([v.target_speed for v in by_class["truck"] + by_class["heavy_truck"]])
    assert truck < car - 3.0
    shares = collections.Counter(v.vehicle_class for v in env.road.vehicles[1:])
    assert shares["car"] > shares["heavy_truck"]


def test_traffic_stays_dense_around_the_ego_with_fresh_ids():
    env = make(ego_autopilot=True, duration=40)
    env.reset(seed=3)
    first_ids = {v.vehicle_id for v in env.road.vehicles}
    seen, gone = set(first_ids), set()
    limit = env.config["traffic_length"] / 2 + env.config["recycle_margin"] + 20.0
    for _ in range(600):
        env.step(1)
        now = {v.vehicle_id for v in env.road.vehicles}
        assert not now & gone  # an id never names two vehicles: once gone, never back
        gone |= seen - now
        seen |= now
        snap = envs.traffic_snapshot(env)
        assert len(snap) == 21
        assert np.all(np.abs(snap.x - snap.x[0]) <= limit)
    recycled = set(seen) - first_ids
    assert recycled and min(recycled) > max(first_ids)


def test_ego_autopilot_ignores_actions():
    def run(action):
        env = make(ego_autopilot=True)
        env.reset(seed=4)
        for _ in range(40):
            env.step(action)
        return envs.traffic_snapshot(env)

    a, b = run(0), run(3)
    assert a.behaviour[0] == "ego" and np.array_equal(a.x, b.x) and np.array_equal(a.y, b.y)


def test_crashes_are_recorded_in_info():
    # An ego holding 25 m/s (IDLE) drives into the much slower traffic ahead of it.
    env = make(
        normal_vehicles_count=40,
        rogue_vehicles_count=0,
        traffic_length=400.0,
        initial_lane_id=1,
        speed_limit=12.0,
    )
    env.reset(seed=0)
    records = []
    for _ in range(1200):
        _, _, terminated, _, info = env.step(1)
        records += info["collisions"]
        if terminated:
            break
    assert terminated and info["crashed"]
    assert any(r["vehicle_id"] == 0 for r in records)
    assert info["crashes"] == len(env.collisions) == len(records) >= 2
    ego = next(r for r in records if r["vehicle_id"] == 0)
    assert ego["other_id"] > 0 and set(ego) >= {"time", "x", "y", "speed", "behaviour", "is_rogue"}


def test_traffic_snapshot_fields_and_neighbours():
    env = gym.make("rogue-highway-v0", config={**SMALL, "ego_autopilot": True})
    env.reset(seed=6)
    for _ in range(10):
        env.step(1)
    snap = envs.traffic_snapshot(env)  # wrapped env accepted
    n = len(snap)
    assert n == len(env.unwrapped.road.vehicles)
    for field in (
        "vehicle_id",
        "x",
        "y",
        "vx",
        "vy",
        "heading",
        "speed",
        "acceleration",
        "lane",
        "length",
        "width",
        "vehicle_class",
        "is_rogue",
        "behaviour",
        "crashed",
        "leader_id",
        "follower_id",
    ):
        assert getattr(snap, field).shape == (n,), field
    assert snap.time == pytest.approx(0.5)
    np.testing.assert_allclose(np.hypot(snap.vx, snap.vy), np.abs(snap.speed))
    index = {vid: k for k, vid in enumerate(snap.vehicle_id)}
    for k in range(n):
        lead = snap.leader_id[k]
        if lead >= 0:
            j = index[lead]
            assert snap.lane[j] == snap.lane[k] and snap.x[j] >= snap.x[k]
            assert snap.follower_id[j] == snap.vehicle_id[k]


def test_prediction_hook_is_called():
    class Recorder:
        settings = None  # a hand-set predictor

        def __init__(self):
            self.calls = []

        def reset(self, *args):
            self.calls.append("reset")

        def update(self, env):
            self.calls.append("update")

        def info(self):
            return {"recorder": len(self.calls)}

    env = make()
    assert env.online_predictor is None
    env.online_predictor = Recorder()
    env.reset(seed=0)
    _, _, _, _, info = env.step(1)
    assert env.online_predictor.calls[:2] == ["reset", "update"]
    assert info["recorder"] == len(env.online_predictor.calls)
