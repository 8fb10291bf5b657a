"""roguesim conflicts: warnings from look-aheads scored against the conflicts that really happened."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from roguesim.conflict_study import (
    CV_TIMES,
    RISK_THRESHOLDS,
    StudySettings,
    format_study,
    run_conflict_study,
)
from roguesim.envs import RogueHighwayEnv, traffic_snapshot
from roguesim.envs.conflict_warnings import conflict_warnings, constant_velocity_lookahead
from roguesim.errors import RoguesimError

SMALL_STUDY = StudySettings(episodes=1, duration=20.0, seed=0, min_events=0, bootstrap=200)


@pytest.fixture(scope="module")
def study() -> dict:
    return run_conflict_study(SMALL_STUDY)


@pytest.mark.slow
def test_study_scores_both_predictors_on_the_same_events(study: dict) -> None:
    mnn, cv = study["predictors"]["mnn"], study["predictors"]["cv"]
    assert mnn["events"] == cv["events"] == study["events"]  # the same traffic, the same real conflicts
    for r in (mnn, cv):
        assert set(r) == {
            "events", "recall", "recall_interval", "false_alarms_per_min", "median_lead_s", "alarms",
            "sweep", "curve", "at_budgets",
        }  # fmt: skip
        assert set(r["recall"]) == {"1s", "2s"}
        if r["events"]:
            assert 0.0 <= r["recall"]["2s"] <= r["recall"]["1s"] <= 1.0  # a 2 s lead is also a 1 s lead
            low, high = r["recall_interval"]["2s"]
            assert low <= r["recall"]["2s"] <= high
        else:
            assert r["recall"] == {"1s": None, "2s": None}
        false_alarms = r["false_alarms_per_min"] * study["minutes"]
        assert false_alarms == pytest.approx(round(false_alarms), abs=1e-4)  # a whole number of alarms
        assert 0 <= round(false_alarms) <= r["alarms"]
    assert study["minutes"] == pytest.approx(20.0 / 60.0)
    assert study["settings"]["weights"] == "synthetic-seq"
    text = format_study(study)
    assert "mnn curve (risk)" in text and "cv curve (time_to_conflict)" in text and "calibration" in text
    m = study["surrogate"]  # PET and DRAC beside TTC, over the real following conflicts' samples
    if m["samples"]:
        assert 0 <= m["ttc_median"] < 1.5 or m["pet_median"] < 1.5  # in conflict: TTC or the gap is short
        assert m["drac_median"] >= 0 and 0 <= m["drac_above_critical"] <= 1 and 0 <= m["pet_below_1s"] <= 1
        assert "DRAC median" in text and "PET median" in text


@pytest.mark.slow
def test_the_default_fields_are_the_curves_point_at_the_default(study: dict) -> None:
    for name, default in (("mnn", SMALL_STUDY.threshold), ("cv", 5.0)):
        r = study["predictors"][name]
        point = next(p for p in r["curve"] if p["threshold"] == pytest.approx(default))
        assert point["recall"] == r["recall"]
        assert point["false_alarms_per_min"] == r["false_alarms_per_min"]
    assert [p["threshold"] for p in study["predictors"]["mnn"]["curve"]] == list(RISK_THRESHOLDS)
    assert [p["threshold"] for p in study["predictors"]["cv"]["curve"]] == list(CV_TIMES)


@pytest.mark.slow
def test_recall_falls_as_the_risk_threshold_rises_and_grows_with_cvs_time(study: dict) -> None:
    """A higher risk threshold only removes warnings (a shorter CV time too): no event gains a lead."""
    for name, sign in (("mnn", -1), ("cv", 1)):
        for lead in ("1s", "2s"):
            recall = [p["recall"][lead] or 0.0 for p in study["predictors"][name]["curve"]]
            assert all(sign * (b - a) >= -1e-12 for a, b in zip(recall, recall[1:])), (name, lead)


@pytest.mark.slow
def test_calibration_covers_every_predicted_conflict(study: dict) -> None:
    bins = study["calibration"]
    assert [b["bin"][0] for b in bins] == pytest.approx([0.1 * k for k in range(10)])
    assert sum(b["warnings"] for b in bins) > 0
    for b in bins:
        if b["warnings"]:
            assert b["bin"][0] - 1e-9 <= b["mean_risk"] <= b["bin"][1] + 1e-9
            assert 0.0 <= b["followed"] <= 1.0


@pytest.mark.slow
def test_more_episodes_run_until_the_minimum_of_events() -> None:
    few = run_conflict_study(StudySettings(episodes=1, duration=10.0, seed=0, min_events=10_000, bootstrap=0))
    assert few["episodes"] == 4  # capped at 4x the episodes asked for
    assert few["minutes"] == pytest.approx(4 * 10.0 / 60.0)


@pytest.mark.slow
def test_same_seed_same_study(study: dict) -> None:
    assert run_conflict_study(SMALL_STUDY) == study


def test_warnings_of_a_step_name_real_vehicles_and_come_within_the_horizon() -> None:
    env = RogueHighwayEnv(config={"ego_autopilot": True, "terminate_on_ego_crash": False})
    env.reset(seed=1)
    for _ in range(70):  # past the 3 s history: every rogue ready
        _, _, _, _, info = env.step(None)
    snap = traffic_snapshot(env)
    p = info["predictions"]
    assert p["ready"].all()
    for positions in (p["positions"], constant_velocity_lookahead(snap, p["ids"], p["offsets"])):
        w = conflict_warnings(snap, p["ids"], p["ready"], positions, p["offsets"])
        assert set(w["rogue_ids"].tolist()) <= set(p["ids"].tolist())
        assert set(w["other_ids"].tolist()) <= set(snap.vehicle_id.tolist())
        assert not np.any(w["rogue_ids"] == w["other_ids"])
        assert np.all((w["time_to_conflict"] > 0) & (w["time_to_conflict"] <= 5.0 + 1e-9))
    # No look-ahead ready, no warning.
    none = conflict_warnings(snap, p["ids"], np.zeros_like(p["ready"]), p["positions"], p["offsets"])
    assert len(none["rogue_ids"]) == 0
    env.close()


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--episodes", "0"], "--episodes = 0: expected an integer in [1, 10000]"),
        (["--duration", "nan"], "--duration = nan: expected a number in [1, 3600]"),
        (["--margin", "-1"], "--margin = -1.0: expected a number in [0, 10]"),
        (["--seed", "-4"], "--seed = -4: expected an integer in [0, 2**31)"),
        (["--threshold", "1.5"], "--threshold = 1.5: expected a number in [0, 1]"),
        (["--threshold", "nan"], "--threshold = nan: expected a number in [0, 1]"),
        (["--min-events", "-1"], "--min-events = -1: expected an integer in [0, 100000]"),
        (["--plot", "curves.svg"], "--plot curves.svg: expected a .png file name"),
    ],
)
def test_bad_flags_are_one_line(flags: list[str], message: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "roguesim", "conflicts", *flags], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 2
    assert out.stderr.strip() == f"roguesim conflicts: error: {message}"


@pytest.mark.slow
def test_json_and_plot_through_the_cli(tmp_path) -> None:
    png = tmp_path / "curves.png"
    out = subprocess.run(
        [
            sys.executable, "-m", "roguesim", "conflicts", "--episodes", "1", "--duration", "5",
            "--min-events", "0", "--json", "--plot", str(png),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert set(result["predictors"]) == {"mnn", "cv"}
    curve = result["predictors"]["mnn"]["curve"][0]
    assert set(curve) == {"threshold", "recall", "false_alarms_per_min"} and set(curve["recall"]) == {
        "1s",
        "2s",
    }
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_settings_name_the_field() -> None:
    with pytest.raises(RoguesimError, match=r"StudySettings.episodes = 2.5"):
        StudySettings(episodes=2.5).check()  # type: ignore[arg-type]
    with pytest.raises(RoguesimError, match=r"StudySettings.threshold = True"):
        StudySettings(threshold=True).check()
