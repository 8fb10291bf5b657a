"""Property-based: the loaders (NGSIM CSV/.txt, weights .npz, dataset metadata and tracks) meet any
content, however malformed, with their package's own error type and a one-line message, never
another exception. (The dataset owner fuzzes the episode data files: tests/test_dataset.py.)"""

from __future__ import annotations

import io
import json
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
from conftest import NGSIM_HEADER
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from roguesim import dataset
from roguesim.errors import RoguesimError
from roguesim.predictor import MNNParams, PredictorError, load_weights, save_weights
from roguesim.predictor.ngsim import load_ngsim

FUZZ = settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

# ------------------------------------------------------------------------------------------ NGSIM

HEADER = NGSIM_HEADER


def _ngsim_rows(vehicles: int = 2, frames: int = 12) -> list[str]:
    return [
        f"{v},{f},{frames},{1118847000000 + 100 * f},{6.0 + 0.01 * f},{100.0 + 4.0 * f},40,2,us-101"
        for v in range(1, vehicles + 1)
        for f in range(frames)
    ]


VALID_NGSIM = "\n".join([HEADER, *_ngsim_rows()]) + "\n"
VALID_TXT = (
    "\n".join(
        " ".join(str(x) for x in (v, f, 12, 0, 6.0, 100.0 + 4 * f, 0, 0, 15, 6, 2, 40, 0, 2, 0, 0, 0, 0))
        for v in (1, 2)
        for f in range(12)
    )
    + "\n"
)
# Tokens a hand-edited or damaged CSV tends to contain.
TOKENS = st.sampled_from(
    [
        "",
        ",",
        "\n",
        "\r\n",
        " ",
        "\t",
        '"',
        "nan",
        "NaN",
        "inf",
        "-inf",
        "1e999",
        "abc",
        "-1",
        "0",
        "1.5",
        "9" * 30,
        "\x00",
        "\ufeff",
        "é",
        "Vehicle_ID",
        "Frame_ID",
        "Local_X",
        "Local_Y",
        "Location",
    ]
)


def _check_ngsim(path: Path, min_duration: float) -> None:
    try:
        data = load_ngsim(path, min_duration=min_duration)
    except PredictorError as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert data.tracks and all(np.all(np.isfinite(t.positions)) for t in data.tracks)
        assert data.rows >= sum(len(t) for t in data.tracks)


@FUZZ
@given(
    base=st.sampled_from([VALID_NGSIM, VALID_TXT]),
    edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 8), TOKENS), min_size=1, max_size=6),
    cut=st.floats(0.0, 1.0),
    min_duration=st.sampled_from([0.0, 0.5, 8.0]),
)
@example(base=VALID_NGSIM, edits=[(0.0, 0, ",")], cut=1.0, min_duration=0.0)  # found: IndexError
def test_ngsim_loader_on_damaged_text(tmp_path, base, edits, cut, min_duration):
    """Tokens inserted over stretches of a valid file, then a cut at any point."""
    text = base
    for where, width, token in edits:
        i = int(where * len(text))
        text = text[:i] + token + text[i + width :]
    text = text[: max(1, int(cut * len(text)))] if cut < 0.95 else text
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8")
    _check_ngsim(path, min_duration)


@FUZZ
@given(data=st.binary(max_size=300), prefix=st.sampled_from([b"", HEADER.encode() + b"\n", b"1,2,3,4\n"]))
@example(data=b"\x80", prefix=b"")  # found: UnicodeDecodeError
@example(data=b"\x80", prefix=HEADER.encode() + b"\n")
def test_ngsim_loader_on_arbitrary_bytes(tmp_path, data, prefix):
    """Any bytes at all, including invalid UTF-8, behind an optional plausible first line."""
    path = tmp_path / "fuzz.csv"
    path.write_bytes(prefix + data)
    _check_ngsim(path, 0.0)


field = st.one_of(
    st.integers(-3, 40).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(string.ascii_letters + string.digits + ".-+ ", max_size=6),
)


@FUZZ
@given(
    rows=st.lists(st.lists(field, min_size=0, max_size=10), max_size=30),
    columns=st.permutations(["Vehicle_ID", "Frame_ID", "Local_X", "Local_Y", "Location", "Global_Time"]),
)
def test_ngsim_loader_on_arbitrary_rows(tmp_path, rows, columns):
    """A valid header in any column order over rows of any length and content."""
    path = tmp_path / "rows.csv"
    path.write_text("\n".join([",".join(columns)] + [",".join(r) for r in rows]) + "\n", encoding="utf-8")
    _check_ngsim(path, 0.0)


# ---------------------------------------------------------------------------------------- weights


def _valid_entries() -> dict[str, np.ndarray]:
    """The entries of a valid weights file, as save_weights writes them."""
    with tempfile.TemporaryDirectory() as tmp:
        save_weights(MNNParams.initial(3, seed=1, settings={"warmup": 2}), Path(tmp) / "w.npz")
        with np.load(Path(tmp) / "w.npz") as npz:
            return {k: npz[k] for k in npz.files}


ENTRIES = _valid_entries()


def _npz_bytes(entries: dict[str, np.ndarray], compressed: bool) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **entries)
    return buf.getvalue()


VALID_NPZ = {False: _npz_bytes(ENTRIES, False), True: _npz_bytes(ENTRIES, True)}
_npy = io.BytesIO()
np.save(_npy, np.zeros(3))
VALID_NPY = _npy.getvalue()  # a bare array file, not a weights archive


def _check_weights(path: Path) -> None:
    try:
        params = load_weights(path)
    except PredictorError as exc:
        assert str(exc) and "\n" not in str(exc) and str(path) in str(exc)
    else:
        for name in ("alpha_i", "alpha_h", "alpha_L", "beta"):
            arr = getattr(params, name)
            assert np.all((arr >= 0) & (arr <= 1))
        for name in ("W_i", "F_i", "W_h", "F_h", "norm_scale"):
            assert np.all(np.isfinite(getattr(params, name)))


@FUZZ
@given(
    compressed=st.booleans(),
    edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=0, max_size=6),
    cut=st.floats(0.0, 1.0),
)
@example(compressed=True, edits=[(0.6875, 0)], cut=1.0)  # found: zlib.error
def test_weights_loader_on_damaged_files(tmp_path, compressed, edits, cut):
    """Bytes of a valid (stored or deflated) weights file overwritten here and there, then truncated."""
    data = bytearray(VALID_NPZ[compressed])
    for where, value in edits:
        data[min(int(where * len(data)), len(data) - 1)] = value
    if cut < 0.9:
        data = data[: int(cut * len(data))]
    path = tmp_path / "damaged.npz"
    path.write_bytes(bytes(data))
    _check_weights(path)


@FUZZ
@given(
    data=st.binary(max_size=400),
    magic=st.sampled_from([b"", b"PK\x03\x04", b"\x93NUMPY", b"\x89PNG\r\n\x1a\n"]),
)
@example(data=VALID_NPY[6:], magic=b"\x93NUMPY")  # found: TypeError (np.load returned an array)
@example(data=b"IHDR", magic=b"\x89PNG\r\n\x1a\n")  # np.load's message advised unpickling
def test_weights_loader_on_arbitrary_bytes(tmp_path, data, magic):
    path = tmp_path / "junk.npz"
    path.write_bytes(magic + data)
    _check_weights(path)


any_array = st.one_of(
    hnp.arrays(hnp.scalar_dtypes(), hnp.array_shapes(min_dims=0, max_dims=2, max_side=4)),
    st.sampled_from(
        [
            np.array(np.inf),
            np.array(-np.inf),
            np.array(np.nan),
            np.array(1e300),
            np.array(-1),
            np.array(2),
            np.array(True),
            np.array("1"),
            np.array("{}"),
            np.array(b"x"),
            np.array(10**18),
            np.array(1.5),
        ]
    ),
)


@pytest.mark.slow
@FUZZ
@given(
    changes=st.dictionaries(
        st.sampled_from(sorted(ENTRIES)), st.one_of(st.none(), any_array), min_size=1, max_size=4
    )
)
@example(changes={"format_version": np.array(np.inf)})  # found: OverflowError
@example(changes={"hidden_size": np.array(3.7)})  # was truncated to 3 and accepted
def test_weights_loader_on_arbitrary_entries(tmp_path, changes):
    """Well-formed .npz files whose entries are replaced (or removed) by arrays of any dtype and shape."""
    entries = dict(ENTRIES)
    for key, value in changes.items():
        if value is None:
            entries.pop(key)
        else:
            entries[key] = value
    path = tmp_path / "entries.npz"
    path.write_bytes(_npz_bytes(entries, compressed=False))
    _check_weights(path)


# ---------------------------------------------------------------------------------------- dataset

json_value = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-2, 2**70),
        st.floats(allow_nan=False, allow_infinity=False),
        st.sampled_from(
            [
                "",
                "csv",
                "parquet",
                "episode_000000.csv",
                "../episode_000000.csv",
                "episode_000001.csv",
                "/etc/passwd",
                "x" * 300,
            ]
        ),
    ),
    lambda children: st.one_of(
        st.lists(children, max_size=3), st.dictionaries(st.text(max_size=4), children, max_size=3)
    ),
    max_leaves=6,
)
META_KEYS = [
    "format_version",
    "episode",
    "dt",
    "data_file",
    "data_format",
    "seed",
    "rows",
    "data_bytes",
    "data_sha256",
    "road",
    "config",
]


def _dataset(directory: Path) -> dict:
    directory.mkdir(exist_ok=True)
    table = dataset.synthetic_table(frames=30, n_vehicles=3, n_rogues=2)
    dataset.write_episode(directory, 0, table, {"seed": 4, "dt": 0.05}, "csv")
    return json.loads(dataset.metadata_path(directory, 0).read_text())


@pytest.mark.slow
@FUZZ
@given(
    changes=st.dictionaries(
        st.sampled_from(META_KEYS), st.one_of(st.just("<delete>"), json_value), min_size=1, max_size=4
    ),
    damage=st.one_of(st.none(), st.tuples(st.floats(0.0, 1.0), st.sampled_from(list('{}[]",:0a\\\n')))),
    rogue_only=st.booleans(),
)
@example(changes={"data_file": "x" * 300}, damage=None, rogue_only=True)  # found: OSError (name too long)
def test_dataset_reader_on_arbitrary_metadata(tmp_path, changes, damage, rogue_only):
    """Metadata with keys of any JSON value or removed, optionally with one character broken."""
    directory = tmp_path / "ds"
    meta = _dataset(directory)
    for key, value in changes.items():
        if value == "<delete>":
            meta.pop(key, None)
        else:
            meta[key] = value
    text = json.dumps(meta)
    if damage is not None:
        i = int(damage[0] * (len(text) - 1))
        text = text[:i] + damage[1] + text[i + 1 :]
    dataset.metadata_path(directory, 0).write_text(text)
    try:
        tracks = dataset.load_tracks(directory, rogue_only=rogue_only)
    except (RoguesimError, PredictorError) as exc:
        assert str(exc) and "\n" not in str(exc)
    else:
        assert tracks and all(np.all(np.isfinite(t.positions)) and t.dt > 0 for t in tracks)


# ---------------------------------------------------------------------------- numeric settings

_NUMBER = st.one_of(
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.05, 3600.0, 3600.05, 100_000, 100_001, 1000, 1001, 512, 513]),
)
_BOUNDS = {
    "episodes": (1, 100_000),
    "duration": (0.0, 3600.0),
    "rogues": (0, 1000),
    "normals": (0, 1000),
    "seed": (0, 2**63 - 1),
    "frequency": (1, 1000),
}


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(sorted(_BOUNDS)), value=_NUMBER)
def test_generate_settings_accept_only_bounded_numbers(name, value):
    """Any number for any setting: refused in one line naming `GenerateSettings.<name>`, or inside
    the documented bounds (so no run can ask for unbounded work)."""
    from roguesim.generate import GenerateSettings

    try:
        settings_ = GenerateSettings(**{name: value})
        settings_.validate()
    except RoguesimError as exc:
        assert str(exc).startswith(f"GenerateSettings.{name} = ") and "\n" not in str(exc)
    else:
        lo, hi = _BOUNDS[name]
        v = getattr(settings_, name)
        assert lo <= v <= hi and (name != "duration" or v > 0)
        assert settings_.steps * (settings_.rogues + settings_.normals + 1) <= 3600 * 1000 * 2001


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(
    flag=st.sampled_from(["--episodes", "--duration", "--seed", "--rogues", "--workers"]),
    value=st.one_of(
        st.sampled_from(["nan", "inf", "-inf", "-1", "1e12", "1000000000"]),
        st.floats(allow_nan=False).filter(lambda x: x < 0 or x > 1e6).map(repr),
    ),
)
def test_generate_refuses_absurd_numeric_flags_before_any_work(tmp_path_factory, flag, value):
    """Through the real command line: one line naming the flag, exit 2, nothing created."""
    import subprocess
    import sys

    assume(not (flag == "--seed" and value == "1000000000"))  # a valid seed (seeds go up to 2**63 - 1)

    out = tmp_path_factory.mktemp("flags") / "data"
    proc = subprocess.run(
        [sys.executable, "-m", "roguesim", "generate", "--out", str(out), flag, value, "--no-progress"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()
