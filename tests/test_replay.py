"""Replay of recorded traffic (envs/replay*.py): positions as recorded, appearance and departure,
the road built from the recording, reactive switching, predictions and refusals of bad files."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import NGSIM_SAMPLE

from roguesim import envs
from roguesim.envs import ConfigError, RogueHighwayEnv
from roguesim.envs.replay_ngsim import NGSIM_COLUMNS, read_rows, recording_windows
from roguesim.envs.replay_source import ArraySource
from roguesim.envs.traffic_arrays import F, I
from roguesim.predictor.ngsim import FEET

SAMPLE = NGSIM_SAMPLE  # beside the repository in development; tests using it skip without it
LANE_FT = 12.0
HEADER = (
    "Vehicle_ID",
    "Frame_ID",
    "Local_X",
    "Local_Y",
    "v_Length",
    "v_Width",
    "v_Class",
    "Lane_ID",
    "v_Vel",
)


def write_ngsim(path: Path, tracks: list[dict], header: tuple[str, ...] = HEADER) -> Path:
    """An NGSIM-format CSV: each track {id, frames, y_ft (Local_Y per frame), lane (per frame or one),
    length_ft}; Local_X at the lane's centre plus an optional x_ft offset per frame."""
    with open(path, "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(header)
        for tr in tracks:
            frames = np.asarray(tr["frames"])
            lanes = np.broadcast_to(np.asarray(tr["lane"]), frames.shape)
            x_ft = (lanes - 0.5) * LANE_FT + np.broadcast_to(np.asarray(tr.get("x_ft", 0.0)), frames.shape)
            y_ft = np.asarray(tr["y_ft"], dtype=float)
            for f, x, y, lane in zip(frames, x_ft, y_ft, lanes):
                row = {
                    "Vehicle_ID": tr["id"],
                    "Frame_ID": int(f),
                    "Local_X": f"{x:.3f}",
                    "Local_Y": f"{y:.3f}",
                    "v_Length": tr.get("length_ft", 15.0),
                    "v_Width": 6.0,
                    "v_Class": tr.get("vclass", 2),
                    "Lane_ID": int(lane),
                    "v_Vel": 60.0,
                }
                out.writerow([row.get(h, 0) for h in header])
    return path


def straight(vid: int, lane: int, y0_ft: float, speed_ft: float, frames: range, **extra) -> dict:
    f = np.asarray(frames)
    return {"id": vid, "frames": f, "lane": lane, "y_ft": y0_ft + speed_ft * 0.1 * (f - f[0]), **extra}


@pytest.fixture
def small_file(tmp_path: Path) -> Path:
    """Three lanes, five vehicles over 6 s; vehicle 4 enters at 1 s and vehicle 5 leaves at 4 s;
    vehicle 3 changes lanes (Local_X moves across)."""
    frames = range(1000, 1061)
    lane_change = np.linspace(0.0, LANE_FT, 61)
    tracks = [
        straight(1, 1, 400.0, 80.0, frames),
        straight(2, 2, 300.0, 90.0, frames, length_ft=55.0, vclass=3),
        straight(3, 1, 200.0, 85.0, frames, x_ft=lane_change),
        straight(4, 3, 150.0, 95.0, range(1010, 1061)),
        straight(5, 3, 500.0, 70.0, range(1000, 1041)),
    ]
    tracks[2]["lane"] = np.where(lane_change > LANE_FT / 2, 2, 1)
    return write_ngsim(tmp_path / "small.csv", tracks)


def replay_env(path: Path, **replay) -> RogueHighwayEnv:
    config = {
        "replay": {"ngsim": str(path), **replay},
        "prediction": False,
        "ego_autopilot": True,
        "terminate_on_ego_crash": False,
    }
    return RogueHighwayEnv(config=config)


def table_positions(env: RogueHighwayEnv) -> dict[int, tuple[float, float]]:
    t = env.road.traffic
    rows = t.alive_rows()
    rows = rows[rows != 0]
    return {int(t.i[r, I.VID]): (float(t.f[r, F.X]), float(t.f[r, F.Y])) for r in rows}


def file_positions(path: Path, env: RogueHighwayEnv) -> dict[int, dict[int, tuple[float, float]]]:
    """frame -> vehicle -> (x, y) in the road frame, computed from the file's own columns."""
    rec = env.replay.rec
    out: dict[int, dict[int, tuple[float, float]]] = {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            row = {k.lower(): v for k, v in row.items()}
            length = float(row["v_length"]) * FEET
            x = float(row["local_y"]) * FEET - length / 2 + rec.x_shift
            y = float(row["local_x"]) * FEET + rec.y_shift
            out.setdefault(int(row["frame_id"]), {})[int(row["vehicle_id"])] = (x, y)
    return out


def check_replay_matches(path: Path, start: float, first_frame: int) -> int:
    """Step a non-reactive replay to its end; every recorded frame's vehicles, and their positions
    within 0.05 m. Returns the number of frames checked."""
    env = replay_env(path, start=start)
    env.reset(seed=0)
    expected = file_positions(path, env)
    frame0 = first_frame + int(round(start / 0.1))
    checked, tick, done = 0, 0, False
    while True:
        if tick % 2 == 0:
            want = expected[frame0 + tick // 2]
            got = table_positions(env)
            assert set(got) == set(want), (tick, sorted(set(got) ^ set(want)))
            err = max(np.hypot(got[v][0] - want[v][0], got[v][1] - want[v][1]) for v in want)
            assert err < 0.05, (tick, err)
            checked += 1
        if done:
            break
        _, _, _, truncated, info = env.step(None)
        tick += 1
        done = truncated
    assert info["replay"]["finished"]
    return checked


def test_small_file_replays_as_recorded(small_file: Path) -> None:
    assert check_replay_matches(small_file, 0.0, 1000) == 61


def test_positions_are_interpolated_between_samples_and_vehicles_come_and_go(small_file: Path) -> None:
    env = replay_env(small_file)
    env.reset(seed=0)
    assert env.replay.rec.lanes == 3
    assert env.replay.rec.lane_width == pytest.approx(LANE_FT * FEET, abs=1e-9)
    assert env.road.network.get_lane(("0", "1", 2)).width == pytest.approx(LANE_FT * FEET)
    assert 4 not in table_positions(env) and 5 in table_positions(env)
    before = table_positions(env)
    env.step(None)  # 0.05 s: halfway to the next 10 Hz sample
    mid = table_positions(env)
    env.step(None)
    after = table_positions(env)
    for vid in (1, 2, 3):
        assert mid[vid][0] == pytest.approx((before[vid][0] + after[vid][0]) / 2, abs=1e-9)
        assert mid[vid][1] == pytest.approx((before[vid][1] + after[vid][1]) / 2, abs=1e-9)
    t = env.road.traffic
    row = int(np.flatnonzero(t.i[:, I.VID] == 1)[0])
    assert t.f[row, F.SPEED] == pytest.approx(80.0 * FEET, rel=1e-9)
    assert t.i[row, I.EXTERNAL] == 1
    for _ in range(18):
        env.step(None)
    assert 4 in table_positions(env)  # entered at 1 s
    for _ in range(62):
        env.step(None)
    assert 5 not in table_positions(env)  # left after 4 s
    truck = int(np.flatnonzero(t.i[:, I.VID] == 2)[0])
    assert t.f[truck, F.LENGTH] == pytest.approx(55.0 * FEET)
    assert env.road.view(truck).vehicle_class == "heavy_truck"


def test_start_and_vehicle_filter(small_file: Path) -> None:
    env = replay_env(small_file, start=2.0, vehicles=[1, 4])
    env.reset(seed=0)
    assert set(table_positions(env)) == {1, 4}
    want = file_positions(small_file, env)[1020]
    got = table_positions(env)
    assert got[4][0] == pytest.approx(want[4][0], abs=1e-9)
    steps = 0
    while not env.step(None)[3]:
        steps += 1
    assert steps + 1 == 80  # 4 s of recording left at 20 Hz


def test_ego_starts_in_a_gap_and_is_driven_as_usual(small_file: Path) -> None:
    env = RogueHighwayEnv(config={"replay": {"ngsim": str(small_file)}, "prediction": False})
    obs, info = env.reset(seed=0)
    assert info["replay"]["recorded"] == 4
    ego = env.vehicle
    for vid, (x, y) in table_positions(env).items():
        assert np.hypot(x - ego.position[0], y - ego.position[1]) > 5.0, vid
    obs2, *_ = env.step(3)  # FASTER: the action type acts on the ego as on the synthetic road
    assert obs2.shape == obs.shape
    assert env.vehicle.position[0] > ego.position[0] - 1e-9


@pytest.mark.skipif(not SAMPLE.is_file(), reason="the NGSIM sample is not on this machine")
def test_ngsim_sample_every_window_replays_within_5_cm() -> None:
    rows = read_rows(SAMPLE)
    first = int(rows.cols["frame"].min())
    windows = recording_windows(rows)
    assert len(windows) == 8
    frames = sum(check_replay_matches(SAMPLE, start, first) for start, _ in windows)
    assert frames == len(np.unique(rows.cols["frame"]))


def chase_file(tmp_path: Path) -> Path:
    """A fast recorded car behind a slow one in lane 2, with room for the ego between them, and a
    car in each other lane: the fast one runs into whatever sits in that gap."""
    frames = range(0, 101)
    return write_ngsim(
        tmp_path / "chase.csv",
        [
            straight(1, 2, 200.0, 100.0, frames),  # fast follower
            straight(2, 2, 450.0, 40.0, frames),  # slow leader
            straight(3, 1, 300.0, 60.0, frames),
            straight(4, 3, 300.0, 60.0, frames),
        ],
    )


def test_reactive_vehicle_switches_to_a_driver_instead_of_hitting_the_ego(tmp_path: Path) -> None:
    path = chase_file(tmp_path)
    env = replay_env(path, reactive=False)
    env.reset(seed=0)
    assert env.vehicle.lane_index[2] == 1
    crashed = False
    for _ in range(100):
        crashed |= bool(env.step(None)[4]["collisions"])
    assert crashed  # the recorded car drives through the ego
    env = replay_env(path, reactive=True)
    env.reset(seed=0)
    switched, collisions = [], []
    for _ in range(100):
        info = env.step(None)[4]
        switched += info["replay"]["switched"]
        collisions += info["collisions"]
    assert switched == [1]
    assert collisions == []
    t = env.road.traffic
    row = int(np.flatnonzero(t.i[:, I.VID] == 1)[0])
    assert t.i[row, I.EXTERNAL] == 0 and t.i[row, I.HUMAN] == 1  # an IDM/MOBIL driver now
    assert info["replay"]["switched_total"] == 1


def test_non_reactive_replay_ignores_the_ego(tmp_path: Path) -> None:
    path = chase_file(tmp_path)
    env = replay_env(path)
    env.reset(seed=0)
    expected = file_positions(path, env)
    for tick in range(1, 101):
        env.step(None)
        if tick % 2 == 0:
            got = table_positions(env)
            assert max(abs(got[v][0] - expected[tick // 2][v][0]) for v in (1, 2, 3, 4)) < 1e-9


def test_predict_all_and_injected_rogues(tmp_path: Path) -> None:
    path = chase_file(tmp_path)
    env = RogueHighwayEnv(
        config={"replay": {"ngsim": str(path), "predict": "all", "rogues": 2}, "ego_autopilot": True}
    )
    env.reset(seed=0)
    snap = envs.traffic_snapshot(env)
    rogues = snap.vehicle_id[(snap.behaviour != "recorded") & snap.is_rogue]
    assert rogues.size == 2 and (rogues > 4).all()
    for _ in range(70):
        info = env.step(None)[4]
    p = info["predictions"]
    tracked = set(p["ids"][p["ready"]].tolist()) if isinstance(p, dict) else set(p.ids[p.ready].tolist())
    assert {1, 2, 3, 4} <= tracked
    env = RogueHighwayEnv(config={"replay": {"ngsim": str(path)}, "ego_autopilot": True})
    env.reset(seed=0)
    for _ in range(70):
        info = env.step(None)[4]
    p = info["predictions"]
    ids = p["ids"] if isinstance(p, dict) else p.ids
    assert len(ids) == 0  # "rogues": recorded vehicles are not predicted


def test_rl_wrapper_runs_on_replay(small_file: Path) -> None:
    env = gym.make(
        "rogue-highway-predictions-v0", config={"replay": {"ngsim": str(small_file), "predict": "all"}}
    )
    obs, _ = env.reset(seed=0)
    for _ in range(80):
        obs2, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.isfinite(reward)
        if terminated or truncated:
            break
    assert type(obs2) is type(obs)
    env.close()


def test_array_source(tmp_path: Path) -> None:
    times = np.repeat(np.arange(40) * 0.05, 2)
    vid = np.tile([1, 2], 40)
    x = np.where(vid == 1, 100.0, 160.0) + 25.0 * times
    source = ArraySource(
        "arrays", times, vid, x, np.where(vid == 1, 0.0, 4.0), np.full(80, 5.0), np.full(80, 2.0),
        np.array(["car"] * 80), 0.05, 2, 4.0,
    )  # fmt: skip
    env = RogueHighwayEnv(config={"replay": {"source": source}, "prediction": False, "ego_autopilot": True})
    env.reset(seed=0)
    env.step(None)
    got = table_positions(env)
    assert got[1][0] == pytest.approx(100.0 + 25.0 * 0.05) and got[2][1] == pytest.approx(4.0)


# ----- bad files: one line naming the file and the vehicle, nothing built ---------------------------------


def bad_cases(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    frames = range(0, 30)
    ok = [straight(1, 1, 100.0, 80.0, frames), straight(2, 2, 100.0, 80.0, frames)]
    gap = [straight(1, 1, 100.0, 80.0, frames), straight(2, 2, 100.0, 80.0, [*range(0, 10), *range(12, 30)])]
    overlap = [straight(1, 1, 100.0, 80.0, frames), straight(7, 1, 105.0, 80.0, frames)]
    off_road = [
        straight(1, 1, 100.0, 80.0, frames),
        *(straight(v, 2, 40.0 * v, 80.0, frames) for v in (2, 3)),
        straight(9, 2, 400.0, 80.0, frames, x_ft=90.0),
    ]
    many_lanes = [straight(1, 1, 100.0, 80.0, frames), straight(5, 40, 100.0, 80.0, frames)]
    return {
        "unknown column": (write_ngsim(tmp_path / "col.csv", ok, (*HEADER, "Speed_mph")), "'Speed_mph'"),
        "gap": (write_ngsim(tmp_path / "gap.csv", gap), "vehicle 2: its track has a gap"),
        "overlap": (write_ngsim(tmp_path / "overlap.csv", overlap), "vehicles 1 and 7 overlap at the start"),
        "off road": (write_ngsim(tmp_path / "off.csv", off_road), "vehicle 9 at y ="),
        "lanes": (write_ngsim(tmp_path / "lanes.csv", many_lanes), "vehicle 5: Lane_ID 40"),
    }


@pytest.mark.parametrize("case", ["unknown column", "gap", "overlap", "off road", "lanes"])
def test_bad_files_are_refused_in_one_line(tmp_path: Path, case: str) -> None:
    path, words = bad_cases(tmp_path)[case]
    with pytest.raises(ConfigError) as err:
        gym.make("rogue-highway-v0", config={"replay": {"ngsim": str(path)}, "prediction": False})
    message = str(err.value)
    assert "\n" not in message and str(path) in message and words in message, message


def test_bad_settings_name_the_key(small_file: Path) -> None:
    cases = [
        ({"ngsim": str(small_file), "reactiv": True}, "did you mean 'replay.reactive'"),
        ({"ngsim": str(small_file), "start": -1.0}, "'replay.start'"),
        ({"ngsim": str(small_file), "start": 99.0}, "has no frame then"),
        ({"ngsim": str(small_file), "predict": "some"}, "'replay.predict'"),
        ({"ngsim": str(small_file), "vehicles": [42]}, "vehicle 42 is not recorded"),
        ({"start": 0.0}, "exactly one of"),
        ({"ngsim": str(small_file.with_name("missing.csv"))}, "does not exist"),
    ]
    env = RogueHighwayEnv(config={"prediction": False})
    for replay, words in cases:
        with pytest.raises(ConfigError) as err:
            env.reset(options={"config": {"replay": replay}})
        assert words in str(err.value), (replay, str(err.value))
        assert env.config["replay"] is None  # refused: the env keeps its config


def test_known_columns_include_the_sample_layout() -> None:
    names = {c.lower() for c in NGSIM_COLUMNS}
    for column in ("Vehicle_ID", "v_length", "Location", "O_Zone", "Time_Headway"):
        assert column.lower() in names


def test_dataset_episode_replays_as_recorded(tmp_path: Path) -> None:
    from roguesim.dataset import read_dataset
    from roguesim.generate import GenerateSettings, generate_dataset

    data = tmp_path / "data"
    generate_dataset(
        data, GenerateSettings(episodes=1, duration=3.0, rogues=2, normals=12, seed=3, fmt="csv")
    )
    table = read_dataset(data).to_pandas()
    env = RogueHighwayEnv(
        config={
            "replay": {"data": str(data), "episode": 0},
            "prediction": False,
            "ego_autopilot": True,
            "terminate_on_ego_crash": False,
        }
    )
    env.reset(seed=0)
    recorded_ego = int(table.vehicle_id.max()) + 1  # the dataset's ego replays under the next id
    shift = env.replay.rec.x_shift
    frames = 0
    while True:
        frame = table[table.frame == frames]
        want = {
            (recorded_ego if v == 0 else int(v)): (x + shift, y)
            for v, x, y in zip(frame.vehicle_id, frame.x, frame.y)
        }
        got = table_positions(env)
        assert set(got) == set(want)
        assert max(np.hypot(got[v][0] - want[v][0], got[v][1] - want[v][1]) for v in want) < 1e-9
        if env.step(None)[3]:
            break
        frames += 1
    assert frames + 1 == 60
    with pytest.raises(ConfigError, match="episode 4 not found"):
        env.reset(options={"config": {"replay": {"data": str(data), "episode": 4}}})


def test_render_draws_a_replayed_ngsim_file(small_file: Path, tmp_path: Path) -> None:
    from roguesim.clip import render_video

    out = tmp_path / "replay.mp4"
    result = render_video(
        out, seconds=1.0, replay={"ngsim": str(small_file), "predict": "all"}, weights="ngsim"
    )
    assert out.is_file() and result.frames == 20


def test_render_cli_refuses_a_bad_ngsim_file_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from roguesim.cli import main

    path, _ = bad_cases(tmp_path)["gap"]
    out = tmp_path / "x.mp4"
    assert main(["render", "--ngsim", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vehicle 2: its track has a gap" in err and str(path) in err
    assert not out.exists()


def weaving_file(tmp_path: Path) -> Path:
    """Four vehicles over 12 s whose speeds and lateral positions wave: CV's errors are not zero."""
    frames = np.arange(0, 121)
    tracks = []
    for v in range(4):
        t = frames * 0.1
        y_ft = 100.0 + 120.0 * v + 80.0 * t + 15.0 * np.sin(0.8 * t + v)
        tracks.append(
            {"id": v + 1, "frames": frames, "lane": v % 3 + 1, "y_ft": y_ft, "x_ft": np.sin(0.5 * t + v)}
        )
    return write_ngsim(tmp_path / "weave.csv", tracks)


def test_live_accuracy_on_replay_equals_evaluate_where_the_inputs_are_the_same(tmp_path: Path) -> None:
    from roguesim.envs.replay_accuracy import replay_accuracy

    result = replay_accuracy(weaving_file(tmp_path))
    live, offline = result["live"], result["offline"]
    assert live["count"][-1] == offline["windows"] == 4 * (121 - 80 + 1)
    assert live["cv"][-1] == pytest.approx(offline["cv"][-1], rel=0, abs=1e-6)
    assert offline["cv"][-1] > 0.5  # a real error, not two zeros
    assert live["count"][0] > offline["windows"]  # live also scores 1 s ahead near a track's end


@pytest.mark.skipif(not SAMPLE.is_file(), reason="the NGSIM sample is not on this machine")
def test_live_accuracy_equals_evaluate_on_every_window_of_the_sample() -> None:
    from roguesim.envs.replay_accuracy import replay_accuracy

    for start, _ in recording_windows(read_rows(SAMPLE)):
        result = replay_accuracy(SAMPLE, start)
        live, offline = result["live"], result["offline"]
        assert live["count"][-1] == offline["windows"], start
        assert live["cv"][-1] == pytest.approx(offline["cv"][-1], rel=0, abs=1e-6), start


def test_reset_replays_again_and_copies_continue_the_same_episode(tmp_path: Path) -> None:
    import copy
    import pickle

    env = replay_env(chase_file(tmp_path), reactive=True, rogues=1)
    env.reset(seed=4)
    replay = env.replay
    first = [table_positions(env) for _ in range(40) if env.step(None)]
    env.reset(seed=4)
    assert env.replay is replay  # the recording is read once
    again = [table_positions(env) for _ in range(40) if env.step(None)]
    assert first == again
    env.reset(seed=4)
    for _ in range(20):
        env.step(None)
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for _ in range(20):
        env.step(None)
        for twin in twins:
            twin.step(None)
    assert all(table_positions(twin) == table_positions(env) == first[-1] for twin in twins)
