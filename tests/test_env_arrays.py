"""The array engine behind rogue-highway-v0: gymnasium API, highway-env observation and action types,
the ego in the traffic, recycling, wrecks, views and the readers of the tables."""

from __future__ import annotations

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from highway_env.envs.common.observation import KinematicObservation
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from roguesim import envs
from roguesim.envs.array_road import ArrayRoad, VehicleGone, VehicleView
from roguesim.envs.traffic_arrays import F, I
from roguesim.envs.traffic_kernels import lane_members, neighbours

BASE = {"prediction": False, "duration": 1000}


def make(**config) -> envs.RogueHighwayEnv:
    return envs.RogueHighwayEnv(config={**BASE, **config})


def positions_after(seed: int, steps: int, **config) -> np.ndarray:
    env = make(ego_autopilot=True, **config)
    env.reset(seed=seed)
    for _ in range(steps):
        env.step(1)
    s = envs.traffic_snapshot(env)
    return np.column_stack([s.vehicle_id, s.x, s.y, s.speed])


def test_the_array_engine_is_the_only_engine():
    env = envs.RogueHighwayEnv()
    assert "engine" not in env.config and "fast" not in env.config
    assert isinstance(env.road, ArrayRoad)
    for key, value in (("engine", "objects"), ("engine", "arrays"), ("fast", False)):
        with pytest.raises(envs.ConfigError) as err:
            envs.RogueHighwayEnv(config={key: value})
        assert str(err.value).startswith(f"config key {key!r} is gone: the array engine")
        assert "\n" not in str(err.value)


def test_gymnasium_env_checker_passes():
    check_env(gym.make("roguesim.envs:rogue-highway-v0", config=BASE).unwrapped, skip_render_check=True)


def test_same_seed_same_trajectories_other_seed_other():
    a, b = positions_after(3, 120), positions_after(3, 120)
    assert np.array_equal(a, b)
    c = positions_after(4, 120)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_traffic_flows_and_keeps_its_count():
    env = make(ego_autopilot=True, duration=60)
    env.reset(seed=0)
    first = set(envs.traffic_snapshot(env).vehicle_id.tolist())
    for _ in range(60 * 20):
        _, _, term, trunc, _ = env.step(1)
        if term or trunc:
            break
    s = envs.traffic_snapshot(env)
    assert len(s) == 101  # recycling replaces every vehicle that leaves
    assert set(s.vehicle_id.tolist()) - first  # ... with new ids
    assert 20.0 < float(np.mean(s.speed)) < 32.0  # free-flowing highway traffic
    assert np.all(np.isin(s.lane, [0, 1, 2, 3]))


def test_fast_kinematics_equals_highway_env_kinematics_on_views():
    env = make()
    env.reset(seed=1)
    for _ in range(40):
        obs, *_ = env.step(1)
    stock = KinematicObservation(env, **env.config["observation"])  # pandas, over road.vehicles views
    assert np.allclose(obs, stock.observe(), atol=1e-6)


@pytest.mark.parametrize(
    "observation",
    [
        {"type": "OccupancyGrid"},
        {"type": "TimeToCollision"},
        {"type": "LidarObservation"},
        {"type": "Kinematics", "features": ["presence", "x", "y", "vx", "vy", "lat_off"]},
    ],
)
@pytest.mark.parametrize("autopilot", [False, True])
def test_other_highway_env_observation_types(observation, autopilot):
    env = make(observation=observation, ego_autopilot=autopilot)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(1)
    assert env.observation_space.contains(obs)
    assert np.any(obs != 0)
    if autopilot and observation["type"] == "TimeToCollision":
        # The autopilot ego's speed index follows its speed (highway-env reads it for the grid).
        ego = env.vehicle
        assert ego.speed_index == ego.speed_to_index(ego.speed)


@pytest.mark.parametrize(
    "action, act",
    [
        ({"type": "DiscreteMetaAction"}, 3),  # FASTER
        ({"type": "ContinuousAction"}, np.array([0.5, 0.0], dtype=np.float32)),
        ({"type": "DiscreteAction"}, 7),  # full throttle, straight
    ],
)
def test_highway_env_action_types_drive_the_ego(action, act):
    env = make(action=action)
    env.reset(seed=0)
    x0 = float(env.vehicle.position[0])
    for _ in range(20):
        env.step(act)
    assert env.vehicle.position[0] > x0 + 10.0
    # Row 0 mirrors the ego for the traffic.
    assert env.road.traffic.f[0, F.X] == pytest.approx(env.vehicle.position[0])


def test_the_traffic_brakes_behind_a_braking_ego():
    env = make(
        action={"type": "ContinuousAction"}, lanes_count=1, normal_vehicles_count=10, rogue_vehicles_count=0
    )
    env.reset(seed=0)
    road = env.road
    members = lane_members(road.traffic.f, road.traffic.i, 1, 4.0)
    _, rear = neighbours(road.traffic.f, members, 0, 0)
    assert rear > 0
    v0 = road.traffic.f[rear, F.SPEED]
    for _ in range(90):  # hard braking (-5 m/s2) for 4.5 s, almost to a stop
        env.step(np.array([-1.0, 0.0], dtype=np.float32))
    assert env.vehicle.speed < 3.0
    # The follower (90 m behind) brakes as the ego's stopping point, not its deceleration, asks.
    assert road.traffic.f[rear, F.SPEED] < v0 - 6.0
    gap = (
        road.traffic.f[0, F.X]
        - road.traffic.f[rear, F.X]
        - (env.vehicle.LENGTH + road.traffic.f[rear, F.LENGTH]) / 2
    )
    assert gap > 10.0
    assert not road.traffic.i[rear, I.CRASHED]


def test_a_vehicle_driven_into_the_ego_crashes_it_and_ends_the_episode():
    env = make()
    env.reset(seed=0)
    t = env.road.traffic
    row = int(t.alive_rows()[1])
    t.f[row, F.X], t.f[row, F.Y] = env.vehicle.position[0] + 2.0, env.vehicle.position[1]
    _, _, terminated, _, info = env.step(1)
    assert env.vehicle.crashed and terminated
    assert t.i[row, I.CRASHED]
    assert {r["vehicle_id"] for r in info["collisions"]} >= {0, int(t.i[row, I.VID])}


@pytest.mark.parametrize("clear_after", [2.0, None])
def test_wrecks_are_towed_after_wreck_clear_time(clear_after):
    env = make(ego_autopilot=True, terminate_on_ego_crash=False, wreck_clear_time=clear_after)
    env.reset(seed=0)
    t = env.road.traffic
    a, b = (int(r) for r in t.alive_rows()[1:3])
    t.f[b, F.X], t.f[b, F.Y] = t.f[a, F.X] + 1.0, t.f[a, F.Y]
    env.step(1)
    wrecked = {int(t.i[a, I.VID]), int(t.i[b, I.VID])}
    assert t.i[a, I.CRASHED] and t.i[b, I.CRASHED]
    for _ in range(3 * 20):
        env.step(1)
    on_road = set(t.i[t.alive_rows(), I.VID].tolist())
    assert wrecked <= on_road if clear_after is None else not wrecked & on_road
    assert len(t.alive_rows()) == 101  # replaced: the count stays
    assert wrecked <= {r["vehicle_id"] for r in env.collisions}


def test_views_are_live_and_fail_clearly_once_their_vehicle_is_gone():
    env = make(ego_autopilot=True)
    env.reset(seed=0)
    env.step(1)
    road, t = env.road, env.road.traffic
    vehicles = road.vehicles
    assert vehicles[0] is env.vehicle
    assert len(vehicles) == 101 and all(isinstance(v, VehicleView) for v in vehicles[1:])
    s = envs.traffic_snapshot(env)
    assert np.array_equal([v.vehicle_id for v in vehicles], s.vehicle_id)
    assert np.allclose([v.position for v in vehicles], s.positions)
    assert [v.behaviour for v in vehicles[1:]] == s.behaviour[1:].tolist()
    view = vehicles[5]
    row, vid = view.row, view.vehicle_id
    before = view.position
    view.act()
    view.step(0.05)  # views do not drive: the kernels do
    assert np.array_equal(view.position, before)
    with pytest.raises(AttributeError, match="VehicleView.speed is read-only"):
        view.speed = 3.0
    env.step(1)
    # Held across a step, the view follows its vehicle (its row, read when asked).
    assert not np.array_equal(view.position, before)
    assert view.position.tolist() == t.f[row, [F.X, F.Y]].tolist() and view.speed == t.f[row, F.SPEED]
    assert road.view(row) is view and view in road.vehicles  # one view per vehicle
    t.f[row, F.X] += 5000.0  # far beyond the stretch: recycled at the next check (every 0.25 s)
    for _ in range(10):
        env.step(1)
    assert t.i[row, I.ALIVE] and t.i[row, I.VID] != vid  # the row holds a new vehicle
    assert not view.alive and road.view(row) is not view
    with pytest.raises(VehicleGone, match=f"vehicle {vid} has left the road"):
        _ = view.position
    with pytest.raises(VehicleGone):
        _ = view.lane_index


def test_highway_env_vehicles_added_to_the_road_are_seen_by_the_traffic():
    """The extension point: a user's highway-env vehicle beside the array traffic is followed,
    yielded to and collided with, and highway-env drives it."""
    env = make(
        ego_autopilot=True, normal_vehicles_count=30, rogue_vehicles_count=0, terminate_on_ego_crash=False
    )
    env.reset(seed=4)
    road, t = env.road, env.road.traffic
    rows = [int(r) for r in t.alive_rows()[1:]]
    # A follower with at least 60 m free ahead in its lane: a stopped car goes 40 m ahead of it.
    members = lane_members(t.f, t.i, 4, 4.0)
    gaps = {r: t.f[neighbours(t.f, members, int(t.i[r, I.LANE]), r)[0], F.X] - t.f[r, F.X] for r in rows}
    follower = next(r for r in rows if gaps[r] > 60 and abs(t.f[r, F.Y] - 4.0 * t.i[r, I.LANE]) < 0.5)
    lane = ("0", "1", int(t.i[follower, I.LANE]))
    stopped = Vehicle(road, road.network.get_lane(lane).position(t.f[follower, F.X] + 40.0, 0.0), 0.0, 0.0)
    road.vehicles.append(stopped)
    row = road.add_object(stopped)  # already on the road: the same row
    assert row > 0 and t.i[row, I.VID] == stopped.vehicle_id and stopped in road.vehicles
    assert stopped.vehicle_id not in {int(t.i[r, I.VID]) for r in rows}  # a fresh id
    front, _ = road.neighbour_vehicles(road.view(follower), lane)
    assert front is stopped  # the traffic's neighbour rule sees it
    env.step(1)
    assert t.f[follower, F.ACC] < -2.0  # brakes for it
    assert t.f[row, F.X] == stopped.position[0] and not stopped.crashed
    # A second one put onto a moving row's body collides with it, both ways.
    other = next(r for r in rows if r != follower and not t.i[r, I.CRASHED])
    driven = IDMVehicle(road, t.f[other, [F.X, F.Y]] + (1.0, 0.0), 0.0, 20.0)
    road.vehicles.append(driven)
    env.step(1)
    assert driven.crashed and t.i[other, I.CRASHED]
    assert any(r["vehicle_id"] == driven.vehicle_id for r in env.collisions)
    for _ in range(200):  # never recycled: the user's vehicles stay theirs
        env.step(1)
    assert road.vehicles[:3] == [env.vehicle, stopped, driven]
    road.vehicles.remove(stopped)
    assert stopped not in road.vehicles and not t.i[row, I.ALIVE]


def test_neighbour_vehicles_agree_with_the_kernels():
    env = make(ego_autopilot=True)
    env.reset(seed=2)
    for _ in range(30):
        env.step(1)
    road, t = env.road, env.road.traffic
    members = lane_members(t.f, t.i, 4, 4.0)
    for row in t.alive_rows()[1:30]:
        view = road.view(int(row))
        for lane in range(4):
            front, rear = road.neighbour_vehicles(view, ("0", "1", lane))
            k_front, k_rear = neighbours(t.f, members, lane, int(row))
            assert (front.vehicle_id if front else -1) == (t.i[k_front, I.VID] if k_front >= 0 else -1)
            assert (rear.vehicle_id if rear else -1) == (t.i[k_rear, I.VID] if k_rear >= 0 else -1)


def test_cut_ins_are_reported():
    rogue = {"behaviours": {"cutin": 1.0}, "cutin": {"rate": 1.0}}
    env = make(ego_autopilot=True, rogue_vehicles_count=30, rogue=rogue)
    env.reset(seed=0)
    events = []
    for _ in range(200):
        events += env.step(1)[4]["cut_ins"]
    assert len(events) >= 5
    ids = set(envs.traffic_snapshot(env).vehicle_id.tolist())
    e = events[-1]
    assert abs(e["to_lane"] - e["from_lane"]) == 1 and e["mobil_accepts"] is False
    assert e["gap_front"] >= 2.0 and e["gap_rear"] >= 2.0
    assert e["vehicle_id"] in ids or e["vehicle_id"] >= 100


def test_lane_changes_happen_and_heavy_vehicles_keep_right():
    env = make(ego_autopilot=True)
    env.reset(seed=5)
    t = env.road.traffic
    changed = set()
    for _ in range(400):
        env.step(1)
        rows = t.alive_rows()
        changed |= set(t.i[rows[t.i[rows, I.TARGET] != t.i[rows, I.LANE]], I.VID].tolist())
        s = envs.traffic_snapshot(env)
        heavy = np.isin(s.vehicle_class, ["truck", "heavy_truck"])
        assert not np.any(heavy & (s.lane == 0) & (np.abs(s.y) < 1.0))
    assert len(changed) >= 10


def test_rgb_array_frames_draw_the_traffic():
    env = envs.RogueHighwayEnv(config={**BASE, "offscreen_rendering": True}, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(1)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 5
    env.close()


def test_online_predictions_run_on_the_arrays():
    env = envs.RogueHighwayEnv(config={"ego_autopilot": True, "duration": 1000})
    env.reset(seed=0)
    for _ in range(80):
        _, _, _, _, info = env.step(1)
    p = env.online_predictor.current
    assert p.ready.sum() >= 10
    s = envs.traffic_snapshot(env)
    rogue_ids = set(s.vehicle_id[s.is_rogue].tolist())
    assert set(p.ids[p.ready].tolist()) <= rogue_ids
    assert "conflicts" in info


def test_advance_moves_the_traffic_exactly_as_step():
    def run(stepper: str) -> np.ndarray:
        env = make(ego_autopilot=True)
        env.reset(seed=8)
        for _ in range(100):
            if stepper == "step":
                env.step(1)
            else:
                terminated, truncated, info = env.advance(1)
                assert not terminated and not truncated and info["time"] == pytest.approx(env.time)
        s = envs.traffic_snapshot(env)
        return np.column_stack([s.vehicle_id, s.x, s.y, s.speed, s.heading])

    assert np.array_equal(run("step"), run("advance"))


def test_advance_before_reset_is_a_clear_error():
    env = envs.RogueHighwayEnv.__new__(envs.RogueHighwayEnv)
    env.road = env.vehicle = None
    with pytest.raises(RuntimeError, match=r"advance\(\) before reset\(\)"):
        env.advance()


def test_the_examples_in_docs_engine_md_run():
    text = (Path(__file__).resolve().parents[1] / "docs" / "engine.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    for block in blocks:
        exec(compile(block, "docs/engine.md", "exec"), {})  # each ends in its own assertion


def test_grayscale_observation_is_drawn_headless_without_an_sdl_error_line():
    import os
    import subprocess
    import sys

    code = (
        "import gymnasium as gym, roguesim.envs\n"
        "obs = {'type': 'GrayscaleObservation', 'observation_shape': (128, 64), 'stack_size': 2,\n"
        "       'weights': [0.2989, 0.5870, 0.1140]}\n"
        "env = gym.make('rogue-highway-v0', config={'observation': obs})\n"
        "o, _ = env.reset(seed=1)\n"
        "print(o.shape, int(o.max()))\n"
    )
    env = {
        k: v
        for k, v in os.environ.items()
        if not k.startswith("SDL_") and k not in ("DISPLAY", "XDG_RUNTIME_DIR")
    }
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["(2,", "128,", "64)", out.stdout.split()[-1]]
    assert int(out.stdout.split()[-1]) > 0  # drawn, not black (highway-env disables viewers under dummy)
    assert "XDG_RUNTIME_DIR" not in out.stderr and "error" not in out.stderr.lower()


@pytest.mark.parametrize(("mode", "offscreen"), [("rgb_array", True), (None, True), ("human", False)])
def test_highway_envs_own_configure_still_runs(mode, offscreen):
    """configure() validates and merges, then lets highway-env finish (offscreen_rendering's default)."""
    env = envs.RogueHighwayEnv(config={**BASE}, render_mode=mode)
    assert env.config["offscreen_rendering"] is offscreen
    env.configure({"duration": 5})
    assert env.config["offscreen_rendering"] is offscreen and env.config["duration"] == 5
