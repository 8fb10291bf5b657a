"""`roguesim train` and `roguesim evaluate` end to end on a small NGSIM-layout file."""

import json
import sys
import types

import numpy as np
import pytest

from roguesim.cli import main
from roguesim.predictor import Track, load_weights

HEADER = (
    "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,"
    "v_length,v_Width,v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,"
    "Direction,Movement,Preceding,Following,Space_Headway,Time_Headway,Location"
)


@pytest.fixture(scope="module")
def ngsim_file(tmp_path_factory):
    rng = np.random.default_rng(0)
    lines = [HEADER]
    for veh in range(1, 13):
        speed = rng.uniform(20.0, 50.0)  # feet per second
        y = np.cumsum(np.full(100, speed * 0.1) + rng.normal(scale=0.05, size=100))
        x = 6.0 + np.cumsum(rng.normal(scale=0.02, size=100))
        for i in range(100):
            lines.append(
                ",".join(
                    str(v)
                    for v in [veh, 100 + i, 100, 0, x[i], y[i], x[i], y[i], 15, 6, 2, speed, 0, 2]
                    + [0] * 10
                    + ["us-101"]
                )
            )
    path = tmp_path_factory.mktemp("ngsim") / "mini-ngsim.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def weights(ngsim_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("w") / "w.npz"
    code = main(
        [
            "train",
            "--ngsim",
            str(ngsim_file),
            "--out",
            str(out),
            "--epochs",
            "20",
            "--test-fraction",
            "0.25",
            "--seed",
            "3",
            "--no-progress",
        ]
    )
    assert code == 0
    return out


def test_train_writes_weights_with_split_provenance(weights, ngsim_file, capsys):
    params = load_weights(weights)
    assert params.dt == pytest.approx(0.1)
    prov = params.provenance
    assert prov["split"]["seed"] == 3 and prov["split"]["n_test_vehicles"] == 3
    assert prov["sources"][0]["name"] == "mini-ngsim.csv" and len(prov["sources"][0]["sha256"]) == 64
    assert params.settings["epochs"] == 20 and params.settings["schedule"] == "interleaved"


def test_evaluate_json_on_held_out_vehicles(weights, ngsim_file, capsys):
    code = main(["evaluate", "--weights", str(weights), "--ngsim", str(ngsim_file), "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["windows"] == 3 * (100 - 80 + 1) and out["vehicles"] == 3
    assert set(out["predictors"]) == {"mnn", "cv", "cv_mean1s", "ca", "kalman_cv", "kalman_ca", "ridge"}
    assert len(out["predictors"]["mnn"]["rmse"]) == 5


def test_evaluate_table_and_plot(weights, ngsim_file, tmp_path, capsys):
    png = tmp_path / "eval.png"
    assert main(["evaluate", "--weights", str(weights), "--ngsim", str(ngsim_file), "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "RMSE (m), field convention" in text and "kalman_ca" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_refuses_leakage_unless_allowed(weights, ngsim_file, capsys):
    args = ["evaluate", "--weights", str(weights), "--ngsim", str(ngsim_file), "--test-fraction", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "leakage: 9 of the 12 evaluation vehicles" in err[0]
    assert err[0].endswith("or pass --allow-overlap")  # the library's argument, named as the flag
    assert main(args + ["--allow-overlap", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["overlap_vehicles"] == 9


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--weights", "nonexistent-name", "--ngsim", "X"], "no packaged weights named"),
        (["train", "--ngsim", "/no/such.csv", "--out", "w.npz"], "does not exist"),
        (["train", "--ngsim", "{ngsim}", "--out", "{tmp}/w.npz", "--epochs", "0"], "setting epochs: 0"),
        (
            ["evaluate", "--weights", "{weights}", "--ngsim", "{ngsim}", "--plot", "{tmp}/x.jpg"],
            "expected a .png",
        ),
    ],
)
def test_bad_input_is_one_line_and_status_2(argv, message, weights, ngsim_file, tmp_path, capsys):
    argv = [a.format(ngsim=ngsim_file, tmp=tmp_path, weights=weights) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_data_directory_goes_through_the_dataset_loader(monkeypatch, tmp_path, capsys):
    calls = []

    def load_tracks(directory, rogue_only=True):
        calls.append((directory, rogue_only))
        rng = np.random.default_rng(1)
        return [
            Track(
                f"episode=0:seed=5:veh={i}",
                np.cumsum(np.column_stack([np.full(200, 1.5), 0.01 * rng.normal(size=200)]), axis=0),
                0.05,
                meta={"vehicle": f"episode=0:seed=5:veh={i}"},
            )
            for i in range(6)
        ]

    monkeypatch.setitem(sys.modules, "roguesim.dataset", types.SimpleNamespace(load_tracks=load_tracks))
    out = tmp_path / "syn.npz"
    assert (
        main(
            [
                "train",
                "--data",
                str(tmp_path),
                "--out",
                str(out),
                "--epochs",
                "5",
                "--no-progress",
                "--test-fraction",
                "0.34",
            ]
        )
        == 0
    )
    assert main(["evaluate", "--weights", str(out), "--data", str(tmp_path), "--all-vehicles", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["dt"] == pytest.approx(0.05) and result["vehicles"] == 2
    assert result["windows"] == 2 * (200 - 160 + 1)
    assert calls == [(str(tmp_path), True), (str(tmp_path), False)]
    assert load_weights(out).provenance["sources"][0]["kind"] == "dataset"


def test_horizon_network_with_context_trains_saves_and_evaluates(ngsim_file, tmp_path, capsys):
    """`--model horizon --context ...`: the weights list their inputs and outputs; evaluate scores
    them beside the ridge fitted on the same training tracks; a window split is recorded."""
    out = tmp_path / "h.npz"
    argv = ["train", "--ngsim", str(ngsim_file), "--out", str(out), "--model", "horizon"]
    argv += ["--context", "lead_dv,lead_inv_gap", "--epochs", "3", "--split", "vehicle", "--no-progress"]
    assert main(argv) == 0
    assert "RMSE at 5 s" in capsys.readouterr().out
    params = load_weights(out)
    assert params.kind == "horizon" and params.inputs == ("dx", "dy", "lead_dv", "lead_inv_gap")
    assert params.horizon == tuple(range(1, 51)) and params.n_outputs == 100
    assert params.settings["context"] == ["lead_dv", "lead_inv_gap"] and "ridge" in params.references
    assert main(["evaluate", "--ngsim", str(ngsim_file), "--weights", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert {"mnn", "cv", "ridge"} <= set(got["predictors"])
    assert all(np.isfinite(got["predictors"]["mnn"]["rmse"]))
    # An unknown context input is one line naming the setting.
    assert main([*argv[:7], "--context", "gap", "--no-progress"]) == 2
    assert "setting context: unknown context input 'gap'" in capsys.readouterr().err


def test_json_never_prints_nan_or_infinity():
    """`evaluate --json` is strict JSON: a non-finite figure is null."""
    from roguesim.evaluation_json import evaluation_json

    class Result:
        def to_json(self):
            return {"predictors": {"mnn": {"rmse": [1.0, float("nan")], "ade": float("inf")}}}

    text = evaluation_json(Result(), "w.npz")
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["predictors"]["mnn"] == {"rmse": [1.0, None], "ade": None}


def test_sequence_mnn_trains_and_evaluates_with_distribution_fields(ngsim_file, tmp_path, capsys):
    out = tmp_path / "seq.npz"
    args = ["train", "--ngsim", str(ngsim_file), "--out", str(out), "--model", "mnn", "--hidden", "4"]
    assert main([*args, "--epochs", "3", "--test-fraction", "0.25", "--no-progress"]) == 0
    assert "sequence MNN, hidden 4, 6 modes" in capsys.readouterr().out
    assert (
        main(["evaluate", "--ngsim", str(ngsim_file), "--weights", str(out), "--json", "--no-progress"]) == 0
    )
    result = json.loads(capsys.readouterr().out)
    preds = result["predictors"]
    assert {"mnn", "cv", "ridge", "kalman_cv"} <= set(preds)
    for name in ("mnn", "cv", "ridge"):
        s = preds[name]
        assert len(s["rmse"]) == 5 and len(s["nll"]) == 5
        assert set(s["coverage"]) == {"50", "90"} and len(s["coverage"]["90"]) == 5
        assert all(0.0 <= c <= 1.0 for c in s["coverage"]["50"] + s["coverage"]["90"])
        assert s["min_ade"] <= s["ade"] + 1e-9 and s["min_fde"] <= s["fde"] + 1e-9
    assert preds["mnn"]["modes"] == 6 and preds["cv"]["modes"] == 1
    assert "by_behaviour" not in result  # NGSIM tracks carry no behaviour label


def test_sequence_mnn_by_behaviour_on_a_dataset(tmp_path, capsys):
    from roguesim import dataset

    data = tmp_path / "data"
    data.mkdir()
    for episode in range(2):
        table = dataset.synthetic_table(episode=episode, frames=220, n_vehicles=8, n_rogues=4, seed=episode)
        dataset.write_episode(data, episode, table, {"seed": 5 + episode, "dt": 0.05}, "csv")
    out = tmp_path / "seq.npz"
    args = [
        "train",
        "--data",
        str(data),
        "--out",
        str(out),
        "--model",
        "mnn",
        "--hidden",
        "4",
        "--modes",
        "2",
    ]
    assert main([*args, "--epochs", "2", "--test-fraction", "0.25", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--data", str(data), "--weights", str(out), "--json", "--no-progress"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["predictors"]["mnn"]["modes"] == 2
    assert set(result["by_behaviour"]) == {"zigzag"}
    assert {"mnn", "cv", "ridge"} <= set(result["by_behaviour"]["zigzag"])
    assert len(result["by_behaviour"]["zigzag"]["mnn"]) == 5


@pytest.mark.parametrize(
    "out, message",
    [
        ("in.csv", "weights {d}/in.csv: expected a file name ending in .npz"),
        ("w.txt", "weights {d}/w.txt: expected a file name ending in .npz"),
    ],
)
def test_train_refuses_its_input_or_a_non_npz_name_before_any_work(tmp_path, capsys, out, message):
    from conftest import ngsim_rows, write_lines

    src = write_lines(tmp_path / "in.csv", ngsim_rows(range(4), 90))
    before = src.read_bytes()
    args = ["train", "--ngsim", str(src), "--out", str(tmp_path / out), "--model", "paper", "--epochs", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err == "roguesim train: error: " + message.format(d=tmp_path)
    assert src.read_bytes() == before and not (tmp_path / "w.txt").exists()


def test_train_refuses_an_npz_named_like_its_ngsim_input(tmp_path, capsys):
    from conftest import ngsim_rows, write_lines

    src = write_lines(tmp_path / "in.npz", ngsim_rows(range(4), 90))
    assert main(["train", "--ngsim", str(src), "--out", str(src), "--model", "paper", "--epochs", "1"]) == 2
    assert "is an input of this command" in capsys.readouterr().err
    assert src.read_text().startswith("Vehicle_ID")
