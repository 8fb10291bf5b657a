"""Dataset metadata files: every field checked by type and range, a data file changed after it was
written refused by its recorded size, hash or row count, and a CSV with a UTF-8 BOM read the same."""

from __future__ import annotations

import json

import pytest
from conftest import reseal

from roguesim import dataset
from roguesim.errors import RoguesimError

DT = 0.05


def _write(tmp_path, index: int = 0, fmt: str = "parquet", **kw) -> None:
    table = dataset.synthetic_table(episode=index, **kw)
    dataset.write_episode(tmp_path, index, table, {"seed": 100 + index, "dt": DT}, fmt)


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


_GOOD_META = {
    "format_version": 1,
    "episode": 0,
    "dt": 0.05,
    "data_file": "x",
    "data_format": "csv",
    "rows": 10,
    "data_bytes": 100,
    "data_sha256": "0" * 64,
    "seed": 3,
}


def _meta(**changes) -> str:
    meta = {**_GOOD_META, **changes}
    return json.dumps({k: v for k, v in meta.items() if v is not _DROP})


_DROP = object()


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty metadata file"),
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must be a JSON object"),
        ("[" * 50000 + "]" * 50000, "nested deeper than 32 levels"),
        ('{"a": ' * 40 + "1" + "}" * 40, "nested deeper than 32 levels"),
        ("\ufeff" + _meta(format_version=99), "format_version 99 is newer"),  # a BOM is fine
        (_meta(format_version="1"), "'format_version' missing or not an integer"),
        (_meta(format_version=0), "'format_version' = 0"),
        (_meta(dt=0), "key 'dt' must be a positive number of seconds (at most 60), got 0"),
        (_meta(dt=-0.05), "key 'dt' must be a positive"),
        (_meta(dt=1e300), "key 'dt' must be a positive"),
        (_meta(dt="0.05"), "key 'dt' must be a positive"),
        (_meta(dt=True), "key 'dt' must be a positive"),
        (_meta(data_format="xls"), "key 'data_format' is 'xls'"),
        (_meta(episode=_DROP), "key 'episode' missing"),
        (_meta(episode=-1), "key 'episode' must be an integer in 0..10000000, got -1"),
        (_meta(episode=1.0), "key 'episode' must be an integer"),
        (_meta(episode=[0]), "key 'episode' must be an integer"),
        (_meta(rows=_DROP), "key 'rows' missing"),
        (_meta(rows=-1), "key 'rows' must be an integer >= 0, got -1"),
        (_meta(rows=2**60), "key 'rows' must be an integer >= 0"),
        (_meta(data_bytes="100"), "key 'data_bytes' must be an integer"),
        (_meta(data_sha256="abc"), "key 'data_sha256' must be 64 hex digits"),
        (_meta(data_sha256=None), "key 'data_sha256' must be 64 hex digits"),
        (_meta(data_file=7), "key 'data_file' must be a file name"),
        (_meta(data_file="x" * 300), "key 'data_file' must be a file name"),
        (_meta(seed=-4), "key 'seed' must be an integer in [0, 2**63) or null"),
        (_meta(seed=2**64), "key 'seed' must be an integer in [0, 2**63) or null"),
        (_meta(seed="3"), "key 'seed' must be an integer"),
        (_meta(road=[1, 2]), "key 'road' must be a JSON object, got list"),
        (_meta(config="x"), "key 'config' must be a JSON object, got str"),
    ],
)
def test_bad_metadata(tmp_path, text, message):
    (tmp_path / "_episode_000000.json").write_text(text)
    with pytest.raises(RoguesimError) as exc:
        dataset.list_episodes(tmp_path)
    assert message in _one_line(exc)
    assert "_episode_000000.json" in _one_line(exc)


def test_a_csv_with_a_bom_reads_as_the_same_dataset(tmp_path):
    plain, bom = tmp_path / "plain", tmp_path / "bom"
    for d in (plain, bom):
        d.mkdir()
        _write(d, 0, "csv", frames=20)
    data = dataset.data_path(bom, 0, "csv")
    data.write_bytes(b"\xef\xbb\xbf" + data.read_bytes())  # as spreadsheet programs save CSV
    reseal(bom)
    assert dataset.read_dataset(bom).equals(dataset.read_dataset(plain))


@pytest.mark.parametrize("fmt", dataset.FORMATS)
def test_a_changed_data_file_is_refused_by_hash_or_row_count(tmp_path, fmt):
    _write(tmp_path, 0, fmt, frames=30)
    data = dataset.data_path(tmp_path, 0, fmt)
    original = data.read_bytes()
    if fmt == "csv":
        lines = original.decode().splitlines(keepends=True)
        i = len(lines) // 2
        lines[i] = lines[i].replace("normal", "zigzag", 1) if "normal" in lines[i] else lines[i][::-1]
        data.write_text("".join(lines))
        with pytest.raises(RoguesimError, match="SHA-256 differs"):
            dataset.read_dataset(tmp_path)
        # A row removed, and the hash made to match: the recorded row count still tells.
        data.write_text("".join(original.decode().splitlines(keepends=True)[:-1]))
        reseal(tmp_path)
        with pytest.raises(RoguesimError, match="599 rows, but _episode_000000.json records 600"):
            dataset.read_dataset(tmp_path)
    else:
        data.write_bytes(original[:-1] + bytes([original[-1] ^ 1]))
        with pytest.raises(RoguesimError, match="SHA-256 differs"):
            dataset.read_dataset(tmp_path)
        data.write_bytes(original[:-10])
        with pytest.raises(RoguesimError, match="bytes, but _episode_000000.json records"):
            dataset.load_tracks(tmp_path)


def test_metadata_pointing_at_a_missing_data_file(tmp_path):
    _write(tmp_path)
    (tmp_path / "episode_000000.parquet").unlink()
    with pytest.raises(RoguesimError, match=r"data file 'episode_000000.parquet' not found"):
        dataset.list_episodes(tmp_path)


def test_unknown_format_and_columns():
    with pytest.raises(RoguesimError, match="unknown dataset format 'xlsx'"):
        dataset.encode_table(dataset.synthetic_table(frames=2), "xlsx")
    cols = {n: dataset.synthetic_table(frames=2).column(n) for n in dataset.COLUMN_NAMES}
    del cols["width"]
    with pytest.raises(RoguesimError, match="missing column 'width'"):
        dataset.table_from_columns(cols)


# ROGUESIM_FUZZ_EXAMPLES=N runs the two reader fuzz tests below with N examples each (default 60).


@pytest.mark.parametrize("name", ["episode_000000.parquet", "../outside.parquet", "/tmp/elsewhere.parquet"])
def test_metadata_pointing_at_another_file_is_refused_and_not_complete(tmp_path, name):
    """An edited data_file never makes an episode count: not another episode's file (read twice),
    not a file outside the dataset; `generate --resume` does the episode again."""
    _write(tmp_path, 0)
    _write(tmp_path, 1)
    meta_file = dataset.metadata_path(tmp_path, 1)
    meta = json.loads(meta_file.read_text())
    meta["data_file"] = name
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(RoguesimError) as err:
        dataset.list_episodes(tmp_path)
    assert _one_line(err) == (
        f"{meta_file}: key 'data_file' is {name!r}, but episode 1's data file is 'episode_000001.parquet'"
    )
    assert dataset.episode_is_complete(tmp_path, 0, "parquet")
    assert not dataset.episode_is_complete(tmp_path, 1, "parquet")
