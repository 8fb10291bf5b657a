"""The input files of test_reliability_cli's cases: NGSIM files, weights and datasets, good and damaged."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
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
    weights_variant(d / "w-version.npz", format_version=np.int64(3))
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
