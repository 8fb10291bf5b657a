"""Dataset schema, writers and the validating reader, on simulator-free synthetic episodes."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from roguesim import dataset
from roguesim.errors import RoguesimError

DT = 0.05


def _write(
    tmp_path: Path, index: int = 0, fmt: str = "parquet", table: pa.Table | None = None, **kw
) -> pa.Table:
    table = table if table is not None else dataset.synthetic_table(episode=index, **kw)
    dataset.write_episode(tmp_path, index, table, {"seed": 100 + index, "dt": DT}, fmt)
    return table


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_every_column_is_documented_with_si_units():
    docs = dataset.column_docs()
    assert list(docs) == list(dataset.COLUMN_NAMES)
    assert all(d["description"] for d in docs.values())
    assert dataset.units() == {
        "time": "s",
        "x": "m",
        "y": "m",
        "vx": "m/s",
        "vy": "m/s",
        "heading": "rad",
        "speed": "m/s",
        "acceleration": "m/s^2",
        "length": "m",
        "width": "m",
    }
    table = dataset.describe_columns()
    assert all(f"`{name}`" in table for name in dataset.COLUMN_NAMES)


@pytest.mark.parametrize("fmt", dataset.FORMATS)
def test_round_trip_is_exact(tmp_path, fmt):
    table = _write(tmp_path, 0, fmt)
    _write(tmp_path, 1, fmt)
    infos = dataset.list_episodes(tmp_path)
    assert [i.index for i in infos] == [0, 1]
    assert infos[0].seed == 100 and infos[0].dt == DT
    back = dataset.read_episode(infos[0])
    assert back.schema.equals(dataset.SCHEMA)
    assert back.equals(table)
    assert dataset.read_dataset(tmp_path).num_rows == 2 * table.num_rows
    assert dataset.read_dataset(tmp_path, episodes=[1]).column("episode").to_pylist()[0] == 1


@pytest.mark.parametrize("fmt", dataset.FORMATS)
def test_encoding_is_deterministic(fmt):
    a = dataset.encode_table(dataset.synthetic_table(seed=3), fmt)
    b = dataset.encode_table(dataset.synthetic_table(seed=3), fmt)
    c = dataset.encode_table(dataset.synthetic_table(seed=4), fmt)
    assert a == b and a != c


def test_parquet_file_carries_no_writer_metadata(tmp_path):
    _write(tmp_path)
    meta = pq.read_metadata(tmp_path / "episode_000000.parquet")
    keys = set((meta.metadata or {}).keys())
    assert keys <= {b"ARROW:schema"}


def test_metadata_records_data_file_size_and_hash(tmp_path):
    _write(tmp_path)
    meta = json.loads((tmp_path / "_episode_000000.json").read_text())
    data = (tmp_path / "episode_000000.parquet").read_bytes()
    assert meta["data_bytes"] == len(data)
    import hashlib

    assert meta["data_sha256"] == hashlib.sha256(data).hexdigest()
    assert meta["columns"]["x"]["unit"] == "m" and meta["format_version"] == dataset.FORMAT_VERSION
    assert dataset.episode_is_complete(tmp_path, 0, "parquet")
    assert not dataset.episode_is_complete(tmp_path, 0, "csv")
    assert not dataset.episode_is_complete(tmp_path, 1, "parquet")


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        dataset.atomic_write_bytes(tmp_path / "episode_000000.parquet", b"partial")
    assert list(tmp_path.iterdir()) == []


def test_listing_ignores_temporaries_and_episodes_without_metadata(tmp_path):
    _write(tmp_path, 0)
    dead = tmp_path / ".episode_000001.parquet.partial-999999999-0123abcd.parquet"  # no such pid
    live = tmp_path / f".episode_000003.parquet.partial-{os.getpid()}-0123abcd.parquet"  # a writer at work
    dead.write_bytes(b"half")
    live.write_bytes(b"being written")
    (tmp_path / "episode_000002.parquet").write_bytes(b"no metadata yet")
    assert [i.index for i in dataset.list_episodes(tmp_path)] == [0]
    assert dataset.remove_stale_temporaries(tmp_path) == 1
    assert not dead.exists() and live.exists()


def test_load_tracks_keys_positions_and_rogue_filter(tmp_path):
    table = _write(tmp_path, 3, n_vehicles=6, n_rogues=2, frames=50)
    tracks = dataset.load_tracks(tmp_path)
    assert [t.key for t in tracks] == ["episode=3:seed=103:veh=1", "episode=3:seed=103:veh=2"]
    first = tracks[0]
    rows = table.filter(pa.compute.equal(table.column("vehicle_id"), 1))
    np.testing.assert_array_equal(first.positions[:, 0], rows.column("x").to_numpy())
    np.testing.assert_array_equal(first.positions[:, 1], rows.column("y").to_numpy())
    assert first.dt == DT and first.t0 == 0.0 and len(first) == 50
    assert first.meta["behaviour"] == "zigzag" and first.meta["is_rogue"] and first.meta["seed"] == 103
    assert first.meta["vehicle"] == first.key
    assert len(dataset.load_tracks(tmp_path, rogue_only=False)) == 6


def test_load_tracks_splits_a_vehicle_at_a_gap(tmp_path):
    table = dataset.synthetic_table(n_vehicles=3, n_rogues=3, frames=20)
    frame = table.column("frame").to_numpy()
    vid = table.column("vehicle_id").to_numpy()
    gone = (vid == 2) & (frame >= 5) & (frame < 8)
    _write(tmp_path, table=table.filter(pa.array(~gone)))
    tracks = {t.key: t for t in dataset.load_tracks(tmp_path)}
    assert len(tracks["episode=0:seed=100:veh=2"]) == 5
    part = tracks["episode=0:seed=100:veh=2:part=1"]
    assert len(part) == 12 and part.t0 == pytest.approx(8 * DT)
    assert part.meta["vehicle"] == "episode=0:seed=100:veh=2"


def test_load_tracks_without_rogues_is_an_error(tmp_path):
    _write(tmp_path, n_rogues=0)
    with pytest.raises(RoguesimError, match="no rogue vehicle tracks") as exc:
        dataset.load_tracks(tmp_path)
    _one_line(exc)


# ------------------------------------------------------------------------------------- bad input


def test_directory_without_episodes(tmp_path):
    with pytest.raises(RoguesimError, match="no dataset episodes") as exc:
        dataset.load_tracks(tmp_path)
    assert str(tmp_path) in _one_line(exc)
    with pytest.raises(RoguesimError, match="not a directory"):
        dataset.list_episodes(tmp_path / "absent")


def _csv_lines(tmp_path: Path) -> tuple[Path, list[str]]:
    table = dataset.synthetic_table(n_vehicles=3, frames=4)
    path = tmp_path / "episode_000000.csv"
    path.write_bytes(dataset.encode_table(table, "csv"))
    return path, path.read_text().splitlines()


def _edit_csv(path: Path, lines: list[str], line: int, column: str, value: str) -> None:
    header = [h.strip('"') for h in lines[0].split(",")]
    fields = lines[line - 1].split(",")
    fields[header.index(column)] = value
    lines = list(lines)
    lines[line - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


def test_csv_missing_column(tmp_path):
    path, lines = _csv_lines(tmp_path)
    header = lines[0].split(",")
    drop = header.index('"speed"')
    path.write_text("\n".join(",".join(f for i, f in enumerate(ln.split(",")) if i != drop) for ln in lines))
    with pytest.raises(RoguesimError, match=r"missing column 'speed'") as exc:
        dataset.read_episode_file(path)
    assert str(path) in _one_line(exc)


def test_csv_non_numeric_value(tmp_path):
    path, lines = _csv_lines(tmp_path)
    _edit_csv(path, lines, 4, "x", "fast")
    with pytest.raises(RoguesimError, match=r"column 'x' line 4: value 'fast' is not a number") as exc:
        dataset.read_episode_file(path)
    assert str(path) in _one_line(exc)


def test_csv_non_integer_frame(tmp_path):
    path, lines = _csv_lines(tmp_path)
    _edit_csv(path, lines, 3, "frame", "1.5")
    with pytest.raises(RoguesimError, match=r"column 'frame' line 3: value '1.5' is not an integer"):
        dataset.read_episode_file(path)


@pytest.mark.parametrize("value", ["nan", "NaN", "inf"])
def test_csv_nan(tmp_path, value):
    path, lines = _csv_lines(tmp_path)
    _edit_csv(path, lines, 5, "vy", value)
    with pytest.raises(RoguesimError, match=r"column 'vy' row 4: value .* is not finite") as exc:
        dataset.read_episode_file(path)
    assert str(path) in _one_line(exc)


def test_csv_empty_field(tmp_path):
    path, lines = _csv_lines(tmp_path)
    _edit_csv(path, lines, 2, "lane", "")
    with pytest.raises(RoguesimError, match=r"column 'lane' line 2: missing value"):
        dataset.read_episode_file(path)


def test_empty_files(tmp_path):
    for name in ("episode_000000.csv", "episode_000001.parquet"):
        (tmp_path / name).write_bytes(b"")
        with pytest.raises(RoguesimError, match="empty file"):
            dataset.read_episode_file(tmp_path / name)
    (tmp_path / "episode_000002.csv").write_bytes(b"\n\n")
    with pytest.raises(RoguesimError, match="empty file"):
        dataset.read_episode_file(tmp_path / "episode_000002.csv")


def test_header_only_csv_has_no_rows(tmp_path):
    path, lines = _csv_lines(tmp_path)
    path.write_text(lines[0] + "\n")
    with pytest.raises(RoguesimError, match="no rows"):
        dataset.read_episode_file(path)


def test_not_a_parquet_file(tmp_path):
    path = tmp_path / "episode_000000.parquet"
    path.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(RoguesimError, match="not a readable Parquet file") as exc:
        dataset.read_episode_file(path)
    _one_line(exc)


def _parquet_with(tmp_path: Path, name: str, values) -> Path:
    table = dataset.synthetic_table(n_vehicles=3, frames=4)
    arrays = {n: table.column(n) for n in table.column_names}
    if values is None:
        del arrays[name]
    else:
        arrays[name] = values(arrays[name])
    path = tmp_path / "episode_000000.parquet"
    pq.write_table(pa.table(arrays), path)
    return path


def test_parquet_missing_column(tmp_path):
    path = _parquet_with(tmp_path, "heading", None)
    with pytest.raises(RoguesimError, match="missing column 'heading'"):
        dataset.read_episode_file(path)


def test_parquet_non_numeric_column(tmp_path):
    path = _parquet_with(tmp_path, "y", lambda a: pa.array(["left"] * len(a)))
    with pytest.raises(
        RoguesimError, match=r"column 'y' has type string, expected double \(first value 'left'\)"
    ):
        dataset.read_episode_file(path)


def test_parquet_nan_and_null(tmp_path):
    def with_nan(a):
        v = a.to_numpy().copy()
        v[7] = np.nan
        return pa.array(v)

    path = _parquet_with(tmp_path, "speed", with_nan)
    with pytest.raises(RoguesimError, match=r"column 'speed' row 8: value nan is not finite"):
        dataset.read_episode_file(path)
    path = _parquet_with(tmp_path, "lane", lambda a: pa.array([None] + a.to_pylist()[1:], pa.int16()))
    with pytest.raises(RoguesimError, match=r"column 'lane' row 1: missing value"):
        dataset.read_episode_file(path)


def test_integer_widths_are_accepted(tmp_path):
    path = _parquet_with(tmp_path, "lane", lambda a: a.cast(pa.int64()))
    assert dataset.read_episode_file(path).column("lane").type == pa.int16()


def _reordered(tmp_path: Path, order) -> Path:
    table = dataset.synthetic_table(n_vehicles=3, frames=4)
    path = tmp_path / "episode_000000.parquet"
    pq.write_table(table.take(pa.array(order(table.num_rows))), path)
    return path


def test_unsorted_frames(tmp_path):
    path = _reordered(tmp_path, lambda n: list(range(n))[::-1])
    with pytest.raises(
        RoguesimError, match=r"column 'frame' row 4: frames not sorted \(frame 2 after 3\)"
    ) as exc:
        dataset.read_episode_file(path)
    _one_line(exc)


def test_duplicate_frames(tmp_path):
    path = _reordered(tmp_path, lambda n: [0, 1, 1, 2] + list(range(3, n)))
    with pytest.raises(RoguesimError, match=r"row 3: duplicate row for frame 0 vehicle_id 2"):
        dataset.read_episode_file(path)


def test_unsorted_vehicles_within_a_frame(tmp_path):
    path = _reordered(tmp_path, lambda n: [1, 0] + list(range(2, n)))
    with pytest.raises(RoguesimError, match=r"vehicle ids not sorted within frame 0"):
        dataset.read_episode_file(path)


def test_missing_frames(tmp_path):
    path = _reordered(tmp_path, lambda n: [i for i in range(n) if i // 3 != 1])
    with pytest.raises(RoguesimError, match=r"frames missing between 0 and 2"):
        dataset.read_episode_file(path)


def test_time_must_match_frames(tmp_path):
    table = dataset.synthetic_table(n_vehicles=2, frames=4)
    _write(tmp_path, table=table)
    with pytest.raises(RoguesimError, match=r"column 'time' row 3: .* does not match frame 1 x dt 0.1"):
        dataset.read_episode_file(tmp_path / "episode_000000.parquet", dt=0.1)


def test_episode_column_must_match_metadata(tmp_path):
    _write(tmp_path, 0, table=dataset.synthetic_table(episode=5))
    with pytest.raises(RoguesimError, match=r"column 'episode' row 1: value 5, metadata says episode 0"):
        dataset.read_dataset(tmp_path)


_FUZZ = settings(
    max_examples=int(os.environ.get("ROGUESIM_FUZZ_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
_VALID_CSV = dataset.encode_table(dataset.synthetic_table(n_vehicles=2, frames=3), "csv").decode()


@_FUZZ
@given(cut=st.integers(0, len(_VALID_CSV)), junk=st.text(max_size=12), pos=st.integers(0, len(_VALID_CSV)))
def test_reader_fails_only_with_roguesim_error(tmp_path, cut, junk, pos):
    text = _VALID_CSV[:pos] + junk + _VALID_CSV[pos:cut] if pos < cut else _VALID_CSV[:cut] + junk
    path = tmp_path / "episode_000000.csv"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        table = dataset.read_episode_file(path, dt=DT, episode=0)
    except RoguesimError as exc:
        assert "\n" not in str(exc)
    else:
        assert table.schema.equals(dataset.SCHEMA)


_VALID_PARQUET = dataset.encode_table(dataset.synthetic_table(n_vehicles=2, frames=3), "parquet")


@_FUZZ
@given(
    edits=st.lists(
        st.tuples(st.integers(0, len(_VALID_PARQUET) - 1), st.integers(0, 255)), min_size=1, max_size=4
    ),
    cut=st.integers(1, len(_VALID_PARQUET)),
)
def test_parquet_reader_fails_only_with_roguesim_error(tmp_path, edits, cut):
    data = bytearray(_VALID_PARQUET)
    for pos, value in edits:
        data[pos] = value
    path = tmp_path / "episode_000000.parquet"
    path.write_bytes(bytes(data[:cut]))
    try:
        table = dataset.read_episode_file(path, dt=DT, episode=0)
    except RoguesimError as exc:
        assert "\n" not in str(exc)
    else:
        assert table.schema.equals(dataset.SCHEMA)


@pytest.mark.parametrize("fmt", dataset.FORMATS)
def test_a_dataset_directory_opens_with_pandas_and_pyarrow_in_one_line(tmp_path, fmt):
    import pandas as pd
    import pyarrow.dataset as pads

    tables = [_write(tmp_path, i, fmt, frames=15) for i in range(3)]
    (tmp_path / ".roguesim.lock").write_text("123\n")  # a run in progress: hidden too
    expected = pa.concat_tables(tables).to_pandas()
    whole = pads.dataset(tmp_path, format=fmt).to_table().to_pandas()
    whole = whole.sort_values(["episode", "frame", "vehicle_id"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(whole[expected.columns], expected, check_dtype=False)
    if fmt == "parquet":
        frame = pd.read_parquet(tmp_path).sort_values(["episode", "frame", "vehicle_id"])
        pd.testing.assert_frame_equal(frame.reset_index(drop=True)[expected.columns], expected)


def test_units_and_descriptions_travel_in_the_parquet_field_metadata(tmp_path):
    _write(tmp_path, 0)
    schema = pq.read_schema(dataset.data_path(tmp_path, 0, "parquet"))
    for col in dataset.COLUMNS:
        meta = schema.field(col.name).metadata
        assert meta[b"unit"].decode() == col.unit and meta[b"description"].decode() == col.description
    assert schema.field("x").metadata[b"unit"] == b"m" and schema.field("speed").metadata[b"unit"] == b"m/s"


def test_right_handed_frame_negates_the_lateral_axis_only(tmp_path):
    table = dataset.synthetic_table(frames=30, n_rogues=3)
    flipped = dataset.to_right_handed(table)
    for name in dataset.COLUMN_NAMES:
        a, b = table.column(name).to_numpy(), flipped.column(name).to_numpy()
        if name in ("y", "vy", "heading"):
            np.testing.assert_array_equal(b, -a)
        else:
            np.testing.assert_array_equal(a, b)
    # Headings still point along the velocity, and a left lane change (y up in the new frame) turns left.
    vx, vy, h = (flipped.column(n).to_numpy() for n in ("vx", "vy", "heading"))
    np.testing.assert_allclose(np.arctan2(vy, vx), h, atol=1e-12)
    df = dataset.to_right_handed(table.to_pandas())
    np.testing.assert_array_equal(df["y"].to_numpy(), -table.column("y").to_numpy())
    assert table.equals(dataset.synthetic_table(frames=30, n_rogues=3))  # the input is left alone
