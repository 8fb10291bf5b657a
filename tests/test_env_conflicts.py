"""Conflict warnings in the env: info["conflicts"], the config key, the wrapper's flags, the frames."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim import envs
from roguesim.envs.conflict_warnings import bodies_of, conflict_warnings, road_bodies
from roguesim.envs.overlay import CONFLICT_ORANGE, conflict_marks, draw_conflicts

SMALL = {"ego_autopilot": True, "terminate_on_ego_crash": False}
SEQ = {**SMALL, "prediction": {"weights": "synthetic-seq"}}  # look-aheads with modes


def _run_until_warned(env, steps: int = 1200) -> dict:
    for _ in range(steps):
        _, _, _, _, info = env.step(None)
        if info["conflicts"]:
            return info
    pytest.fail("no conflict warning in a whole episode")


@pytest.mark.slow
def test_info_carries_this_steps_warnings_equal_to_a_fresh_computation() -> None:
    env = envs.RogueHighwayEnv(config=SEQ)
    _, info = env.reset(seed=0)
    assert info["conflicts"] == []  # nothing is ready at reset
    info = _run_until_warned(env)
    w = env.conflicts
    p = env.online_predictor.current
    assert p.modes is not None and p.modes.shape[1] > 1
    again = conflict_warnings(
        envs.traffic_snapshot(env), p.ids, p.ready, p.positions, p.offsets, 1.0, p.modes, p.mode_probs, 0.45
    )
    for key in ("rogue_ids", "other_ids", "risk", "time_to_conflict", "where"):
        np.testing.assert_array_equal(w[key], again[key])
    assert info["conflicts"][0] == {
        "rogue_id": int(w["rogue_ids"][0]),
        "other_id": int(w["other_ids"][0]),
        "risk": float(w["risk"][0]),
        "time_to_conflict": float(w["time_to_conflict"][0]),
        "where": tuple(w["where"][0].tolist()),
    }
    assert len(info["conflicts"]) == len(w["rogue_ids"])
    rogue = set(envs.traffic_snapshot(env).vehicle_id[envs.traffic_snapshot(env).is_rogue].tolist())
    assert set(w["rogue_ids"].tolist()) <= rogue
    assert np.all((w["time_to_conflict"] > 0) & (w["time_to_conflict"] <= 5.0 + 1e-9))
    assert np.all((w["risk"] >= 0.45) & (w["risk"] <= 1.0 + 1e-9))
    # A higher threshold keeps exactly the riskier of the same warnings.
    high = conflict_warnings(
        envs.traffic_snapshot(env), p.ids, p.ready, p.positions, p.offsets, 1.0, p.modes, p.mode_probs, 0.8
    )
    np.testing.assert_array_equal(high["rogue_ids"], w["rogue_ids"][w["risk"] >= 0.8])
    np.testing.assert_array_equal(high["other_ids"], w["other_ids"][w["risk"] >= 0.8])
    env.close()


def test_a_point_predictors_risk_is_zero_or_one() -> None:
    env = envs.RogueHighwayEnv(config=SMALL)  # the packaged horizon network: one path, no modes
    env.reset(seed=0)
    info = _run_until_warned(env)
    assert {c["risk"] for c in info["conflicts"]} == {1.0}
    env.close()


@pytest.mark.parametrize("value", [1.5, -0.1, float("nan"), True, "0.5", None])
def test_conflict_threshold_outside_0_1_is_one_line_naming_the_key(value) -> None:
    with pytest.raises(envs.ConfigError) as err:
        envs.RogueHighwayEnv(config={"conflict_threshold": value})
    msg = str(err.value)
    assert msg.startswith("config key 'conflict_threshold' = ") and "\n" not in msg


def test_road_bodies_equal_the_snapshots() -> None:
    env = envs.RogueHighwayEnv(config=SMALL)
    env.reset(seed=3)
    for _ in range(30):
        env.step(None)
    fast, ref = road_bodies(env), bodies_of(envs.traffic_snapshot(env))
    for a, b in zip(fast, ref):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_vector_envs_gather_warnings_of_different_counts() -> None:
    import gymnasium as gym

    def make() -> gym.Env:
        return envs.RogueHighwayEnv(config=SMALL)

    vec = gym.vector.SyncVectorEnv([make, make])
    vec.reset(seed=[0, 1])
    counts = set()
    for _ in range(150):
        *_, infos = vec.step(np.array([1, 1]))
        counts.add(tuple(len(c) for c in infos["conflicts"]))
    assert any(a != b for a, b in counts)  # the sub-envs warned of different numbers at once
    vec.close()


def test_conflict_margin_none_turns_warnings_off_and_bad_values_are_refused() -> None:
    env = envs.RogueHighwayEnv(config={**SMALL, "conflict_margin": None})
    env.reset(seed=0)
    _, _, _, _, info = env.step(None)
    assert "conflicts" not in info
    with pytest.raises(envs.ConfigError, match=r"'conflict_margin' = -2"):
        envs.RogueHighwayEnv(config={"conflict_margin": -2})
    with pytest.raises(envs.ConfigError, match="conflicts = True: the env raises no conflict warnings"):
        envs.RoguePredictionObservation(env, conflicts=True)


def test_wrapper_flags_the_rogues_predicted_to_meet_the_ego() -> None:
    env = envs.RoguePredictionObservation(envs.RogueHighwayEnv(config=SMALL), num_vehicles=4, conflicts=True)
    obs, _ = env.reset(seed=0)
    assert obs["conflicts"].shape == (4,) and not obs["conflicts"].any()
    base = env.unwrapped
    for _ in range(70):
        obs, *_ = env.step(None)
    # Fake a warning of the nearest rogue against the ego 1 s ahead: urgency 1 - 1/5.
    ids = base.online_predictor.current.ids
    gap = base.online_predictor.current.observed - base.vehicle.position
    nearest = int(ids[np.argmin(np.hypot(gap[:, 0], gap[:, 1]))])
    base.conflicts = {
        "rogue_ids": np.array([nearest, nearest]),
        "other_ids": np.array([base.vehicle.vehicle_id, base.vehicle.vehicle_id]),
        "risk": np.array([0.5, 0.9]),
        "time_to_conflict": np.array([2.0, 1.0]),
        "where": np.zeros((2, 2)),
    }
    out = env.observation(obs["observation"])
    assert out["conflicts"][0] == pytest.approx(0.8)
    assert not out["conflicts"][1:].any()
    assert env.observation_space.contains(out)


def test_conflict_marks_are_drawn_in_orange() -> None:
    pixels = np.zeros((200, 100, 3), np.uint8)
    rogue, point = np.array([[20.0, 10.0]]), np.array([[30.0, 10.0]])
    draw_conflicts(pixels, np.zeros(2), 5.0, rogue, point)
    orange = np.all(pixels == CONFLICT_ORANGE, axis=2)
    assert orange[150, 50]  # the cross's centre: the conflict point at 5 px per metre
    assert orange.sum() > 40 and not orange[100, 50]  # a ring around the rogue, empty inside
    xy, points = conflict_marks(
        np.array([7, 9]),
        np.array([[1.0, 2.0], [3.0, 4.0]]),
        {"rogue_ids": np.array([9, 9]), "where": np.array([[5.0, 5.0], [6.0, 6.0]])},
    )
    np.testing.assert_array_equal(xy, [[3.0, 4.0]])  # one ring per warned rogue
    assert len(points) == 2


def test_compiled_warnings_equal_the_numpy_reference_at_every_step() -> None:
    """The live risk (one compiled pass) == the NumPy reference on the same bodies and look-aheads
    (with modes), to the bit, step after step of the default scenario."""
    env = envs.RogueHighwayEnv(config=SEQ)
    env.reset(seed=2)
    warned = 0
    for step in range(1200):  # every step compared, until some have warned (and at least 160 steps)
        if warned > 0 and step >= 160:
            break
        env.step(None)
        p = env.online_predictor.current
        ref = conflict_warnings(
            road_bodies(env), p.ids, p.ready, p.positions, p.offsets, 1.0, p.modes, p.mode_probs,
            threshold=0.45, backend="numpy",
        )  # fmt: skip
        for key in ("rogue_ids", "other_ids", "risk", "time_to_conflict", "where"):
            a, b = env.conflicts[key], ref[key]
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), key
        warned += len(ref["rogue_ids"])
    assert warned > 0
    env.close()


@pytest.mark.parametrize("m, n", [(100, 20), (5000, 1000)])
def test_rows_of_is_the_last_row_of_each_id(m, n):
    """Small tables are scanned, large ones binary-searched: the same answers (the last of repeated ids)."""
    from roguesim.envs.conflict_warnings import rows_of

    rng = np.random.default_rng(m)
    table = rng.integers(0, m // 2, m)  # ids repeat
    ids = rng.integers(-1, m, n)  # some absent
    want = np.array([max(np.flatnonzero(table == v), default=-1) for v in ids])
    assert np.array_equal(rows_of(table, ids), want)
