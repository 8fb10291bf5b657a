"""Bad scenario configuration through gym.make (both registered ids): one ConfigError line naming
the key and the value, the nearest known name suggested for an unknown one. Complements
tests/test_env_config.py (which builds RogueHighwayEnv directly) with the gaps it leaves: zero or
non-integer frequencies, NaN/inf numbers, a value where a mapping belongs, unknown observation
and action types, prediction keys, and the wrapped id."""

from __future__ import annotations

import math

import gymnasium as gym
import pytest

from roguesim import envs

ENV_IDS = ("rogue-highway-v0", "rogue-highway-predictions-v0")


def message(env_id: str, config: dict) -> str:
    with pytest.raises(envs.ConfigError) as info:
        gym.make(env_id, config=config)
    text = str(info.value)
    assert text and "\n" not in text
    return text


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize(
    "config, expect",
    [
        # zero, negative or non-integer counts and frequencies
        (
            {"rogue_vehicles_count": 0, "normal_vehicles_count": 0},
            ("'normal_vehicles_count'", "at least one vehicle"),
        ),
        ({"rogue_vehicles_count": -1}, ("'rogue_vehicles_count' = -1",)),
        ({"normal_vehicles_count": -5}, ("'normal_vehicles_count' = -5",)),
        ({"lanes_count": 0}, ("'lanes_count' = 0",)),
        ({"simulation_frequency": 0}, ("'simulation_frequency' = 0", "positive")),
        ({"policy_frequency": 0}, ("'policy_frequency' = 0", "positive")),
        ({"simulation_frequency": -20}, ("'simulation_frequency' = -20",)),
        ({"simulation_frequency": 20.5}, ("'simulation_frequency' = 20.5", "integer")),
        # mismatched frequencies
        ({"simulation_frequency": 20, "policy_frequency": 15}, ("'policy_frequency' = 15", "divide", "(20)")),
        ({"simulation_frequency": 15, "policy_frequency": 30}, ("'policy_frequency' = 30",)),
        # more rogues than the road holds
        ({"rogue_vehicles_count": 400}, ("'rogue_vehicles_count'", "400 rogue", "at most 332 vehicles")),
        (
            {
                "rogue_vehicles_count": 30,
                "normal_vehicles_count": 30,
                "traffic_length": 200.0,
                "lanes_count": 2,
            },
            ("do not fit", "at most 22 vehicles"),
        ),
        # numbers that are not finite
        ({"duration": math.nan}, ("'duration' = nan", "finite")),
        ({"traffic_length": math.inf}, ("'traffic_length' = inf", "finite")),
        ({"speed_limit": math.nan}, ("'speed_limit' = nan",)),
        ({"vehicle_mix": {"car": math.nan}}, ("'vehicle_mix.car' = nan",)),
        ({"rogue": {"zigzag": {"amplitude": [0.5, math.nan]}}}, ("'rogue.zigzag.amplitude'",)),
        # unknown behaviour names and keys, with the nearest suggestion
        (
            {"rogue": {"behaviours": {"zigzg": 1.0}}},
            ("'rogue.behaviours.zigzg'", "did you mean 'rogue.behaviours.zigzag'"),
        ),
        ({"rogue": {"behaviours": {"drunk": 1.0}}}, ("unknown config key 'rogue.behaviours.drunk'",)),
        ({"rogue": {"tailgater": {}}}, ("'rogue.tailgater'", "did you mean 'rogue.tailgating'")),
        ({"rogues_count": 5}, ("unknown config key 'rogues_count'", "did you mean 'rogue_vehicles_count'")),
        ({"simulation_frequence": 20}, ("'simulation_frequence'", "did you mean 'simulation_frequency'")),
        ({"prediction": {"horizn": 5.0}}, ("'prediction.horizn'", "did you mean 'prediction.horizon'")),
        ({"vehicle_mix": {"lorry": 1.0}}, ("'vehicle_mix.lorry'",)),
        # retired keys: one line saying the array engine is the only engine
        ({"engine": "objects"}, ("config key 'engine' is gone", "the array engine")),
        ({"fast": False}, ("config key 'fast' is gone", "the array engine", "highway-v0")),
        # a value where a mapping belongs; unknown highway-env types
        ({"rogue": {"zigzag": "fast"}}, ("'rogue.zigzag' = 'fast'", "mapping")),
        ({"rogue": ["zigzag"]}, ("'rogue'",)),
        ({"observation": {"type": "Lidar"}}, ("'observation'", "'Lidar'", "Unknown observation type")),
        ({"action": {"type": "Teleport"}}, ("'action'", "'Teleport'", "Unknown action type")),
        (
            {"prediction": {"weights": "nope"}},
            ("'prediction.weights' = 'nope'", "no packaged weights named 'nope'"),
        ),
    ],
)
def test_bad_config_through_gym_make(env_id, config, expect):
    text = message(env_id, {"prediction": False, **config})
    for part in expect:
        assert part in text, (part, text)


def test_zero_rogues_is_a_valid_scenario():
    env = gym.make(
        "rogue-highway-v0",
        config={"prediction": False, "rogue_vehicles_count": 0, "normal_vehicles_count": 5},
    )
    env.reset(seed=0)
    assert not any(v.is_rogue for v in env.unwrapped.road.vehicles)
    env.close()
