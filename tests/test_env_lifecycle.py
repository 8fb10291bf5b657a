"""The env as a Python object: config edits validated, refused configs change nothing, copies and pickles
continue the same episode, close twice, named picklable vehicle classes, spawn-started vector envs."""

from __future__ import annotations

import copy
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from roguesim import envs

SMALL = {"prediction": False, "normal_vehicles_count": 10, "rogue_vehicles_count": 4, "traffic_length": 300.0}


def _same(a: envs.TrafficSnapshot, b: envs.TrafficSnapshot) -> bool:
    return all(
        np.array_equal(getattr(a, f), getattr(b, f)) for f in ("vehicle_id", "x", "y", "speed", "lane")
    )


def test_editing_config_then_reset_is_validated_like_gym_make():
    env = envs.RogueHighwayEnv(config=SMALL)
    env.unwrapped.config["normal_vehicles_count"] = -3
    with pytest.raises(envs.ConfigError, match="'normal_vehicles_count' = -3"):
        env.reset(seed=0)
    env.unwrapped.config["normal_vehicles_count"] = 10
    env.unwrapped.config["lanes_cout"] = 3
    with pytest.raises(envs.ConfigError, match="did you mean 'lanes_count'"):
        env.reset(seed=0)


@pytest.mark.parametrize("how", ["configure", "reset"])
def test_a_refused_config_leaves_the_env_as_it_was(how):
    env = envs.RogueHighwayEnv(config=SMALL)
    env.reset(seed=3)
    config, held = copy.deepcopy(env.config), env.config
    snap = envs.traffic_snapshot(env)
    bad = {"lanes_count": 0, "rogue": {"zigzag": {"period": 2.0}}}
    with pytest.raises(envs.ConfigError, match="'lanes_count' = 0"):
        if how == "configure":
            env.configure(bad)
        else:
            env.reset(seed=9, options={"config": bad})
    assert env.config == config and env.config is held  # restored in place, nested keys too
    assert _same(envs.traffic_snapshot(env), snap)  # the episode was not reset either
    env.step(1)  # and it goes on
    env.reset(options={"config": {"lanes_count": 3}})  # a good one still applies
    assert env.config["lanes_count"] == 3 and len(env.road.network.graph["0"]["1"]) == 3


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
def test_copies_and_pickles_continue_the_same_episode(clone):
    env = envs.RogueHighwayEnv(config={**SMALL, "ego_autopilot": True})
    env.reset(seed=5)
    for _ in range(30):
        env.step(1)
    twin = clone(env)
    for _ in range(30):
        env.step(1)
        twin.step(1)
    assert _same(envs.traffic_snapshot(env), envs.traffic_snapshot(twin))
    assert twin.road is not env.road


def test_close_twice_and_step_after_reset_again():
    env = envs.RogueHighwayEnv(config=SMALL)
    env.reset(seed=0)
    env.close()
    env.close()
    env.reset(seed=0)
    env.step(1)


@pytest.mark.slow
def test_spawned_async_vector_env_with_the_module_prefixed_id(tmp_path):
    """A fresh process that never imports roguesim itself: gymnasium imports roguesim.envs."""
    script = tmp_path / "vec.py"
    script.write_text(
        textwrap.dedent(
            """
            import functools
            import gymnasium as gym
            from gymnasium.vector import AsyncVectorEnv

            if __name__ == "__main__":
                config = {"prediction": False, "normal_vehicles_count": 6, "rogue_vehicles_count": 2,
                          "traffic_length": 300.0}
                make = functools.partial(gym.make, "roguesim.envs:rogue-highway-v0", config=config)
                venv = AsyncVectorEnv([make, make], context="spawn")
                obs, _ = venv.reset(seed=[1, 2])
                obs, reward, *_ = venv.step([1, 1])
                venv.close()
                print(obs.shape, reward.shape)
            """
        )
    )
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "(2, 5, 5) (2,)"
