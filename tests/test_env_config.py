"""Bad scenario configs raise envs.ConfigError with one line naming the key."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from roguesim import envs


def error_for(config: dict) -> str:
    with pytest.raises(envs.ConfigError) as info:
        envs.RogueHighwayEnv(config={"prediction": False, **config})
    message = str(info.value)
    assert "\n" not in message and message
    return message


@pytest.mark.parametrize(
    "config, key",
    [
        ({"normal_vehicles_count": -1}, "normal_vehicles_count"),
        ({"rogue_vehicles_count": -3}, "rogue_vehicles_count"),
        ({"normal_vehicles_count": 0, "rogue_vehicles_count": 0}, "normal_vehicles_count"),
        ({"lanes_count": 0}, "lanes_count"),
        ({"normal_vehicles_count": 2.5}, "normal_vehicles_count"),
        ({"duration": 0}, "duration"),
        ({"traffic_length": -5.0}, "traffic_length"),
        ({"ego_autopilot": "yes"}, "ego_autopilot"),
        ({"initial_lane_id": 4}, "initial_lane_id"),
        ({"vehicle_mix": {"car": 0.0}}, "vehicle_mix"),
        ({"rogue": {"zigzag": {"period": 0.0}}}, "rogue.zigzag.period"),
        ({"rogue": {"cutin": {"rate": -1.0}}}, "rogue.cutin.rate"),
        ({"rogue": {"speeding": {"speed_factor": [1.5, 1.2]}}}, "rogue.speeding.speed_factor"),
        ({"rogue": {"tailgating": {"time_wanted": [0.0, 0.5]}}}, "rogue.tailgating.time_wanted"),
        ({"rogue": {"color": [300, 0, 0]}}, "rogue.color"),
    ],
)
def test_bad_values_name_the_key(config, key):
    assert repr(key) in error_for(config)


def test_more_rogues_than_the_road_holds():
    message = error_for({"rogue_vehicles_count": 500})
    assert "'rogue_vehicles_count'" in message and "at most 332 vehicles" in message
    # ... and a longer stretch of road holds them
    env = envs.RogueHighwayEnv(
        config={
            "prediction": False,
            "rogue_vehicles_count": 500,
            "normal_vehicles_count": 0,
            "traffic_length": 2400.0,
        }
    )
    assert sum(v.is_rogue for v in env.road.vehicles) == 500


@pytest.mark.parametrize("policy", [3, 40])
def test_mismatched_frequencies(policy):
    assert "'policy_frequency'" in error_for({"simulation_frequency": 20, "policy_frequency": policy})


def test_unknown_behaviour_name_suggests_the_nearest():
    message = error_for({"rogue": {"behaviours": {"zigzig": 1.0}}})
    assert "'rogue.behaviours.zigzig'" in message and "did you mean 'rogue.behaviours.zigzag'" in message
    assert "'vehicle_mix.lorry'" in error_for({"vehicle_mix": {"lorry": 1.0}})


@pytest.mark.parametrize(
    "key, suggestion",
    [
        ("rogue_vehicle_count", "rogue_vehicles_count"),
        ("lane_count", "lanes_count"),
        ("egoautopilot", "ego_autopilot"),
    ],
)
def test_unknown_keys_suggest_the_nearest_name(key, suggestion):
    message = error_for({key: 1})
    assert f"unknown config key {key!r}" in message and f"did you mean {suggestion!r}" in message


def test_unknown_nested_key_and_error_through_gym_make():
    assert "did you mean 'rogue.cutin.rate'" in error_for({"rogue": {"cutin": {"rates": 1.0}}})
    with pytest.raises(envs.ConfigError):
        gym.make("rogue-highway-v0", config={"prediction": False, "lanes_count": -2})


def test_nested_overrides_merge_and_behaviour_weights_replace():
    env = envs.RogueHighwayEnv(
        config={
            "prediction": False,
            "rogue": {"behaviours": {"speeding": 1.0}, "speeding": {"max_speed": 55.0}},
        }
    )
    rogue = env.config["rogue"]
    assert rogue["behaviours"] == {"speeding": 1.0}
    assert rogue["speeding"] == {"speed_factor": [1.3, 1.5], "max_speed": 55.0}
    assert rogue["zigzag"] == envs.RogueHighwayEnv.default_config()["rogue"]["zigzag"]
    assert {v.behaviour for v in env.road.vehicles if v.is_rogue} == {"speeding"}
    assert {v.MAX_SPEED for v in env.road.vehicles if v.is_rogue} == {55.0}


def test_sizes_beyond_any_road_are_refused_with_the_bound():
    for key, value, bound in (
        ("lanes_count", 100_000, "32"),
        ("normal_vehicles_count", 10**9, "1000000"),
        ("simulation_frequency", 10**6, "1000"),
    ):
        with pytest.raises(envs.ConfigError) as err:
            envs.RogueHighwayEnv(config={key: value})
        assert str(err.value) == f"config key {key!r} = {value!r}: must be at most {bound}"


def test_numpy_scalars_are_numbers_and_are_stored_as_python_ones():
    import json

    env = envs.RogueHighwayEnv(
        config={
            "lanes_count": np.int64(3),
            "speed_limit": np.float32(30.0),
            "rogue": {"cutin": {"rate": np.float64(0.1)}},
        }
    )
    assert env.config["lanes_count"] == 3 and type(env.config["lanes_count"]) is int
    assert type(env.config["speed_limit"]) is float
    assert json.loads(json.dumps(env.config["rogue"]["cutin"]))["rate"] == 0.1
    with pytest.raises(envs.ConfigError, match="config key 'lanes_count' = True: expected an integer"):
        envs.RogueHighwayEnv(config={"lanes_count": np.bool_(True)})
