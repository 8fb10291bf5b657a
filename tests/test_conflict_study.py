"""roguesim conflicts: warnings from look-aheads scored against the conflicts that really happened."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from roguesim.conflict_study import StudySettings, format_study, run_conflict_study
from roguesim.envs import RogueHighwayEnv, traffic_snapshot
from roguesim.envs.conflict_warnings import conflict_warnings, constant_velocity_lookahead
from roguesim.errors import RoguesimError


@pytest.fixture(scope="module")
def study() -> dict:
    return run_conflict_study(StudySettings(episodes=1, duration=20.0, seed=0))


@pytest.mark.slow
def test_study_scores_both_predictors_on_the_same_events(study: dict) -> None:
    mnn, cv = study["predictors"]["mnn"], study["predictors"]["cv"]
    assert mnn["events"] == cv["events"]  # the same traffic, the same real conflicts
    for r in (mnn, cv):
        assert set(r) == {"events", "recall", "false_alarms_per_min", "median_lead_s", "alarms"}
        assert set(r["recall"]) == {"1s", "2s"}
        if r["events"]:
            assert 0.0 <= r["recall"]["2s"] <= r["recall"]["1s"] <= 1.0  # a 2 s lead is also a 1 s lead
        else:
            assert r["recall"] == {"1s": None, "2s": None}
        false_alarms = r["false_alarms_per_min"] * study["minutes"]
        assert false_alarms == pytest.approx(round(false_alarms), abs=1e-4)  # a whole number of alarms
        assert 0 <= round(false_alarms) <= r["alarms"]
    assert study["minutes"] == pytest.approx(20.0 / 60.0)
    assert "mnn" in format_study(study) and "recall@2s" in format_study(study)


@pytest.mark.slow
def test_same_seed_same_study(study: dict) -> None:
    assert run_conflict_study(StudySettings(episodes=1, duration=20.0, seed=0)) == study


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
    ],
)
def test_bad_flags_are_one_line(flags: list[str], message: str) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "roguesim", "conflicts", *flags], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 2
    assert out.stderr.strip() == f"roguesim conflicts: error: {message}"


@pytest.mark.slow
def test_json_output_through_the_cli() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "roguesim", "conflicts", "--episodes", "1", "--duration", "5", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert set(result["predictors"]) == {"mnn", "cv"}


def test_settings_name_the_field() -> None:
    with pytest.raises(RoguesimError, match=r"StudySettings.episodes = 2.5"):
        StudySettings(episodes=2.5).check()  # type: ignore[arg-type]
