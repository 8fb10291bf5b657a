"""Long episodes: the traffic must keep flowing (the soak and overnight generation rely on it).

Memory over a simulated hour is measured on demand by benchmarks/soak.py (figures in
the README, "Errors and guarantees"); here only what a unit test can afford to watch.
"""

from __future__ import annotations

import numpy as np
import pytest

from roguesim import envs


@pytest.mark.slow
def test_traffic_still_flows_after_two_and_a_half_minutes():
    """Seed 3 at the default density: without wreck clearing, by 2 min every lane near the ego was
    blocked by crashed cars that never left (the ego, stuck behind them, kept them in the stretch)."""
    env = envs.RogueHighwayEnv(
        config={"ego_autopilot": True, "terminate_on_ego_crash": False, "duration": 200, "prediction": False}
    )
    env.reset(seed=3)
    for _ in range(2400):
        env.step(1)
    created = env._next_vehicle_id
    for _ in range(600):
        env.step(1)
    mean_speed = float(np.mean([v.speed for v in env.road.vehicles]))
    assert mean_speed > 5.0, f"mean speed {mean_speed:.1f} m/s: the traffic has stopped"
    assert env.vehicle.speed > 1.0, "the ego is stuck"
    assert env._next_vehicle_id > created, "no vehicle was recycled in the last 30 s"
    slow = np.mean([v.speed < 1.0 for v in env.road.vehicles])
    assert slow <= 0.03, f"{slow:.0%} of the vehicles are standing"
    env.close()
