"""Bad input through the real command line (`python -m roguesim ...` in a subprocess): exit status 2,
exactly one line on stderr naming the file/column/key/value, no traceback, no output left behind.

Every case runs once, two at a time, in a module fixture; each test then checks one case.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from conftest import NGSIM_HEADER, mnn, ngsim_rows, write_dataset, write_lines

from roguesim import dataset
from roguesim.predictor import save_weights

HEADER = NGSIM_HEADER


def weights_variant(path: Path, **changes) -> Path:
    """A valid weights file (hidden size 3) with some entries replaced."""
    save_weights(mnn(), path)
    with np.load(path) as npz:
        entries = {k: npz[k] for k in npz.files}
    entries.update({k: np.asarray(v) for k, v in changes.items()})
    with open(path, "wb") as fh:
        np.savez(fh, **entries)
    return path


dataset_dir = write_dataset


def _header(line: str) -> list[str]:
    return [h.strip('"') for h in line.split(",")]  # the writer quotes the names


def _csv_cell(text: str, row: int, column: str, value: str) -> str:
    lines = text.splitlines()
    col = _header(lines[0]).index(column)
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)
    return "\n".join(lines) + "\n"


def _csv_swap_rows(text: str, a: int, b: int) -> str:
    lines = text.splitlines()
    lines[a], lines[b] = lines[b], lines[a]
    return "\n".join(lines) + "\n"


def _csv_duplicate_row(text: str, row: int) -> str:
    lines = text.splitlines()
    return "\n".join(lines[: row + 1] + [lines[row]] + lines[row + 1 :]) + "\n"


def _csv_drop_column(text: str, column: str) -> str:
    rows = [line.split(",") for line in text.splitlines()]
    col = _header(text.splitlines()[0]).index(column)
    return "\n".join(",".join(r[:col] + r[col + 1 :]) for r in rows) + "\n"


def make_inputs(d: Path) -> None:
    """Every input file the cases below refer to, in directory d."""
    write_lines(d / "good.csv", ngsim_rows(range(1, 9), 100))
    write_lines(d / "short.csv", ngsim_rows(range(1, 9), 30))
    write_lines(d / "mixed.csv", ngsim_rows(range(1, 9), 100) + ngsim_rows(range(20, 26), 30))
    good = ngsim_rows(range(1, 9), 100)
    write_lines(d / "duplicates.csv", good + good[:50])
    write_lines(d / "unsorted.csv", good[::-1])
    write_lines(
        d / "ngsim-no-local-y.csv",
        [",".join(r.split(",")[:5]) for r in good],
        header="Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X",
    )
    bad = list(good)
    bad[5] = _replace_field(bad[5], 5, "abc")  # line 7 of the file, column Local_Y
    write_lines(d / "ngsim-text.csv", bad)
    bad = list(good)
    bad[7] = _replace_field(bad[7], 4, "nan")  # line 9, column Local_X
    write_lines(d / "ngsim-nan.csv", bad)
    (d / "ngsim-empty.csv").write_text("")
    write_lines(d / "ngsim-header-only.csv", [])
    (d / "ngsim-binary.csv").write_bytes(bytes(range(256)) * 4)
    # Weights.
    save_weights(mnn(), d / "w-good.npz")
    save_weights(mnn(dt=0.05), d / "w-20hz.npz")  # the datasets' rate
    raw = (d / "w-good.npz").read_bytes()
    (d / "w-truncated.npz").write_bytes(raw[: len(raw) // 2])
    (d / "w-picture.npz").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(200)))
    (d / "w-random.npz").write_bytes(np.random.default_rng(0).bytes(600))
    np.save(d / "w-array.npy", np.zeros((2, 3)))
    weights_variant(d / "w-shape.npz", W_h=np.zeros((4, 2)))
    weights_variant(d / "w-nan.npz", W_i=np.full((2, 3), np.nan))
    weights_variant(d / "w-inf.npz", F_h=np.full((3, 2), -np.inf))
    weights_variant(d / "w-alpha.npz", alpha_h=np.array([0.0, 1.5, 0.2]))
    weights_variant(d / "w-beta.npz", beta=np.array([-0.25, 0.5]))
    weights_variant(d / "w-version.npz", format_version=np.int64(7))  # 3 is the sequence MNN's format
    # Datasets.
    (d / "ds-empty").mkdir()
    (d / "ds-other-files").mkdir()
    (d / "ds-other-files" / "notes.txt").write_text("not a dataset")
    dataset_dir(d / "ds-short", frames=100)
    mixed = d / "ds-mixed"  # a 10 s episode (6 vehicles) and a 5 s one (6 more)
    dataset_dir(mixed, frames=200)
    short = dataset.synthetic_table(episode=1, frames=100, n_vehicles=6)
    dataset.write_episode(mixed, 1, short, {"seed": 6, "dt": 0.05}, "csv")
    dataset_dir(d / "ds-no-rogues", n_rogues=0)
    dataset_dir(d / "ds-missing-column", edit=lambda t: _csv_drop_column(t, "y"))
    dataset_dir(d / "ds-text", edit=lambda t: _csv_cell(t, 9, "x", "abc"))
    dataset_dir(d / "ds-nan", edit=lambda t: _csv_cell(t, 9, "y", "nan"))
    dataset_dir(d / "ds-unsorted", edit=lambda t: _csv_swap_rows(t, 3, 20))
    dataset_dir(d / "ds-duplicate", edit=lambda t: _csv_duplicate_row(t, 8))
    dataset_dir(d / "ds-empty-file", edit=lambda t: "")
    dataset_dir(d / "ds-truncated", fmt="parquet", edit=lambda b: b[: len(b) // 2])
    dataset_dir(d / "ds-newer")
    # Changed after writing, metadata not updated: refused by size or hash, never scored.
    edited = dataset_dir(
        d / "ds-edited", edit=lambda t: _csv_cell(t, 6, "behaviour", '"zigzag"'), sealed=False
    )
    assert (
        edited.joinpath("episode_000000.csv").stat().st_size
        == dataset.read_metadata(dataset.metadata_path(edited, 0))["data_bytes"]
    )  # a same-size edit: only the hash can tell
    dataset_dir(d / "ds-cut", fmt="parquet", edit=lambda b: b[:-100], sealed=False)
    # A row removed and the file's hash updated to match: the recorded row count still refuses it.
    dataset_dir(d / "ds-removed-row", edit=lambda t: "\n".join(t.splitlines()[:-1]) + "\n")
    deep = dataset_dir(d / "ds-deep-json")
    meta_file = dataset.metadata_path(deep, 0)
    meta_file.write_text(
        meta_file.read_text().replace('"seed": 5', '"seed": 5, "x": ' + "[" * 100000 + "]" * 100000)
    )
    meta_file = dataset.metadata_path(d / "ds-newer", 0)
    meta = json.loads(meta_file.read_text())
    meta["format_version"] = dataset.FORMAT_VERSION + 1
    meta_file.write_text(json.dumps(meta))


def _replace_field(row: str, index: int, value: str) -> str:
    cells = row.split(",")
    cells[index] = value
    return ",".join(cells)


@dataclass(frozen=True)
class Case:
    """One command line, what its single stderr line must contain, and what it must not create."""

    name: str
    argv: tuple[str, ...]
    expect: tuple[str, ...]
    creates: tuple[str, ...] = ()  # output paths (relative to the case directory) that must not appear
    refuse: tuple[str, ...] = field(default=("Traceback",))  # substrings the line must not contain


def _weights(name: str, file: str, *expect: str, refuse: tuple[str, ...] = ("Traceback",)) -> Case:
    return Case(
        f"weights-{name}",
        ("evaluate", "--weights", f"{{d}}/{file}", "--ngsim", "{d}/good.csv", "--plot", "{out}/plot.png"),
        (file, *expect),
        ("plot.png",),
        refuse,
    )


def _ngsim(name: str, file: str, *expect: str, extra: tuple[str, ...] = ()) -> Case:
    return Case(
        f"ngsim-{name}",
        (
            "train",
            "--ngsim",
            f"{{d}}/{file}",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            *extra,
        ),
        expect,
        ("w.npz",),
    )


def _data(name: str, directory: str, *expect: str) -> Case:
    return Case(
        f"dataset-{name}",
        ("train", "--data", f"{{d}}/{directory}", "--out", "{out}/w.npz", "--epochs", "1", "--no-progress"),
        expect,
        ("w.npz",),
    )


def _generate(name: str, *flags: str, expect: tuple[str, ...]) -> Case:
    return Case(
        f"config-{name}", ("generate", "--out", "{out}/data", "--no-progress", *flags), expect, ("data",)
    )


def _render(name: str, *flags: str, expect: tuple[str, ...]) -> Case:
    return Case(
        f"render-{name}",
        ("render", "--out", "{out}/clip.mp4", "--no-progress", "--seconds", "1", "--size", "320x80", *flags),
        expect,
        ("clip.mp4",),
    )


CASES = [
    # Weights: truncated, not a weights file at all, wrong shapes, NaN/inf, coefficients outside
    # [0, 1], a newer format version.
    _weights("truncated", "w-truncated.npz", "not a readable .npz file"),
    _weights(
        "picture", "w-picture.npz", "not a readable .npz file", "zip archive", refuse=("Traceback", "pickle")
    ),
    _weights("random-bytes", "w-random.npz", "not a readable .npz file", refuse=("Traceback", "pickle")),
    _weights("bare-array", "w-array.npy", "not a readable .npz file"),
    _weights("wrong-shape", "w-shape.npz", "array 'W_h' has shape (4, 2), expected (3, 2)"),
    _weights("nan", "w-nan.npz", "array 'W_i' has a non-finite value nan"),
    _weights("inf", "w-inf.npz", "array 'F_h' has a non-finite value -inf"),
    _weights("alpha-outside", "w-alpha.npz", "alpha_h[1] = 1.5 is outside [0, 1]"),
    _weights("beta-outside", "w-beta.npz", "beta[0] = -0.25 is outside [0, 1]"),
    _weights("newer-version", "w-version.npz", "format version 7 is not supported"),
    Case(
        "weights-unknown-name",
        ("evaluate", "--weights", "nonexistent", "--ngsim", "{d}/good.csv"),
        ("no packaged weights named 'nonexistent'",),
    ),
    _weights("absent-file", "absent.npz", "does not exist"),
    _render(
        "weights-nan",
        "--weights",
        "{d}/w-nan.npz",
        expect=("prediction.weights", "w-nan.npz", "non-finite value nan"),
    ),
    _render(
        "weights-picture", "--weights", "{d}/w-picture.npz", expect=("prediction.weights", "w-picture.npz")
    ),
    # NGSIM files: missing columns, non-numeric values, NaN, empty, no rows, not text, too short.
    _ngsim("missing-column", "ngsim-no-local-y.csv", "ngsim-no-local-y.csv", "missing column 'Local_Y'"),
    _ngsim(
        "non-numeric",
        "ngsim-text.csv",
        "ngsim-text.csv",
        "line 7",
        "column 'Local_Y'",
        "'abc' is not a number",
    ),
    _ngsim("nan", "ngsim-nan.csv", "ngsim-nan.csv", "line 9", "column 'Local_X'", "'nan' is not finite"),
    _ngsim("empty-file", "ngsim-empty.csv", "ngsim-empty.csv", "empty file"),
    _ngsim("header-only", "ngsim-header-only.csv", "ngsim-header-only.csv", "no data rows"),
    _ngsim("binary", "ngsim-binary.csv", "ngsim-binary.csv", "not a text file"),
    _ngsim("absent", "absent.csv", "absent.csv", "does not exist"),
    _ngsim(
        "all-too-short",
        "short.csv",
        "short.csv",
        "no track is at least 8 s long",
        "8 shorter track parts skipped",
        extra=("--min-duration", "8"),
    ),
    Case(
        "ngsim-too-short-for-a-window",
        ("evaluate", "--weights", "{d}/w-good.npz", "--ngsim", "{d}/short.csv", "--min-duration", "0"),
        ("no track spans 3 s + 5 s",),
    ),
    # Dataset directories and files.
    _data("empty-directory", "ds-empty", "ds-empty", "no dataset episodes"),
    _data("directory-without-datasets", "ds-other-files", "ds-other-files", "no dataset episodes"),
    _data("not-a-directory", "good.csv", "good.csv", "not a directory"),
    _data("missing-column", "ds-missing-column", "episode_000000.csv", "missing column 'y'"),
    _data("non-numeric", "ds-text", "episode_000000.csv", "column 'x'", "'abc' is not a number"),
    _data("nan", "ds-nan", "episode_000000.csv", "column 'y'", "is not finite"),
    _data("unsorted-frames", "ds-unsorted", "episode_000000.csv", "not sorted"),
    _data("duplicate-frames", "ds-duplicate", "episode_000000.csv", "duplicate row"),
    _data("empty-data-file", "ds-empty-file", "episode_000000.csv", "empty file"),
    _data("truncated-parquet", "ds-truncated", "episode_000000.parquet", "not a readable Parquet file"),
    _data("newer-format", "ds-newer", "_episode_000000.json", "format_version 2 is newer"),
    _data("no-rogue-tracks", "ds-no-rogues", "ds-no-rogues", "no rogue vehicle tracks"),
    _data(
        "edited-value", "ds-edited", "episode_000000.csv", "SHA-256 differs", "changed after it was written"
    ),
    _data("cut-file", "ds-cut", "episode_000000.parquet", "bytes, but _episode_000000.json records"),
    _data(
        "removed-row", "ds-removed-row", "episode_000000.csv", "rows, but _episode_000000.json records 1200"
    ),
    _data("deeply-nested-metadata", "ds-deep-json", "_episode_000000.json", "nested deeper than 32 levels"),
    Case(
        "dataset-too-short-for-a-window",
        ("evaluate", "--weights", "{d}/w-20hz.npz", "--data", "{d}/ds-short"),
        ("no track spans 3 s + 5 s",),
    ),
    # Configuration through generate's and render's flags.
    _generate(
        "rogues-beyond-capacity",
        "--rogues",
        "500",
        "--duration",
        "1",
        expect=("'rogue_vehicles_count'", "500 rogue", "at most 332 vehicles"),
    ),
    _generate("negative-normals", "--normals", "-1", expect=("normals = -1", "0..1000")),
    _generate("negative-rogues", "--rogues", "-2", expect=("rogues = -2", "0..1000")),
    _generate("zero-episodes", "--episodes", "0", expect=("episodes = 0",)),
    _generate("zero-duration", "--duration", "0", expect=("duration = 0.0", "positive")),
    _generate("no-vehicles", "--rogues", "0", "--normals", "0", expect=("rogues = 0", "at least one")),
    _generate(
        "duration-off-the-frame-grid",
        "--duration",
        "0.01",
        expect=("duration = 0.01", "whole number of 0.05 s frames at 20 Hz"),
    ),
    _generate("not-an-integer", "--episodes", "abc", expect=("--episodes", "invalid int value: 'abc'")),
    _generate("zero-workers", "--workers", "0", "--duration", "1", expect=("workers = 0",)),
    _render("zero-seconds", "--seconds", "0", expect=("--seconds = 0",)),
    # Unbounded or meaningless numbers from flags: one line naming the flag and the limit, before any work.
    _generate(
        "a-billion-episodes", "--episodes", "1000000000", expect=("--episodes = 1000000000", "1..100000")
    ),
    _generate("an-hour-and-more", "--duration", "3600.05", expect=("--duration = 3600.05", "at most 3600")),
    _generate("nan-duration", "--duration", "nan", expect=("--duration = nan",)),
    _generate("inf-duration", "--duration", "inf", expect=("--duration = inf",)),
    _generate("negative-seed", "--seed", "-1", expect=("--seed = -1", "[0, 2**63)")),
    _generate("huge-seed", "--seed", str(2**64), expect=("--seed = 18446744073709551616",)),
    _generate("too-many-vehicles", "--normals", "100000", expect=("--normals = 100000", "0..1000")),
    _generate("too-many-workers", "--workers", "100000", expect=("--workers = 100000", "1..512")),
    _render("nan-seconds", "--seconds", "nan", expect=("--seconds = nan",)),
    _render("inf-start", "--start", "inf", expect=("--start = inf",)),
    _render("day-long-clip", "--seconds", "1e9", expect=("--seconds = 1000000000.0", "86400")),
    _render("negative-seed", "--seed", "-5", expect=("--seed = -5",)),
    _render("nan-zoom", "--zoom", "nan", expect=("--zoom = nan",)),
    _render("zero-zoom", "--zoom", "0", expect=("--zoom = 0",)),
    _render("huge-size", "--size", "100000x100000", expect=("--size", "100000x100000")),
    # Outputs: never one of the inputs, always somewhere writable, checked before the work.
    Case(
        "render-out-is-the-data",
        ("render", "--data", "{d}/ds-short", "--out", "{d}/ds-short/episode_000000.mp4", "--no-progress"),
        ("--out", "is an input of this command"),
    ),
    _render("out-is-a-directory", "--out", "{d}", expect=("--out", "is a directory")),
    Case(
        "demo-out-is-a-directory",
        ("demo", "--out", "{d}", "--no-progress"),
        ("--out", "is a directory"),
    ),
    Case(
        "generate-ngsim-inside-the-dataset",
        (
            "generate",
            "--out",
            "{out}/data",
            "--duration",
            "1",
            "--ngsim",
            "{out}/data/x.csv",
            "--no-progress",
        ),
        ("--ngsim", "is an input of this command"),
        ("data",),
    ),
    Case(
        "generate-ngsim-unwritable",
        (
            "generate",
            "--out",
            "{out}/data",
            "--duration",
            "1",
            "--ngsim",
            "{d}/good.csv/x.csv",
            "--no-progress",
        ),
        ("--ngsim", "good.csv is a file"),
        ("data",),
    ),
    _render(
        "unknown-weights",
        "--weights",
        "nope",
        expect=("'prediction.weights'", "no packaged weights named 'nope'"),
    ),
    _render("unknown-rogue", "--follow", "rogue:99999", "--weights", "ngsim", expect=("rogue:99999",)),
    _render("bad-size", "--size", "big", expect=("--size", "'big'")),
    Case(
        "reproduce-absent-ngsim",
        ("reproduce", "--out", "{out}/r", "--quick", "--ngsim", "{d}/absent.csv"),
        ("absent.csv", "does not exist"),
        ("r",),
    ),
    Case(
        "reproduce-zero-workers",
        ("reproduce", "--out", "{out}/r", "--quick", "--workers", "0"),
        ("workers = 0",),
        ("r",),
    ),
    # Paths the file system refuses.
    Case(
        "generate-out-under-a-file",
        ("generate", "--out", "{d}/good.csv/data", "--duration", "1", "--no-progress"),
        ("--out", "good.csv is a file"),
    ),
    Case(
        "render-out-under-a-file",
        (
            "render",
            "--out",
            "{d}/good.csv/clip.mp4",
            "--seconds",
            "1",
            "--size",
            "320x80",
            "--weights",
            "ngsim",
            "--no-progress",
        ),
        ("good.csv",),
    ),
    Case("unknown-command", ("frobnicate",), ("invalid choice: 'frobnicate'",)),
]
# Good input the loaders repair, with what they report.
OK_CASES = [
    Case(
        "ngsim-duplicates-dropped-with-a-count",
        (
            "train",
            "--ngsim",
            "{d}/duplicates.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("850 rows, 50 duplicate rows dropped",),
    ),
    Case(
        "ngsim-unsorted",
        (
            "train",
            "--ngsim",
            "{d}/unsorted.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("8 tracks from 8 vehicles",),
    ),
    Case(
        "ngsim-sorted",
        (
            "train",
            "--ngsim",
            "{d}/good.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--seed",
            "4",
        ),
        ("8 tracks from 8 vehicles",),
    ),
    Case(
        "ngsim-short-parts-skipped-with-a-count",
        (
            "train",
            "--ngsim",
            "{d}/mixed.csv",
            "--out",
            "{out}/w.npz",
            "--epochs",
            "1",
            "--no-progress",
            "--min-duration",
            "8",
        ),
        ("8 tracks from 8 vehicles", "6 track parts under 8 s skipped"),
    ),
]


# Evaluation skips tracks too short for one 3 s + 5 s window and says how many.
EVAL_CASES = [
    Case(
        "evaluate-short-tracks-counted",
        (
            "evaluate",
            "--weights",
            "{d}/w-good.npz",
            "--ngsim",
            "{d}/mixed.csv",
            "--min-duration",
            "0",
            "--test-fraction",
            "1",
            "--allow-overlap",
        ),
        ("from 8 vehicles", "6 tracks shorter than 8 s skipped"),
    ),
    Case(
        "evaluate-short-dataset-tracks-counted",
        ("evaluate", "--weights", "{d}/w-20hz.npz", "--data", "{d}/ds-mixed", "--json", "--all-vehicles"),
        ('"skipped_short_tracks": 6',),
    ),
]


def _run(case: Case, d: Path) -> tuple[subprocess.CompletedProcess, Path]:
    out = d / "out" / case.name
    out.mkdir(parents=True)
    argv = [a.format(d=d, out=out) for a in case.argv]
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["SDL_VIDEODRIVER"] = "dummy"
    proc = subprocess.run(
        [sys.executable, "-m", "roguesim", *argv],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=out,
        env=env,
    )
    return proc, out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs")
    make_inputs(d)
    return d


@pytest.fixture(scope="module")
def results(inputs) -> dict[str, tuple[subprocess.CompletedProcess, Path]]:
    d = inputs
    with ThreadPoolExecutor(max_workers=2) as pool:  # the machine has two cores
        futures = {c.name: pool.submit(_run, c, d) for c in CASES + OK_CASES + EVAL_CASES}
        return {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_status_2(results, case):
    proc, out = results[case.name]
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    command = case.argv[0] if case.name != "unknown-command" else ""
    assert lines[0].startswith(f"roguesim {command}".rstrip() + ": error: "), lines[0]
    for text in case.expect:
        assert text in lines[0], (text, lines[0])
    for text in case.refuse:
        assert text not in proc.stderr
    assert proc.stdout == ""
    for name in case.creates:
        assert not (out / name).exists(), f"{name} was left behind"
    assert not [p.name for p in out.iterdir()], "nothing at all is written"


@pytest.mark.parametrize("case", OK_CASES, ids=[c.name for c in OK_CASES])
def test_repaired_input_is_reported(results, case):
    proc, out = results[case.name]
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    summary = proc.stderr.splitlines()[0]
    for text in case.expect:
        assert text in summary, (text, summary)
    assert (out / "w.npz").is_file()


def test_unsorted_and_duplicated_ngsim_rows_train_the_same_network(results):
    """The loader sorts rows and drops repeats, so those files give the very same weights."""
    arrays = {}
    for name in ("ngsim-sorted", "ngsim-unsorted", "ngsim-duplicates-dropped-with-a-count"):
        with np.load(results[name][1] / "w.npz") as npz:
            arrays[name] = {k: npz[k] for k in ("W_i", "F_i", "W_h", "F_h", "alpha_h", "beta")}
    reference = arrays.pop("ngsim-sorted")
    for other in arrays.values():
        for key, value in reference.items():
            np.testing.assert_array_equal(other[key], value)


@pytest.mark.parametrize("case", EVAL_CASES, ids=[c.name for c in EVAL_CASES])
def test_evaluation_counts_tracks_too_short_for_a_window(results, case):
    proc, _ = results[case.name]
    assert proc.returncode == 0, proc.stderr
    first = proc.stdout.splitlines()[0]
    for text in case.expect:
        assert text in first, (text, first)


def test_train_refuses_a_bad_out_path_before_training(tmp_path):
    """`--out` into a missing directory fails at once, as the only line on stderr (no summary of a
    load and a training that were wasted)."""
    csv_file = write_lines(tmp_path / "ngsim.csv", ngsim_rows(range(1, 9), 100))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "roguesim",
            "train",
            "--ngsim",
            str(csv_file),
            "--out",
            str(tmp_path / "missing" / "w.npz"),
            "--epochs",
            "1",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert "missing" in proc.stderr


def test_a_closed_stdout_ends_quietly(inputs):
    """`roguesim evaluate ... | head -0`: the reader is gone before the table is printed."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "roguesim",
            "evaluate",
            "--weights",
            str(inputs / "w-good.npz"),
            "--ngsim",
            str(inputs / "good.csv"),
            "--test-fraction",
            "1",
            "--allow-overlap",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""
