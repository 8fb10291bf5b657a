"""Weights files: round trip, packaged short names, and every refusal message."""

import io
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from roguesim.predictor import MNNParams, PredictorError, load_weights, save_weights, weights_io


def params() -> MNNParams:
    p = MNNParams.initial(
        4,
        a=2.5,
        seed=3,
        norm_scale=(1.2, 1.2),
        dt=0.1,
        settings={"eta": 1e-4, "warmup": 7},
        provenance={"train_vehicles": ["f.csv:veh=1"], "split": {"seed": 2}},
    )
    return p.replace(alpha_h=np.array([0.0, 0.25, 0.5, 1.0]), beta=np.array([0.1, 0.9]))


def test_round_trip_keeps_everything(tmp_path):
    path = tmp_path / "w.npz"
    original = params()
    save_weights(original, path)
    loaded = load_weights(path)
    for name in ("W_i", "F_i", "W_h", "F_h", "alpha_i", "alpha_h", "alpha_L", "beta", "norm_scale"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(original, name))
    assert (loaded.a, loaded.dt, loaded.hidden_size, loaded.warmup) == (2.5, 0.1, 4, 7)
    assert loaded.settings == original.settings
    assert loaded.provenance == original.provenance
    assert load_weights(str(path)).hidden_size == 4


def test_save_is_atomic_and_replaces(tmp_path):
    path = tmp_path / "w.npz"
    save_weights(params(), path)
    save_weights(params().replace(a=9.0), path)
    assert load_weights(path).a == 9.0
    assert sorted(os.listdir(tmp_path)) == ["w.npz"]  # no temporary file left behind


def test_packaged_short_names(tmp_path, monkeypatch):
    monkeypatch.setattr(weights_io, "WEIGHTS_DIR", tmp_path)
    with pytest.raises(PredictorError, match=r"no packaged weights named 'synthetic'.*available: none"):
        load_weights(None)
    save_weights(params(), tmp_path / "synthetic.npz")
    save_weights(params().replace(a=3.0), tmp_path / "ngsim.npz")
    assert load_weights(None).a == 2.5
    assert load_weights("ngsim").a == 3.0
    with pytest.raises(PredictorError, match=r"no packaged weights named 'nope'.*ngsim, synthetic"):
        load_weights("nope")


def test_shipped_ngsim_weights_load():
    p = load_weights("ngsim")
    assert p.dt == pytest.approx(0.1)
    assert p.provenance["split"]["unit"] == "vehicle"


def write_entries(path, **changes):
    """A valid weights file with some entries replaced (None deletes an entry)."""
    save_weights(params(), path)
    with np.load(path) as npz:
        entries = {k: npz[k] for k in npz.files}
    for key, value in changes.items():
        if value is None:
            entries.pop(key)
        else:
            entries[key] = np.asarray(value)
    with open(path, "wb") as fh:
        np.savez(fh, **entries)
    return path


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"format": "something-else"}, "not a roguesim MNN weights file"),
        ({"format": None}, "not a roguesim MNN weights file"),
        ({"format_version": 7}, "format version 7 is not supported"),
        # Version 3 is the sequence MNN: this reader names it and points to load_model.
        ({"format_version": 3}, "format version 3 holds the sequence MNN"),
        ({"W_h": None}, "missing array 'W_h'"),
        ({"F_i": np.zeros((2, 5))}, r"array 'F_i' has shape \(2, 5\), expected \(2, 4\)"),
        ({"hidden_size": 0}, "hidden_size 0"),
        ({"W_i": np.full((2, 4), np.inf)}, "array 'W_i' has a non-finite value inf"),
        ({"alpha_h": np.array([0.0, 0.5, 1.5, 0.0])}, r"alpha_h\[2\] = 1.5 is outside \[0, 1\]"),
        ({"beta": np.array([-0.5, 0.0])}, r"beta\[0\] = -0.5 is outside \[0, 1\]"),
        ({"a": 0.0}, "a = 0.0, expected a positive number"),
        ({"dt": np.nan}, "dt = nan"),
        ({"norm_scale": np.array([1.0, -1.0])}, "norm_scale"),
        ({"meta": "{not json"}, "entry 'meta' is not valid JSON"),
        ({"meta": json.dumps({"settings": []})}, r"meta\['settings'\] = \[\], expected a dict"),
        ({"meta": "[" * 100_000 + "]" * 100_000}, "entry 'meta' is not valid JSON"),
        (
            {"meta": json.dumps({"settings": {"warmup": "10"}, "inputs": ["dx", "dy"], "horizon": []})},
            "warmup",
        ),
        ({"meta": json.dumps({"settings": {}, "inputs": "dx", "horizon": []})}, r"meta\['inputs'\]"),
        (
            {"meta": json.dumps({"settings": {}, "inputs": ["dx", "dy"], "horizon": [0]})},
            r"meta\['horizon'\]",
        ),
        ({"hidden_size": 10**9}, "hidden_size 1000000000, expected 1..4096"),
        ({"hidden_size": 2.5}, "is not an integer"),
        ({"out_scale": None}, "missing array 'out_scale'"),
        ({"dt": None}, "missing entry 'dt'"),
        ({"W_i": np.array([["a"] * 4] * 2)}, "dtype"),
    ],
)
def test_load_refuses_bad_files(tmp_path, changes, message):
    path = write_entries(tmp_path / "bad.npz", **changes)
    with pytest.raises(PredictorError, match=message) as info:
        load_weights(path)
    assert str(path) in str(info.value)


def test_load_refuses_missing_and_unreadable_files(tmp_path):
    with pytest.raises(PredictorError, match="does not exist"):
        load_weights(tmp_path / "absent.npz")
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(PredictorError, match="not a readable .npz file"):
        load_weights(junk)


def test_a_folder_named_like_packaged_weights_does_not_hide_them(tmp_path, monkeypatch):
    from roguesim.predictor.weights_io import WEIGHTS_DIR, resolve_weights

    monkeypatch.chdir(tmp_path)
    (tmp_path / "synthetic").mkdir()  # e.g. a dataset directory called synthetic/
    assert resolve_weights("synthetic") == WEIGHTS_DIR / "synthetic.npz"
    assert load_weights("synthetic").hidden_size >= 1
    with pytest.raises(PredictorError, match="weights file synthetic/ is a directory"):
        resolve_weights("synthetic/")
    (tmp_path / "mine").write_bytes((WEIGHTS_DIR / "synthetic.npz").read_bytes())
    assert resolve_weights("mine") == Path("mine")  # an existing file without .npz is still a path


def test_save_refuses_non_json_provenance_and_missing_directory(tmp_path):
    with pytest.raises(PredictorError, match="not plain JSON"):
        save_weights(params().replace(provenance={"x": object()}), tmp_path / "w.npz")
    with pytest.raises(PredictorError, match="does not exist"):
        save_weights(params(), tmp_path / "no" / "w.npz")


def test_huge_shape_in_a_member_header_is_refused_before_allocation(tmp_path):
    """A member whose .npy header claims 10^12 values is refused from the header alone."""
    path = write_entries(tmp_path / "w.npz")
    header = {"descr": "<f8", "fortran_order": False, "shape": (1_000_000, 1_000_000)}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, header)
    rebuilt = tmp_path / "huge.npz"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(rebuilt, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "W_h.npy":
                data = buf.getvalue()  # the header only: the claimed data is not there
            dst.writestr(info.filename, data)
    with pytest.raises(
        PredictorError, match=r"'W_h' claims shape \(1000000, 1000000\).*refused before reading"
    ):
        load_weights(rebuilt)


def test_version_1_file_still_loads_and_predicts_the_same(tmp_path):
    """A file in the first format (no inputs, outputs or out_scale entries) loads as the paper network."""
    from roguesim.predictor import mnn_forecast

    path = write_entries(tmp_path / "v1.npz", out_scale=None, format_version=1)
    with np.load(path) as npz:
        entries = {k: npz[k] for k in npz.files}
    meta = json.loads(str(entries["meta"]))
    for key in ("inputs", "horizon", "outputs"):
        meta.pop(key)
    entries["meta"] = np.array(json.dumps(meta))
    with open(path, "wb") as fh:
        np.savez(fh, **entries)
    old = load_weights(path)
    assert old.kind == "paper" and old.inputs == ("dx", "dy")
    history = np.cumsum(np.full((3, 30, 2), [1.5, 0.1]), axis=1)
    np.testing.assert_array_equal(mnn_forecast(old, history, 50), mnn_forecast(params(), history, 50))
