"""roguesim.envs.online_seq: sequence MNN weights run live (distribution fields, accuracy, errors)."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from roguesim import envs
from roguesim.envs.errors import ConfigError
from roguesim.envs.online_seq import SeqOnlinePredictor
from roguesim.envs.snapshot import traffic_snapshot
from roguesim.envs.wrappers import RoguePredictionObservation
from roguesim.predictor.features import Frame
from roguesim.predictor.seqonline import SeqLookahead
from roguesim.predictor.weights_io import load_model, resolve_weights

STEPS = 90  # ready after 57 frames (14 samples x 4 frames + 1) and one earlier sight


def seq_config(**extra) -> dict:
    return {
        "normal_vehicles_count": 10,
        "rogue_vehicles_count": 5,
        "ego_autopilot": True,
        "prediction": {"weights": "synthetic-seq", **extra},
    }


@pytest.fixture(scope="module")
def episode() -> dict:
    """A short episode with the sequence weights: each step's predictions, accuracy and snapshot."""
    env = envs.RogueHighwayEnv(config=seq_config())
    _, info = env.reset(seed=2)
    record: dict[str, Any] = {"infos": [info], "snaps": [traffic_snapshot(env)], "env": env}
    for _ in range(STEPS):
        _, _, _, _, info = env.step(None)
        record["infos"].append(info)
        record["snaps"].append(traffic_snapshot(env))
    return record


def test_live_lookahead_equals_the_offline_seq_lookahead(episode: dict) -> None:
    look = SeqLookahead(load_model("synthetic-seq"))
    n_ready = 0
    for info, snap in zip(episode["infos"], episode["snaps"]):
        frame = Frame.of(snap.vehicle_id, snap.x, snap.y, snap.vx, snap.vy, snap.lane, snap.length)
        want = look.step(frame, np.flatnonzero(snap.is_rogue))
        got = info["predictions"]
        for name in ("ids", "ready", "positions", "modes", "mode_probs", "sigma"):
            np.testing.assert_array_equal(got[name], want[name], err_msg=name)
        n_ready += int(got["ready"].sum())
    assert n_ready > 5 * 20  # the comparison covered ready look-aheads, not only stand-ins


def test_new_fields_shapes_units_and_probabilities(episode: dict) -> None:
    p = episode["infos"][-1]["predictions"]
    n, K, N = len(p["ids"]), 6, 100
    assert n == 5 and p["ready"].all()
    assert p["positions"].shape == (n, N, 2) and p["modes"].shape == (n, K, N, 2)
    assert p["mode_probs"].shape == (n, K) and p["sigma"].shape == (n, K, N, 2)
    np.testing.assert_allclose(p["mode_probs"].sum(axis=1), 1.0, atol=1e-12)
    assert np.all(p["mode_probs"] >= 0) and np.all(p["sigma"] > 0)
    # positions is the mixture mean of the modes, in world metres ahead of the observed position.
    np.testing.assert_allclose(p["positions"], np.einsum("nk,nksd->nsd", p["mode_probs"], p["modes"]))
    np.testing.assert_allclose(p["offsets"], np.arange(1, N + 1) * 0.05)
    speed = np.abs(p["positions"][:, -1, 0] - p["observed"][:, 0]) / 5.0
    assert np.all((speed > 10) & (speed < 50))  # m/s: highway speeds, so metres and seconds
    assert np.all(np.abs(p["positions"][:, -1, 1] - p["observed"][:, 1]) < 12.0)  # within 3 lanes
    assert np.all(p["sigma"][:, :, -1] > p["sigma"][:, :, 0])  # spread grows with the horizon
    # Not ready at reset: current position everywhere, mode 0 with probability 1, no spread.
    p0 = episode["infos"][0]["predictions"]
    assert not p0["ready"].any()
    np.testing.assert_array_equal(p0["positions"], np.repeat(p0["observed"][:, None], N, axis=1))
    np.testing.assert_array_equal(p0["mode_probs"][:, 0], 1.0)
    np.testing.assert_array_equal(p0["sigma"], 0.0)


def test_live_accuracy_scores_the_mixture_mean(episode: dict) -> None:
    """accuracy() at 1 s equals the RMSE recomputed from the recorded look-aheads and positions."""
    infos = episode["infos"]
    h = 20  # 1 s at 20 Hz
    sq_mnn, sq_cv = [], []
    for s in range(len(infos) - h):
        p, later = infos[s]["predictions"], infos[s + h]["predictions"]
        prev = infos[max(s - 1, 0)]["predictions"]  # nothing is ready at s = 0
        for r in np.flatnonzero(p["ready"]):
            vid = p["ids"][r]
            (j,) = np.flatnonzero(later["ids"] == vid)
            truth = later["observed"][j]
            sq_mnn.append(np.sum((p["positions"][r, h - 1] - truth) ** 2))
            (k,) = np.flatnonzero(prev["ids"] == vid)
            cv = p["observed"][r] + h * (p["observed"][r] - prev["observed"][k])
            sq_cv.append(np.sum((cv - truth) ** 2))
    acc = infos[-1]["prediction_accuracy"]
    assert acc["count"][0] == len(sq_mnn) > 0
    assert acc["mnn"][0] == pytest.approx(np.sqrt(np.mean(sq_mnn)), rel=1e-12)
    assert acc["cv"][0] == pytest.approx(np.sqrt(np.mean(sq_cv)), rel=1e-12)
    assert acc["mnn"][0] < acc["cv"][0]  # the trained weights beat constant velocity at 1 s
    assert "MNN" in episode["env"].online_predictor.accuracy_table()


def test_conflict_warnings_run_on_the_mixture_mean(episode: dict) -> None:
    assert all(isinstance(info["conflicts"], list) for info in episode["infos"])
    assert isinstance(episode["env"].online_predictor, SeqOnlinePredictor)


def test_observation_wrapper_reads_the_sequence_lookahead() -> None:
    env = RoguePredictionObservation(envs.RogueHighwayEnv(config=seq_config()), num_vehicles=3, num_points=5)
    obs, _ = env.reset(seed=1)
    assert obs["mask"].tolist() == [0, 0, 0]
    for _ in range(60):
        obs, _, _, _, info = env.step(None)
    assert obs["predictions"].shape == (3, 5, 2) and obs["mask"].tolist() == [1, 1, 1]
    assert np.all(np.isfinite(obs["predictions"])) and np.any(obs["predictions"] != 0)
    assert "modes" in info["predictions"]


def test_rates_and_horizons_the_env_cannot_serve_are_one_line(tmp_path: Path) -> None:
    weights = tmp_path / "coarse.npz"
    shutil.copy(resolve_weights("ngsim-seq"), weights)  # a 0.1 s sequence MNN
    env = envs.RogueHighwayEnv(config=seq_config())
    with pytest.raises(ConfigError) as err:
        env.reset(options={"config": {"prediction": {"weights": str(weights)}}})
    msg = str(err.value)
    assert "\n" not in msg and str(weights) in msg and "0.1 s" in msg and "policy_frequency" in msg
    with pytest.raises(ConfigError, match=r"^config key 'prediction.horizon' = 6: .*only 5 s ahead$"):
        env.reset(options={"config": {"prediction": {"weights": "synthetic-seq", "horizon": 6.0}}})
    with pytest.raises(ConfigError, match=r"^config key 'prediction.history' = 2: .*read 3 s of history$"):
        env.reset(options={"config": {"prediction": {"weights": "synthetic-seq", "history": 2.0}}})
    # At the weights' own rate the same file runs (the env's lane geometry replaces NGSIM's).
    env.reset(options={"config": {"policy_frequency": 10, "prediction": {"weights": str(weights)}}})
    _, _, _, _, info = env.step(None)
    assert info["predictions"]["modes"].shape == (5, 6, 50, 2)


def test_default_weights_report_no_distribution_fields() -> None:
    env = envs.RogueHighwayEnv(config={**seq_config(), "prediction": True})
    _, info = env.reset(seed=0)
    assert sorted(info["predictions"]) == ["ids", "observed", "offsets", "positions", "ready", "time"]


def test_rendered_frame_draws_each_mode_by_its_probability() -> None:
    from highway_env.road.road import Road, RoadNetwork

    from roguesim.drawing import FrameRenderer, RenderSettings, world_to_pixels
    from roguesim.frames import KIND_EGO, KIND_ROGUE, FrameState

    positions = np.array([[200.0, 4.0], [240.0, 8.0]])
    k = np.arange(1, 101)
    mean = positions[1] + np.stack([1.5 * k, 0.0 * k], axis=1)
    likely = mean + [0.0, 2.0]  # 0.8: a path 2 m left of the mean, 0.2: 2 m right of it
    faint = mean - [0.0, 2.0]
    plain = FrameState(
        time=3.0,
        ids=np.array([0, 9]),
        positions=positions,
        headings=np.zeros(2),
        lengths=np.full(2, 5.0),
        widths=np.full(2, 2.0),
        kinds=np.array([KIND_EGO, KIND_ROGUE], np.int8),
        crashed=np.zeros(2, bool),
        pred_ids=np.array([9]),
        pred_positions=mean[None],
    )
    with_modes = dataclasses.replace(
        plain, pred_modes=np.stack([likely, faint])[None], pred_mode_probs=np.array([[0.8, 0.2]])
    )
    settings = RenderSettings(width=960, height=160, scaling=3.0, hud=False, labels=False)
    renderer = FrameRenderer(Road(RoadNetwork.straight_road_network(4)), settings)
    a = renderer.draw_rgb(plain, positions[0]).astype(int)
    b = renderer.draw_rgb(with_modes, positions[0]).astype(int)
    changed = np.abs(b - a).sum(axis=2)
    assert changed.sum() > 0
    origin = renderer.surface.origin
    (x0, y_likely), (_, y_faint) = world_to_pixels(np.array([likely[50], faint[50]]), origin, 3.0)
    _, y_mean = world_to_pixels(mean[50], origin, 3.0)
    strip = slice(x0 - 60, x0 + 60)
    assert changed[y_likely : y_likely + 2, strip].max() > 2 * changed[y_faint : y_faint + 2, strip].max() > 0
    # Nothing changes behind the rogue car, and the mean look-ahead is drawn the same.
    rx = world_to_pixels(positions[1], origin, 3.0)[0]
    assert changed[:, : rx - 12].sum() == 0
    np.testing.assert_array_equal(b[y_mean, strip], a[y_mean, strip])


def test_frames_from_a_live_env_carry_the_modes(episode: dict) -> None:
    from roguesim.frames import frame_from_env

    frame = frame_from_env(episode["env"], episode["infos"][-1])
    p = episode["infos"][-1]["predictions"]
    np.testing.assert_array_equal(frame.pred_modes, p["modes"][p["ready"]])
    np.testing.assert_array_equal(frame.pred_mode_probs, p["mode_probs"][p["ready"]])
