"""`roguesim generate`: timing, counts, labels, units, determinism, resume and bad settings."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from roguesim import dataset
from roguesim.cli import main
from roguesim.envs.config import BEHAVIOURS
from roguesim.envs.errors import ConfigError
from roguesim.errors import RoguesimError
from roguesim.generate import (
    PRESETS,
    GenerateSettings,
    episode_seed,
    generate_dataset,
    settings_from_options,
)

SMALL = GenerateSettings(episodes=3, duration=2.0, rogues=4, normals=4, seed=7)


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("small")
    summary = generate_dataset(out, SMALL, workers=1, progress=False)
    assert summary.written == 3 and summary.skipped == 0
    assert summary.rows == dataset.read_dataset(out).num_rows
    return out


@pytest.fixture(scope="module")
def table(small):
    return dataset.read_dataset(small).to_pandas()


def test_files_of_a_dataset(small):
    names = sorted(p.name for p in small.iterdir())
    assert names == ["_dataset.json"] + [f"_episode_00000{i}.json" for i in range(3)] + [
        f"episode_00000{i}.parquet" for i in range(3)
    ]


def test_frames_are_spaced_exactly_dt(small, table):
    for info in dataset.list_episodes(small):
        assert info.dt == 0.05 and info.metadata["frequency_hz"] == 20
        assert info.metadata["frames"] == SMALL.steps + 1 == 41
    for _, ep in table.groupby("episode"):
        frames = np.unique(ep["frame"].to_numpy())
        np.testing.assert_array_equal(frames, np.arange(41))
        times = ep.groupby("frame")["time"].first().to_numpy()
        np.testing.assert_array_equal(times, np.arange(41) / 20)
        np.testing.assert_allclose(np.diff(times), 0.05, rtol=0, atol=1e-12)


def test_vehicle_counts_per_frame(table):
    counts = table.groupby(["episode", "frame"]).size()
    assert (counts == SMALL.rogues + SMALL.normals + 1).all()
    rogues = table[table.is_rogue].groupby(["episode", "frame"]).size()
    assert (rogues == SMALL.rogues).all() and len(rogues) == len(counts)


def test_rogue_labels(table):
    rogue = table[table.is_rogue]
    assert set(rogue.behaviour) == set(BEHAVIOURS)  # 4 rogues, 4 equally weighted behaviours
    normal = table[~table.is_rogue]
    assert set(normal.behaviour) == {"normal", "ego"}
    ego = table[table.behaviour == "ego"]
    assert (ego.vehicle_id == 0).all() and len(ego) == 3 * 41
    # A vehicle keeps its label for the whole episode.
    assert (
        (table.groupby(["episode", "vehicle_id"])[["behaviour", "is_rogue", "vehicle_class"]].nunique() == 1)
        .all()
        .all()
    )


def test_units_position_speed_and_acceleration(table):
    from highway_env.vehicle.controller import ControlledVehicle

    t = table.sort_values(["episode", "vehicle_id", "frame"])
    nxt = t.groupby(["episode", "vehicle_id"]).shift(-1)
    ok = nxt["frame"].notna() & ~nxt["crashed"].astype(bool)
    t, nxt = t[ok], nxt[ok]
    dt = 0.05
    dx, dy = nxt.x - t.x, nxt.y - t.y
    # The centre moves exactly speed * dt per frame (m, m/s, s are consistent) ...
    np.testing.assert_allclose(np.hypot(dx, dy), t.speed * dt, rtol=1e-9, atol=1e-9)
    # ... along the heading plus the bicycle model's slip angle, bounded by the steering limit.
    slip = np.arctan(0.5 * np.tan(ControlledVehicle.MAX_STEERING_ANGLE))
    err = np.abs(dx - t.speed * np.cos(t.heading) * dt)
    assert (err <= t.speed * dt * slip + 1e-9).all()
    # Human lane keeping wanders a little, so "straight" is within 0.01 rad of the road's heading.
    straight = (t.heading.abs() < 0.01) & (nxt.heading.abs() < 0.01)
    assert straight.sum() > 100
    np.testing.assert_allclose(dx[straight], t.speed[straight] * dt, rtol=1e-3)
    np.testing.assert_allclose(t.vx, t.speed * np.cos(t.heading), rtol=1e-12)
    np.testing.assert_allclose(nxt.speed - t.speed, nxt.acceleration * dt, atol=1e-9)
    assert t.speed.between(0, 60).all() and t.length.between(3.9, 16.1).all()


def test_metadata(small):
    infos = dataset.list_episodes(small)
    for info in infos:
        meta = info.metadata
        assert meta["seed"] == episode_seed(7, info.index)
        assert meta["config"]["ego_autopilot"] is True and meta["config"]["terminate_on_ego_crash"] is False
        assert meta["config"]["rogue_vehicles_count"] == 4 and meta["config"]["duration"] == 2.0
        assert set(meta["versions"]) >= {"python", "numpy", "highway-env", "gymnasium", "pyarrow", "roguesim"}
        assert meta["units"]["x"] == "m" and meta["columns"]["speed"]["unit"] == "m/s"
        assert meta["road"]["left_edge_y"] == -2.0 and meta["stopped_early"] is None
    assert len({i.seed for i in infos}) == 3
    manifest = json.loads((small / "_dataset.json").read_text())
    assert manifest["settings"]["seed"] == 7 and manifest["settings"]["episodes"] == 3


def test_episode_seeds_depend_on_base_seed_and_index_only():
    seeds = [episode_seed(0, i) for i in range(100)] + [episode_seed(1, i) for i in range(100)]
    assert len(set(seeds)) == 200 and all(0 <= s < 2**63 for s in seeds)
    assert episode_seed(5, 3) == episode_seed(5, 3)


def test_round_trip_through_the_reader(small, table):
    tracks = dataset.load_tracks(small)
    assert len(tracks) == 3 * SMALL.rogues
    assert len(dataset.load_tracks(small, rogue_only=False)) == 3 * (SMALL.rogues + SMALL.normals + 1)
    track = tracks[0]
    info = dataset.list_episodes(small)[0]
    assert track.key == f"episode=0:seed={info.seed}:veh={track.meta['vehicle_id']}"
    rows = table[(table.episode == 0) & (table.vehicle_id == track.meta["vehicle_id"])].sort_values("frame")
    np.testing.assert_array_equal(track.positions, rows[["x", "y"]].to_numpy())
    assert track.dt == 0.05 and len(track) == 41 and track.meta["behaviour"] in BEHAVIOURS


def test_output_is_byte_identical_whatever_the_worker_count(small, tmp_path):
    generate_dataset(tmp_path / "w2", SMALL, workers=2, progress=False)
    assert _files(tmp_path / "w2") == _files(small)


def test_csv_format_holds_the_same_data(small, tmp_path):
    settings = GenerateSettings(**{**SMALL.__dict__, "episodes": 1, "fmt": "csv"})
    generate_dataset(tmp_path, settings, progress=False)
    assert (tmp_path / "episode_000000.csv").is_file()
    a = dataset.read_dataset(tmp_path)
    b = dataset.read_dataset(small, episodes=[0])
    assert a.equals(b)


def test_different_seeds_give_different_data(small, tmp_path):
    settings = GenerateSettings(**{**SMALL.__dict__, "episodes": 1, "seed": 8})
    generate_dataset(tmp_path, settings, progress=False)
    other = dataset.read_dataset(tmp_path)
    assert not pc.all(
        pc.equal(other.column("x"), dataset.read_dataset(small, episodes=[0]).column("x"))
    ).as_py()


def test_resume_completes_missing_and_corrupt_episodes(small, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(small, out)
    (out / "_episode_000001.json").unlink()  # killed between the data and the metadata renames
    (out / "episode_000002.parquet").unlink()
    (out / "_episode_000002.json").unlink()
    data = bytearray((out / "episode_000000.parquet").read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, different bytes: caught by the recorded hash
    (out / "episode_000000.parquet").write_bytes(bytes(data))
    (out / ".episode_000002.parquet.partial-999999999-0badf00d.parquet").write_bytes(b"left by a killed run")
    summary = generate_dataset(out, SMALL, resume=True, progress=False)
    assert summary.written == 3 and summary.skipped == 0
    assert _files(out) == _files(small)
    again = generate_dataset(out, SMALL, resume=True, progress=False)
    assert again.written == 0 and again.skipped == 3


def test_existing_dataset_needs_resume_and_same_settings(small):
    with pytest.raises(RoguesimError, match="already holds a dataset; set generate_dataset.resume"):
        generate_dataset(small, SMALL, progress=False)
    changed = GenerateSettings(**{**SMALL.__dict__, "rogues": 5})
    with pytest.raises(RoguesimError, match=r"_dataset.json: setting 'rogues' was 4, now 5"):
        generate_dataset(small, changed, resume=True, progress=False)


def test_episode_files_without_manifest_are_refused(tmp_path):
    (tmp_path / "episode_000000.parquet").write_bytes(b"x")
    with pytest.raises(RoguesimError, match="holds episode files"):
        generate_dataset(tmp_path, SMALL, resume=True, progress=False)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"episodes": 0}, r"GenerateSettings.episodes = 0: must be 1\.\.100000"),
        ({"episodes": 10**9}, r"GenerateSettings.episodes = 1000000000: must be 1\.\.100000"),
        (
            {"duration": 7200.0},
            "GenerateSettings.duration = 7200.0: must be a positive number of seconds, at most 3600",
        ),
        ({"duration": float("nan")}, "GenerateSettings.duration = nan"),
        ({"normals": 5000}, r"GenerateSettings.normals = 5000: must be 0\.\.1000"),
        ({"frequency": 10**6}, r"GenerateSettings.frequency = 1000000: must be 1\.\.1000 Hz"),
        ({"rogues": -1}, r"GenerateSettings.rogues = -1: must be 0\.\.1000"),
        ({"rogues": 0, "normals": 0}, "at least one rogue or normal vehicle"),
        ({"duration": 0.0}, "duration = 0.0: must be a positive"),
        ({"duration": 1.01}, "whole number of 0.05 s frames"),
        ({"seed": -3}, r"seed = -3: must be in \[0, 2\*\*63\)"),
        ({"fmt": "xlsx"}, "GenerateSettings.fmt = 'xlsx'"),
        ({"frequency": 0}, "frequency = 0"),
        ({"env_config": {"duration": 5}}, "env_config\\['duration'\\]"),
    ],
)
def test_bad_settings(tmp_path, change, message):
    settings = GenerateSettings(**{**SMALL.__dict__, **change})
    with pytest.raises(RoguesimError, match=message) as exc:
        generate_dataset(tmp_path / "out", settings, progress=False)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_bad_scenario_config_fails_before_any_file(tmp_path):
    settings = GenerateSettings(**{**SMALL.__dict__, "normals": 1000})
    with pytest.raises(ConfigError, match="do not fit"):
        generate_dataset(tmp_path / "out", settings, progress=False)
    assert not (tmp_path / "out").exists()


def test_bad_workers_and_backend(tmp_path):
    with pytest.raises(RoguesimError, match=r"generate_dataset.workers = 0: must be an integer 1\.\.512"):
        generate_dataset(tmp_path, SMALL, workers=0, progress=False)
    with pytest.raises(RoguesimError, match="generate_dataset.backend = 'slurm': unknown"):
        generate_dataset(tmp_path, SMALL, backend="slurm", progress=False)


def test_ray_backend_without_ray_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` raise ImportError
    with pytest.raises(
        RoguesimError, match=r"needs Ray, which is not installed: pip install 'roguesim\[ray\]'"
    ):
        generate_dataset(tmp_path / "out", SMALL, backend="ray", progress=False)
    assert not (tmp_path / "out").exists()


def test_preset_paper_and_explicit_flags():
    paper = settings_from_options(preset="paper")
    assert (paper.rogues, paper.duration, paper.frequency, paper.steps) == (20, 60.0, 20, 1200)
    assert PRESETS["paper"]["rogues"] == 20
    assert settings_from_options(preset="paper", rogues=5, episodes=3).rogues == 5
    with pytest.raises(RoguesimError, match="settings_from_options.preset = 'tiny': unknown"):
        settings_from_options(preset="tiny")


def test_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    args = [
        "generate",
        "--out",
        str(out),
        "--episodes",
        "1",
        "--duration",
        "1",
        "--rogues",
        "2",
        "--normals",
        "2",
        "--seed",
        "3",
        "--no-progress",
        "--format",
        "csv",
    ]
    assert main(args) == 0
    assert "1 episodes (1 written, 0 already complete)" in capsys.readouterr().out
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds a dataset" in err
    assert main(args + ["--resume"]) == 0
    assert "(0 written, 1 already complete)" in capsys.readouterr().out
    assert main(["generate", "--out", str(tmp_path / "bad"), "--rogues", "-2", "--no-progress"]) == 2
    assert "rogues = -2" in capsys.readouterr().err


def test_progress_bars_over_episodes_and_frames(tmp_path, capsys, monkeypatch):
    import roguesim.generate as gen

    monkeypatch.setattr(gen, "LONG_EPISODE_FRAMES", 10)
    settings = GenerateSettings(episodes=2, duration=1.0, rogues=1, normals=1, seed=1)
    generate_dataset(tmp_path, settings, progress=True)
    err = capsys.readouterr().err
    assert "episodes" in err and "2/2" in err and "frames" in err


@pytest.mark.skipif(
    "ray" not in sys.modules and __import__("importlib").util.find_spec("ray") is None,
    reason="Ray is an optional extra",
)
def test_ray_backend_gives_the_same_bytes(small, tmp_path):
    generate_dataset(tmp_path, SMALL, backend="ray", workers=2, progress=False)
    assert _files(tmp_path) == _files(small)


def test_integer_and_float_durations_give_the_same_bytes(tmp_path):
    a = GenerateSettings(episodes=1, duration=1, rogues=1, normals=1)
    b = GenerateSettings(episodes=1, duration=1.0, rogues=1, normals=1)
    generate_dataset(tmp_path / "a", a, progress=False)
    generate_dataset(tmp_path / "b", b, progress=False)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")


def test_seed_rule_in_metadata_is_the_one_used(small):
    info = dataset.list_episodes(small)[1]
    s = np.random.SeedSequence([7, 1]).generate_state(2, np.uint32)
    assert info.seed == ((int(s[1]) << 32) | int(s[0])) >> 1
    assert "SeedSequence([base_seed, episode])" in info.metadata["generator"]["episode_seed_rule"]


def test_resume_refuses_other_code_or_versions(small, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(small, out)
    manifest = json.loads((out / "_dataset.json").read_text())
    assert len(manifest["versions"]["envs-source-sha256"]) == 64
    manifest["versions"]["envs-source-sha256"] = "0" * 64
    (out / "_dataset.json").write_text(json.dumps(manifest))
    with pytest.raises(RoguesimError, match=r"package version 'envs-source-sha256' was '0000"):
        generate_dataset(out, SMALL, resume=True, progress=False)


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_episodes_stream_to_disk_in_chunks_with_the_same_rows(tmp_path, monkeypatch, fmt):
    """A long episode is written chunk by chunk (bounded memory); the rows are those of the
    whole-episode table, and the in-memory encoding (Ray) gives the same bytes."""
    import roguesim.generate_episode as gen

    settings = GenerateSettings(episodes=1, duration=2.0, rogues=3, normals=5, seed=11, fmt=fmt)
    whole, _ = gen.run_episode(settings, 0)
    monkeypatch.setattr(gen, "CHUNK_FRAMES", 7)  # 41 frames: six chunks
    chunks: list = []
    gen.simulate_episode(settings, 0, chunks.append)
    assert len(chunks) == 6 and all(c.num_rows for c in chunks)
    generate_dataset(tmp_path / "d", settings, progress=False)
    streamed = dataset.read_dataset(tmp_path / "d")
    assert streamed.equals(whole)
    if fmt == "parquet":
        assert pq.ParquetFile(dataset.data_path(tmp_path / "d", 0, fmt)).num_row_groups == 6
    in_memory = gen.produce_episode(settings, 0)
    assert in_memory.data == dataset.data_path(tmp_path / "d", 0, fmt).read_bytes()
    assert in_memory.metadata == dataset.metadata_path(tmp_path / "d", 0).read_bytes()


def test_array_rows_and_snapshots_log_the_same_bytes(tmp_path, monkeypatch):
    """Frames are logged as raw rows converted a chunk at a time; forcing the per-frame traffic
    snapshot instead gives the same files."""
    import roguesim.generate_episode as gen

    settings = GenerateSettings(episodes=2, duration=3.0, rogues=6, normals=20, seed=3)
    generate_dataset(tmp_path / "rows", settings, progress=False)
    init = gen._Frames.__init__

    def snapshots_only(self, env):
        init(self, env)
        self.road = None

    monkeypatch.setattr(gen._Frames, "__init__", snapshots_only)
    generate_dataset(tmp_path / "snapshots", settings, progress=False)
    rows, snaps = _files(tmp_path / "rows"), _files(tmp_path / "snapshots")
    assert rows.keys() == snaps.keys() and rows == snaps
    table = pq.read_table(tmp_path / "rows" / sorted(k for k in rows if k.endswith(".parquet"))[0])
    assert set(pc.unique(table["behaviour"]).to_pylist()) <= {"ego", "normal", *BEHAVIOURS}
    assert table.num_rows == 27 * (3 * 20 + 1)
