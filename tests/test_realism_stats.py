"""`roguesim stats` on a generated dataset, its NGSIM export, an NGSIM file and simulated episodes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import NGSIM_SAMPLE

from roguesim.cli import main

NGSIM_CSV = NGSIM_SAMPLE  # beside the repository in development; tests using it skip without it


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stats") / "ds"
    code = main(
        ["generate", "--out", str(out), "--episodes", "1", "--duration", "8", "--no-progress"]
        + ["--ngsim", str(out.parent / "export.csv")]
    )
    assert code == 0
    return out


def _json(capsys, argv: list[str]) -> dict:
    capsys.readouterr()
    assert main(["stats", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_a_dataset_and_its_ngsim_export_give_the_same_figures(dataset, capsys):
    data = _json(capsys, ["--data", str(dataset)])
    export = _json(capsys, ["--ngsim", str(dataset.parent / "export.csv")])
    assert data["vehicles"] == export["vehicles"] == 101
    assert data["speed_limit"] == 30.0 and data["episodes"] == 1
    # The export is at 10 Hz and in feet; the same traffic within rounding and sampling.
    assert export["mean_speed"] == pytest.approx(data["mean_speed"], rel=0.02)
    a, b = data["lane_use"]["all"], export["lane_use"]["all"]
    assert set(a) == set(b) and all(abs(a[k] - b[k]) < 0.02 for k in a)
    assert data["crashes_per_episode"] == 0
    assert {t["target"] for t in data["targets"]} >= {"worst 10 s: share of vehicles below 1 m/s"}
    assert "targets" not in export  # NGSIM is a reference, not the scenario


def test_text_report_has_every_section(dataset, capsys):
    assert main(["stats", "--data", str(dataset)]) == 0
    text = capsys.readouterr().out
    for section in (
        "speeds over time",
        "time headways of normal cars",
        "lane changes",
        "lane use",
        "lane keeping",
        "crashes and near-misses",
        "rogue signatures",
        "targets",
    ):
        assert section in text, section


@pytest.mark.slow
def test_simulated_episodes_with_a_plot(tmp_path, capsys):
    plot = tmp_path / "realism.png"
    rep = _json(capsys, ["--episodes", "1", "--duration", "6", "--seed", "3", "--plot", str(plot)])
    assert rep["episodes"] == 1 and rep["vehicles"] > 100
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"
    names = {t["target"]: t for t in rep["targets"]}
    assert names["stopping test: least gap at rest [m]"]["met"]
    assert names["heavy vehicles: share in leftmost lane"]["met"]


@pytest.mark.skipif(not NGSIM_CSV.is_file(), reason="NGSIM US-101 sample not beside the repository")
def test_the_ngsim_sample(capsys):
    rep = _json(capsys, ["--ngsim", str(NGSIM_CSV)])
    hw = rep["normal_headway_above_15ms"]
    assert 1.0 < hw["median"] < 2.5 and 0.0 < hw["share_below_1s"] < 0.5
    assert 0.05 < rep["normal_lateral_sd"]["median"] < 0.3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--episodes", "0"], "--episodes 0"),
        (["--ngsim", "nowhere.csv"], "nowhere.csv does not exist"),
        (["--data", "nowhere"], "not a directory"),
        (["--episodes", "1", "--plot", "out.jpg"], "expected a .png"),
    ],
)
def test_bad_input_is_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["stats", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_an_ngsim_file_without_the_report_columns(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("Vehicle_ID,Frame_ID,Local_X,Local_Y\n1,1,0,0\n")
    assert main(["stats", "--ngsim", str(bad)]) == 2
    assert "column 'v_length' missing" in capsys.readouterr().err


def test_dataset_speed_limit_is_read_from_the_dataset_manifest(tmp_path) -> None:
    import json

    from roguesim.generate import MANIFEST_NAME
    from roguesim.traffic_stats import dataset_speed_limit

    (tmp_path / MANIFEST_NAME).write_text(json.dumps({"settings": {"env_config": {"speed_limit": 25.0}}}))
    assert dataset_speed_limit(tmp_path) == 25.0
    assert dataset_speed_limit(tmp_path / "elsewhere") == 30.0  # no manifest: the scenario default
