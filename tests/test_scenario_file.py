"""Scenario files (TOML/JSON configs with scripted events) and the events' effect on the traffic."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from roguesim.envs import ConfigError, load_config
from roguesim.envs.traffic_arrays import KIND_CODE, F, I

SCENARIO = """
lanes_count = 3
normal_vehicles_count = 30
rogue_vehicles_count = 6
ego_autopilot = true
prediction = false

[rogue.behaviours]
cutin = 1.0

[[events]]
t = 1.0
vehicle = 5
action = "brake"
deceleration = 6.0
duration = 2.0

[[events]]
t = 0.5
vehicle = 999
action = "brake"
deceleration = 3.0
duration = 1.0
"""


def _row(env, vehicle: int) -> int:
    t = env.unwrapped.road.traffic
    return int(np.flatnonzero((t.i[:, I.VID] == vehicle) & (t.i[:, I.ALIVE] == 1))[0])


def test_a_toml_scenario_configures_the_env_and_its_brake_event_brakes(tmp_path):
    path = tmp_path / "brake.toml"
    path.write_text(SCENARIO)
    config = load_config(path)
    assert config["lanes_count"] == 3 and config["events"][0]["action"] == "brake"
    env = gym.make("rogue-highway-v0", config=config)
    env.reset(seed=4)
    base = env.unwrapped
    assert base.config["lanes_count"] == 3
    records, speeds, accs = [], [], []
    for _ in range(80):  # 4 s at 20 Hz
        _, _, _, _, info = env.step(None)
        records += info.get("scripted_events", [])
        t = base.road.traffic
        row = _row(env, 5)
        speeds.append(t.f[row, F.SPEED])
        accs.append(t.f[row, F.ACC])
    assert records == [
        {
            "t": 0.5,
            "vehicle": 999,
            "action": "brake",
            "applied": False,
            "deceleration": 3.0,
            "duration": 1.0,
            "why": "vehicle 999 is not on the road at t = 0.5 s",
        },
        {"t": 1.0, "vehicle": 5, "action": "brake", "applied": True, "deceleration": 6.0, "duration": 2.0},
    ]
    accs = np.array(accs)
    # Steps 20..59 are the ticks from t = 1.0 to 3.0 s: at least 6 m/s^2 of braking, unless stopped.
    during = accs[20:60]
    stopped = np.array(speeds[20:60]) <= 6.0 * 0.05
    assert np.all((during <= -6.0 + 1e-9) | stopped)
    assert np.all(accs[:20] > -6.0) and accs[61:].min() > -6.0  # its own driver before and after
    # Its bounds are restored: the driver accelerates again afterwards.
    row = _row(env, 5)
    assert base.road.traffic.f[row, F.ACC_MAX] > 0


def test_a_cut_in_event_triggers_a_cut_in_rogue_and_is_refused_for_others(tmp_path):
    probe = gym.make("rogue-highway-v0", config={"ego_autopilot": True, "prediction": False})
    probe.reset(seed=2)
    t = probe.unwrapped.road.traffic
    alive = t.i[:, I.ALIVE] == 1
    cutter = int(t.i[np.flatnonzero(alive & (t.i[:, I.KIND] == KIND_CODE["cutin"]))[0], I.VID])
    normal = int(t.i[np.flatnonzero(alive & (t.i[:, I.KIND] == KIND_CODE["normal"]))[1], I.VID])
    events = [
        {"t": 0.2, "vehicle": cutter, "action": "cut_in"},
        {"t": 0.2, "vehicle": normal, "action": "cut_in"},
    ]
    path = tmp_path / "cut.json"
    path.write_text(json.dumps({"ego_autopilot": True, "prediction": False, "events": events}))
    env = gym.make("rogue-highway-v0", config=load_config(path))
    env.reset(seed=2)
    records = []
    for _ in range(10):
        _, _, _, _, info = env.step(None)
        records += info.get("scripted_events", [])
    assert [r["applied"] for r in records] == [True, False]
    assert records[1]["why"] == f"vehicle {normal} is not a cut-in rogue"
    # The rogue's next attempt was due at once: it has made it (a cut-in, or a new wait drawn).
    row = _row(env, cutter)
    tf = env.unwrapped.road.traffic.f
    assert tf[row, F.CUT_NEXT] > 0.2 or env.unwrapped.road.traffic.i[row, I.CUTTING]


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        ("a.toml", "lane_count = 3\n", "unknown config key 'lane_count'; did you mean 'lanes_count'?"),
        ("a.toml", "lanes_count = 0\n", "'lanes_count'"),
        ("a.toml", "lanes_count = [3\n", "not valid TOML"),
        ("a.json", '{"lanes_count": 3,}', "not valid JSON"),
        ("a.json", "[1, 2]", "expected a table of config keys, got list"),
        ("a.yaml", "lanes_count: 3\n", "expected a .toml or .json file"),
        ("a.toml", '[prediction]\nweights = "nowhere.npz"\n', "'prediction.weights'"),
        ("a.toml", "[prediction]\nhorizon = -1\n", "'prediction.horizon' = -1"),
        ("a.toml", '[[events]]\nt = 1\nvehicle = 2\naction = "swerve"\n', "'events[0].action': 'swerve'"),
        ("a.toml", '[[events]]\nt = 1\nvehicle = 2\naction = "brake"\n', "'events[0].deceleration': missing"),
        (
            "a.toml",
            '[[events]]\nt = -1\nvehicle = 2\naction = "cut_in"\n',
            "'events[0].t': -1 is out of range",
        ),
        (
            "a.toml",
            '[[events]]\nt = 1\nvehicle = true\naction = "cut_in"\n',
            "'events[0].vehicle': True: expected a vehicle_id",
        ),
        (
            "a.toml",
            '[[events]]\nt = 1\nvehicle = 2\naction = "brake"\ndeceleration = 30\nduration = 1\n',
            "'events[0].deceleration': 30 is out of range",
        ),
        (
            "a.toml",
            '[[events]]\nt = 1\nvehicle = 2\naction = "cut_in"\nduration = 1\n',
            "'events[0].duration': unknown for action 'cut_in'",
        ),
    ],
)
def test_scenario_file_errors_are_one_line_naming_the_file_and_key(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value).startswith(f"scenario file {path}: ")
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_missing_scenario_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"scenario file .*nope.toml: no such file"):
        load_config(tmp_path / "nope.toml")


def test_events_given_directly_in_the_config_are_checked_too():
    with pytest.raises(ConfigError, match=r"config key 'events': expected a list of events, got dict"):
        gym.make("rogue-highway-v0", config={"events": {"t": 1}})


CLI_SCENARIO = """
lanes_count = 3
duration = 30
normal_vehicles_count = 20
rogue_vehicles_count = 4

[[events]]
t = 0.5
vehicle = 3
action = "brake"
deceleration = 5.0
duration = 1.0
"""


@pytest.mark.slow
def test_generate_and_render_take_a_scenario_file(tmp_path, capsys):
    from roguesim import dataset
    from roguesim.cli import main

    path = tmp_path / "s.toml"
    path.write_text(CLI_SCENARIO)
    out = tmp_path / "data"
    # The file's duration is a default; --duration overrides it.
    assert (
        main(["generate", "--out", str(out), "--config", str(path), "--duration", "2", "--no-progress"]) == 0
    )
    table = dataset.read_dataset(out).to_pandas()
    assert table.frame.max() == 40 and set(table.lane) <= {0, 1, 2}
    assert table.vehicle_id.nunique() == 1 + 20 + 4
    settings = json.loads((out / "_dataset.json").read_text())["settings"]
    assert settings["normals"] == 20 and settings["env_config"]["events"][0]["vehicle"] == 3
    braking = table[(table.vehicle_id == 3) & (table.frame.between(11, 29))]
    assert (braking.acceleration <= -5.0 + 1e-9).all()

    bad = tmp_path / "bad.toml"
    bad.write_text("ego_autopilot = false\n")
    assert main(["generate", "--out", str(tmp_path / "x"), "--config", str(bad), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"scenario file {bad}: 'ego_autopilot' is set by the generator itself" in err
    assert not (tmp_path / "x").exists()

    video = tmp_path / "clip.mp4"
    code = main(["render", "--out", str(video), "--config", str(path), "--seconds", "0.5", "--no-progress"])
    assert code == 0 and video.stat().st_size > 0
