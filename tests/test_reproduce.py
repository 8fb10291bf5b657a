"""`roguesim reproduce --quick` end to end, the seed check, and the packaged weights' commands."""

import json
import shutil

import numpy as np
import pytest
from conftest import write_dataset

from roguesim import reproduce as rp
from roguesim.cli import main
from roguesim.errors import RoguesimError
from roguesim.predictor import load_weights
from roguesim.predictor.weights_io import load_model

HEADER = (
    "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,Global_X,Global_Y,"
    "v_length,v_Width,v_Class,v_Vel,v_Acc,Lane_ID,O_Zone,D_Zone,Int_ID,Section_ID,"
    "Direction,Movement,Preceding,Following,Space_Headway,Time_Headway,Location"
)


def _mini_ngsim(path):
    """12 vehicles, 10 s each at 10 Hz, in the NGSIM layout (feet)."""
    rng = np.random.default_rng(0)
    lines = [HEADER]
    for veh in range(1, 13):
        speed = rng.uniform(20.0, 50.0)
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
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    ngsim = _mini_ngsim(root / "mini-ngsim.csv")
    out = root / "out"
    lines: list[str] = []
    results = rp.reproduce(out, quick=True, ngsim=ngsim, echo=lines.append)
    return out, ngsim, results, lines


@pytest.mark.slow
def test_quick_chain_writes_every_table_figure_and_weights(quick_run):
    out, _, results, lines = quick_run
    specs = [w for w in rp.WEIGHTS if w.split != "window"]  # --quick: no recording-window split
    seq = [w for w in rp.SEQ_WEIGHTS if w.split != "window"]
    assert [w.name for w in seq] == ["synthetic-seq"]
    assert set(results["evaluations"]) == {w.name for w in specs} | {"synthetic-seq"}
    model = load_model(out / "weights" / "synthetic-seq.npz")
    assert model.kind == "seq" and model.hidden_size == 8 and model.modes == 2  # --quick's settings
    ev = results["evaluations"]["synthetic-seq"]
    assert ev["windows"] > 0 and ev["subset"] == "every track" and ev["predictors"]["mnn"]["modes"] == 2
    assert {"mnn", "cv", "ridge"} <= set(ev["predictors"])
    assert np.all(np.isfinite(ev["predictors"]["mnn"]["rmse"])) and len(ev["predictors"]["mnn"]["nll"]) == 5
    assert results["online"]["synthetic-seq"]["count"][0] > 0  # run live in the env
    assert any("--model mnn" in step["command"] for step in results["steps"])
    for spec in specs:
        name = spec.name
        params = load_weights(out / "weights" / f"{name}.npz")
        assert params.hidden_size == spec.settings.hidden and params.kind == spec.settings.model
        ev = results["evaluations"][name]
        assert ev["windows"] > 0 and len(ev["horizons_s"]) == 5
        assert set(ev["predictors"]) == {"mnn", "cv", "cv_mean1s", "ca", "kalman_cv", "kalman_ca", "ridge"}
        for s in ev["predictors"].values():
            assert len(s["rmse"]) == len(s["rmse_paper"]) == 5 and np.all(np.isfinite(s["rmse"]))
        assert results["online"][name]["count"][0] > 0
    # Synthetic weights are scored on every track of the held-out episodes; NGSIM on its split.
    assert results["evaluations"]["synthetic"]["subset"] == "every track"
    assert "held-out vehicles" in results["evaluations"]["ngsim"]["subset"]
    for png in ("rmse_synthetic.png", "rmse_ngsim.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    on_disk = json.loads((out / "results.json").read_text())
    assert on_disk["evaluations"] == results["evaluations"]
    md = (out / "results.md").read_text()
    assert "roguesim train --data" in md and "| **MNN** |" in md and "CS-LSTM (paper)" in md
    assert results["comparison"] == {}  # quick weights are not compared with the packaged ones


@pytest.mark.slow
def test_quick_chain_reports_progress_and_total_time(quick_run):
    _, _, results, lines = quick_run
    numbered = [line for line in lines if line.startswith("[")]
    total = int(numbered[0].split("]")[0].split("/")[1])
    assert len(numbered) == total and numbered[-1].startswith(f"[{total}/{total}]")
    assert any(line.strip().startswith("$ roguesim generate") for line in lines)
    assert "total time" in lines[-1] and results["total_seconds"] > 0
    assert len(results["steps"]) == total - 1  # every command and online check, timed


@pytest.mark.slow
def test_heldout_seeds_are_disjoint_and_an_overlap_is_refused(quick_run, tmp_path):
    out, _, results, _ = quick_run
    seeds = results["seeds"]
    assert set(seeds["heldout"]).isdisjoint(seeds["paper"] + seeds["large"])
    plan = rp.Plan(tmp_path, quick=True, ngsim=None)
    for name, source in (("paper", "paper"), ("large", "large"), ("heldout", "paper")):
        shutil.copytree(out / "data" / source, plan.dataset_dir(name))
    with pytest.raises(RoguesimError, match=r"episode seed \d+ is also in training set"):
        rp.check_disjoint_seeds(plan)


def test_evaluate_defaults_to_packaged_synthetic_and_short_names_work(tmp_path, capsys):
    heldout = write_dataset(tmp_path / "heldout", frames=200)  # 20 Hz, 10 s rogue tracks
    ngsim = _mini_ngsim(tmp_path / "mini-ngsim.csv")
    assert main(["evaluate", "--data", str(heldout), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["weights"] == "synthetic" and got["dt"] == pytest.approx(0.05)
    assert main(["evaluate", "--ngsim", str(ngsim), "--weights", "ngsim", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dt"] == pytest.approx(0.1)


def test_packaged_weights_match_the_documented_commands():
    """The settings recorded in each packaged file are the settings its reproduce step trains with."""
    import dataclasses

    for spec in rp.WEIGHTS:
        if not spec.packaged:
            continue
        params = load_weights(spec.packaged)
        for f in dataclasses.fields(spec.settings):
            if f.name in params.settings and f.name != "backend":
                want = getattr(spec.settings, f.name)
                got = params.settings[f.name]
                assert (list(want) if isinstance(want, tuple) else want) == got, (spec.name, f.name)
        split = params.provenance["split"]
        assert split["test_fraction"] == spec.test_fraction
        source = params.provenance["sources"][0]
        assert source["name"] == ("us101-dev.csv" if spec.source == "ngsim" else spec.source)
    for seq in rp.SEQ_WEIGHTS:
        model = load_model(seq.packaged)
        recorded = model.settings
        assert recorded["hidden"] == list(seq.settings.hidden) and recorded["modes"] == list(
            seq.settings.modes
        )
        assert recorded["fit"] == {k: v for k, v in dataclasses.asdict(seq.settings.fit).items()}
        for name in ("knot_s", "seq_dt", "train_stride_s", "val_fraction"):
            assert recorded[name] == getattr(seq.settings, name), (seq.name, name)
        split = model.provenance["split"]
        assert split["test_fraction"] == seq.test_fraction and split["unit"] == seq.split
        source = model.provenance["sources"][0]
        assert source["name"] == ("us101-dev.csv" if seq.source == "ngsim" else seq.source)


def test_step_commands_rebuild_the_step_settings():
    """Each train step's shown command parses (with the train CLI) back to the settings it runs."""
    import argparse

    from roguesim.commands.train import add_parser, seq_settings_from_args, settings_from_args

    sub = argparse.ArgumentParser().add_subparsers()
    add_parser(sub)
    parser = sub.choices["train"]
    plan = rp.Plan("/tmp/out", quick=False, ngsim="us101.csv")
    trains = [s for s in plan.steps if s.argv[0] == "train"]
    assert len(trains) == len(rp.WEIGHTS) + len(rp.SEQ_WEIGHTS)
    assert any("--split" in s.argv and "window" in s.argv for s in trains)
    for step, spec in zip(trains, rp.WEIGHTS):
        args = parser.parse_args(list(step.argv[1:]))
        assert settings_from_args(args) == spec.settings, spec.name
        assert args.test_fraction == spec.test_fraction and args.split == spec.split
    for step, seq in zip(trains[len(rp.WEIGHTS) :], rp.SEQ_WEIGHTS):
        args = parser.parse_args(list(step.argv[1:]))
        assert args.model == "mnn" and seq_settings_from_args(args) == seq.settings, seq.name
        assert args.test_fraction == seq.test_fraction and args.split == seq.split


def test_dry_run_lists_commands_and_bad_ngsim_path_is_one_line(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--dry-run", "--ngsim", "us101.csv"]) == 0
    commands = capsys.readouterr().out.splitlines()
    assert commands[0].startswith("roguesim generate") and "--episodes 16" in commands[1]
    n_weights = len(rp.WEIGHTS) + len(rp.SEQ_WEIGHTS)
    assert sum(c.startswith("roguesim train") for c in commands) == n_weights
    assert main(["reproduce", "--out", str(tmp_path / "r"), "--dry-run"]) == 0  # no NGSIM file given
    commands = capsys.readouterr().out.splitlines()
    n_ngsim = sum(w.source == "ngsim" for w in (*rp.WEIGHTS, *rp.SEQ_WEIGHTS))
    assert sum(c.startswith("roguesim train") for c in commands) == n_weights - n_ngsim
    assert not any("--ngsim" in c for c in commands)
    assert not (tmp_path / "r").exists()
    code = main(
        ["reproduce", "--out", str(tmp_path / "r"), "--quick", "--ngsim", str(tmp_path / "missing.csv")]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "missing.csv does not exist" in err[0]


def test_only_retrains_the_sequence_weights_and_their_datasets(tmp_path, capsys):
    argv = ["reproduce", "--out", str(tmp_path / "r"), "--dry-run", "--ngsim", "us101.csv"]
    assert main([*argv, "--only", "synthetic-seq,ngsim-seq"]) == 0
    commands = capsys.readouterr().out.splitlines()
    assert [c.split()[1] for c in commands] == ["generate"] * 2 + ["train"] * 2 + ["evaluate"] * 2
    assert "data/large" in commands[0] and "data/heldout" in commands[1]  # the paper preset is not needed
    assert all("--model mnn" in c for c in commands[2:4]) and "--split window" in commands[3]
    assert main([*argv, "--only", "ngsim-seq"]) == 0  # NGSIM only: nothing to generate
    assert [c.split()[1] for c in capsys.readouterr().out.splitlines()] == ["train", "evaluate"]
    assert main([*argv, "--only", "synthetic-sq"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no weights named 'synthetic-sq'" in err[0]


def test_targets_flags_ratio_and_every_horizon():
    ev = {
        "predictors": {
            "mnn": {"rmse": [1, 2, 3, 4, 5]},
            "cv": {"rmse": [2, 3, 4, 5, 10]},
            "ca": {"rmse": [0.5, 3, 4, 5, 9]},
        }
    }
    t = rp.targets(ev)
    assert t["ratio_5s_to_cv"] == pytest.approx(0.5) and t["ratio_met"]
    assert t["below_every_baseline"] == [False, True, True, True, True] and not t["below_met"]
