"""roguesim.envs.online: the online MNN look-ahead (batched states, rates, readiness, ids, live accuracy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import NGSIM_SAMPLE

from roguesim import envs
from roguesim.envs import online
from roguesim.envs.errors import ConfigError
from roguesim.envs.online import OnlinePredictor
from roguesim.envs.prediction_settings import prediction_settings
from roguesim.envs.traffic_arrays import F, I
from roguesim.predictor import MNNParams, load_weights, mnn_forecast, mnn_step, save_weights
from roguesim.predictor.kernels import rollout_positions

NGSIM_CSV = NGSIM_SAMPLE  # beside the repository in development; tests using it skip without it


def memory_params(dt: float = 0.05, seed: int = 3) -> MNNParams:
    """A network with every memory in use (non-zero alphas and beta), warm-up 10, scale 1 m."""
    base = MNNParams.initial(
        6, 4.0, seed=seed, init_scale=0.4, norm_scale=(1.5, 0.2), dt=dt, settings={"warmup": 10}
    )
    rng = np.random.default_rng(seed)
    return base.replace(
        alpha_i=rng.uniform(0.05, 0.6, 2),
        alpha_h=rng.uniform(0.05, 0.6, 6),
        alpha_L=rng.uniform(0.05, 0.6, 2),
        beta=rng.uniform(0.0, 0.5, 2),
    )


def cv_params(dt: float = 0.05) -> MNNParams:
    """A hand-made network whose prediction of the next difference is the last one (nearly linear tanh)."""
    W = np.zeros((2, 6))
    W[0, 0] = W[1, 1] = 1.0
    return MNNParams(
        W_i=W,
        F_i=np.zeros((2, 6)),
        W_h=W.T.copy(),
        F_h=np.zeros((6, 2)),
        alpha_i=np.zeros(2),
        alpha_h=np.zeros(6),
        alpha_L=np.zeros(2),
        beta=np.zeros(2),
        a=1e6,
        norm_scale=np.ones(2),
        dt=dt,
        settings={"warmup": 10},
    )


def curved_path(n: int, dt: float, x0: float = 100.0, y0: float = 4.0, speed: float = 25.0) -> np.ndarray:
    """(n, 2) positions of a vehicle weaving and changing speed (not something CV gets right)."""
    t = np.arange(n) * dt
    return np.stack([x0 + speed * t + 3.0 * np.sin(0.7 * t), y0 + 1.2 * np.sin(1.9 * t)], axis=1)


def run(pred: OnlinePredictor, paths: dict[int, np.ndarray], dt: float, steps: int) -> list:
    """Observe each vehicle id on its path (rows = steps; NaN rows = absent); return every Predictions."""
    out = []
    for i in range(steps):
        ids = [vid for vid, p in paths.items() if i < len(p) and not np.isnan(p[i, 0])]
        pos = np.array([paths[vid][i] for vid in ids]).reshape(len(ids), 2)
        out.append(pred.observe(np.array(ids, dtype=np.int64), pos, i * dt))
    return out


@pytest.mark.parametrize("a, spread", [(4.0, 1.0), (0.05, 30.0)])  # 2nd: the hidden tanh saturates
def test_compiled_rollout_equals_predictor_rollout_and_leaves_state(a: float, spread: float) -> None:
    params = memory_params().replace(a=a)
    state = params.new_state(7)
    rng = np.random.default_rng(0)
    for _ in range(40):
        mnn_step(params, state, spread * rng.normal(size=(7, 2)) + [1.5, 0.0])
    before = state.data.copy()
    origin = rng.normal(size=(7, 2)) * 100
    fast = rollout_positions(params, state, origin, 100, "numba")
    ref = rollout_positions(params, state, origin, 100, "numpy")
    assert fast.shape == (7, 101, 2)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fast[:, 0], origin)
    np.testing.assert_array_equal(state.data, before)


@pytest.mark.parametrize("obs_dt, weights_dt", [(0.05, 0.05), (0.05, 0.1), (0.1, 0.1)])
def test_first_lookahead_equals_the_offline_forecast(obs_dt: float, weights_dt: float) -> None:
    """At readiness the running state has seen exactly one 3 s window: the paper's forecast of it."""
    params = memory_params(weights_dt)
    path = curved_path(200, obs_dt)
    pred = OnlinePredictor(params, obs_dt)
    n_hist = round(3.0 / obs_dt)
    preds = run(pred, {5: path}, obs_dt, n_hist)
    assert not any(p.ready[0] for p in preds[:-1]) and preds[-1].ready[0]
    k = round(weights_dt / obs_dt)
    window = path[n_hist - 1 :: -k][::-1]  # the positions the ready phase was fed, at the weights' rate
    assert len(window) == round(3.0 / weights_dt)
    offline = mnn_forecast(params, window[None], round(5.0 / weights_dt))[0]
    online = preds[-1].positions[0]
    assert online.shape == (round(5.0 / obs_dt), 2)
    np.testing.assert_allclose(online[k - 1 :: k], offline, rtol=0, atol=1e-9)
    if k > 1:  # points between the weights' samples are linear interpolations
        np.testing.assert_allclose(online[0], 0.5 * (path[n_hist - 1] + offline[0]), atol=1e-9)


def test_finer_weights_feed_sub_differences() -> None:
    """20 Hz weights at a 10 Hz policy: a straight path split in two equals the 20 Hz forecast."""
    params = memory_params(0.05)
    path20 = np.stack([50 + 20.0 * np.arange(400) * 0.05, np.full(400, 8.0)], axis=1)
    pred = OnlinePredictor(params, 0.1)
    preds = run(pred, {1: path20[::2]}, 0.1, 30)
    assert preds[-1].ready[0] and not preds[-2].ready[0]
    offline = mnn_forecast(params, path20[:59][None], 100)[0]
    np.testing.assert_allclose(preds[-1].positions[0], offline[1::2], atol=1e-9)


@pytest.mark.slow
def test_straight_constant_speed_rogue_within_the_weights_own_evaluation() -> None:
    """A rogue on a straight constant-speed path in the env: live RMSE <= the weights' held-out RMSE."""
    if not NGSIM_CSV.is_file():
        pytest.skip(f"{NGSIM_CSV} (the NGSIM dev sample the ngsim weights were evaluated on) is absent")
    from roguesim.predictor.metrics import horizon_steps, rmse_at
    from roguesim.predictor.ngsim import load_ngsim
    from roguesim.predictor.windows import make_windows

    params = load_weights("ngsim")
    held_out = set(params.provenance["test_vehicles"])
    tracks = [t for t in load_ngsim(NGSIM_CSV).tracks if t.vehicle in held_out]
    w = make_windows(tracks)
    context = w.context_for(params.context_inputs) if params.context_inputs else None
    own = rmse_at(
        mnn_forecast(params, w.history, w.future.shape[1], context), w.future, horizon_steps(params.dt)
    )

    env = envs.RogueHighwayEnv(
        config={
            "normal_vehicles_count": 0,
            "rogue_vehicles_count": 1,
            "ego_autopilot": True,
            "rogue": {"behaviours": {"tailgating": 1.0}},
            "prediction": {"weights": "ngsim"},
        }
    )
    env.reset(seed=4)  # the ego starts in another lane than the rogue
    f, i = env.road.traffic.f, env.road.traffic.i
    row = int(env.road.traffic.alive_rows()[1])
    # Alone in its lane at its desired speed, IDM keeps it; the ego keeps pace in another lane so
    # the rogue is never recycled. No lateral wander: a truly straight path.
    f[row, F.V0] = f[row, F.SPEED]
    f[row, [F.N1_AMP, F.N2_AMP]] = 0.0
    f[row, F.Y], f[row, F.HEADING] = env.road.geometry.lane_y(int(i[row, I.LANE])), 0.0  # off its wander
    f[0, F.V0] = f[0, F.SPEED] = f[row, F.SPEED]
    assert i[row, I.LANE] != i[0, I.LANE]
    track = []
    for _ in range(260):
        env.step(None)
        track.append(f[row, [F.X, F.Y]].copy())
    track = np.array(track)
    step = np.diff(track, axis=0)
    assert np.ptp(step[:, 0]) < 1e-9 and np.ptp(track[:, 1]) < 1e-9  # truly straight, constant speed
    acc = env.online_predictor.accuracy()
    assert acc["count"][-1] > 50
    assert np.all(np.array(acc["mnn"]) <= own), (acc["mnn"], own.tolist())
    assert acc["cv"] == pytest.approx([0.0] * 5, abs=1e-9)


def test_cv_network_on_straight_path_is_exact() -> None:
    """Anchoring, cumulative sum and interpolation: a CV network on a straight path has no error."""
    for weights_dt in (0.05, 0.1):
        pred = OnlinePredictor(cv_params(weights_dt), 0.05)
        t = np.arange(300) * 0.05
        path = np.stack([10 + 27.0 * t, 2.0 - 0.3 * t], axis=1)
        preds = run(pred, {3: path}, 0.05, 300)
        p = preds[100]
        truth = path[101:201]
        np.testing.assert_allclose(p.positions[0], truth, atol=1e-6)
        assert max(pred.accuracy()["mnn"]) < 1e-6


def test_live_accuracy_known_answer() -> None:
    """Constant acceleration: CV from the last difference misses by a dt^2 n (n + 1) / 2 at n steps."""
    a, dt = 0.8, 0.05
    i = np.arange(400)
    path = np.stack([0.5 * a * (i * dt) ** 2, np.zeros(400)], axis=1)
    pred = OnlinePredictor(cv_params(), dt)
    run(pred, {9: path}, dt, 400)
    acc = pred.accuracy()
    n = np.array([20, 40, 60, 80, 100])
    expected = 0.5 * a * dt**2 * n * (n + 1)
    np.testing.assert_allclose(acc["cv"], expected, rtol=1e-9)
    np.testing.assert_allclose(acc["mnn"], expected, rtol=1e-5)
    assert acc["count"] == [400 - 59 - k for k in n]
    table = pred.accuracy_table()
    assert "MNN" in table and "constant velocity" in table and f"{expected[-1]:.3f}" in table


def test_lookahead_unchanged_by_other_vehicles() -> None:
    params = memory_params()
    a = curved_path(150, 0.05)
    b = curved_path(150, 0.05, x0=300.0, y0=8.0, speed=31.0)
    b[:20] = np.nan  # appears at step 20
    b[120:] = np.nan  # leaves at step 120
    alone = run(OnlinePredictor(params, 0.05), {1: a}, 0.05, 150)
    both = run(OnlinePredictor(params, 0.05), {2: b, 1: a}, 0.05, 150)
    for p, q in zip(alone, both):
        row = int(np.flatnonzero(q.ids == 1)[0])
        assert p.ready[0] == q.ready[row]
        # Equal up to BLAS rounding (a matrix product over 1 or 2 rows may round differently).
        np.testing.assert_allclose(p.positions[0], q.positions[row], rtol=0, atol=1e-9)
    assert both[100].ready.tolist() == [True, True] and both[60].ready.tolist() == [False, True]


def test_running_state_is_not_disturbed_by_the_rollout() -> None:
    params = memory_params()
    path = curved_path(120, 0.05)
    rolling = OnlinePredictor(params, 0.05)  # rolls out from step 59 on
    quiet = OnlinePredictor(params, 0.05, history=100.0)  # never ready: never rolls out
    run(rolling, {4: path}, 0.05, 120)
    run(quiet, {4: path}, 0.05, 120)
    assert rolling.current.ready[0] and not quiet.current.ready[0]
    np.testing.assert_array_equal(rolling.running_state(4), quiet.running_state(4))


def test_recycled_vehicle_gets_a_fresh_state() -> None:
    params = memory_params()
    old = curved_path(200, 0.05)
    new = curved_path(200, 0.05, x0=-400.0, speed=20.0)
    old[100:] = np.nan
    new[:100] = np.nan
    pred = OnlinePredictor(params, 0.05)
    preds = run(pred, {1: old, 2: new}, 0.05, 200)
    fresh = run(OnlinePredictor(params, 0.05), {2: new[100:]}, 0.05, 100)
    assert preds[99].ids.tolist() == [1] and preds[100].ids.tolist() == [2]
    assert not preds[100].ready[0] and not preds[158].ready[0] and preds[159].ready[0]
    np.testing.assert_array_equal(preds[199].positions, fresh[99].positions)
    assert pred.capacity == 8 and pred.tracked == 1


@pytest.mark.slow
def test_memory_is_bounded_over_a_long_run() -> None:
    """Ten simulated minutes of 6 vehicles, one replaced every 30 s: the arrays never grow."""
    pred = OnlinePredictor(cv_params(), 0.05)
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 500, (6, 2))
    ids = np.arange(6)
    sizes = []
    for step in range(12_000):
        if step and step % 600 == 0:  # every 30 s a new vehicle replaces one
            ids = ids.copy()
            ids[step // 600 % 6] = 100 + step
        pos = pos + [1.4, 0.0]
        pred.observe(ids, pos, step * 0.05)
        if step % 3000 == 2999:
            sizes.append(pred.nbytes())
    assert len(set(sizes)) == 1 and pred.capacity == 8 and pred.tracked == 6
    assert pred.accuracy()["count"][0] > 50_000


def test_prediction_settings_and_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert prediction_settings(None) is None and prediction_settings(False) is None
    assert prediction_settings({"enabled": False}) is None
    s = prediction_settings({"weights": "ngsim"})
    assert s["enabled"] and s["horizon"] == 5.0 and s["history"] == 3.0
    with pytest.raises(ConfigError, match=r"key 'prediction.horizn'; did you mean 'prediction.horizon'"):
        prediction_settings({"horizn": 5})
    with pytest.raises(ConfigError, match="prediction.history"):
        prediction_settings({"history": -1})
    with pytest.raises(ConfigError, match="prediction.backend"):
        prediction_settings({"backend": "cuda"})
    missing = tmp_path / "nope.npz"
    with pytest.raises(ConfigError, match=f"'prediction.weights' = '{missing}'.*does not exist"):
        envs.RogueHighwayEnv(
            config={
                "prediction": {"weights": str(missing)},
                "normal_vehicles_count": 2,
                "rogue_vehicles_count": 1,
            }
        )
    import roguesim.predictor.weights_io as wio

    monkeypatch.setattr(wio, "DEFAULT_WEIGHTS", "not-shipped")  # the default, whether or not it ships
    with pytest.raises(
        ConfigError, match=r"null \(the packaged default\).*predictor/weights/not-shipped\.npz"
    ):
        envs.RogueHighwayEnv(config={"normal_vehicles_count": 2, "rogue_vehicles_count": 1})
    odd = save_weights(cv_params(0.03), tmp_path / "odd.npz")
    with pytest.raises(ConfigError, match="dt 0.03 s and the observation step 0.05 s"):
        envs.RogueHighwayEnv(
            config={
                "prediction": {"weights": str(odd)},
                "normal_vehicles_count": 2,
                "rogue_vehicles_count": 1,
            }
        )
    with pytest.raises(ConfigError, match="prediction.horizon"):
        OnlinePredictor(cv_params(), 0.05, horizon=5.01)


def test_env_exposes_predictions_in_info_and_on_the_predictor(tmp_path: Path) -> None:
    weights = save_weights(memory_params(), tmp_path / "w.npz")
    cfg = {
        "normal_vehicles_count": 6,
        "rogue_vehicles_count": 3,
        "ego_autopilot": True,
        "prediction": {"weights": str(weights)},
    }
    env = envs.RogueHighwayEnv(config=cfg)
    _, info = env.reset(seed=4)
    assert info["predictions"]["ready"].tolist() == [False] * 3
    for step in range(1, 86):
        _, _, _, _, info = env.step(None)
        p = info["predictions"]
        current = env.online_predictor.current
        assert p["positions"] is current.positions and p["ids"].tolist() == current.ids.tolist()
        rogue_ids = sorted(v.vehicle_id for v in env.road.vehicles if v.is_rogue)
        assert sorted(p["ids"].tolist()) == rogue_ids
        assert p["positions"].shape == (3, 100, 2) and np.all(np.isfinite(p["positions"]))
        assert p["ready"].tolist() == [step >= 59] * 3
    assert info["prediction_accuracy"]["count"][0] > 0 and info["prediction_accuracy"]["mnn"][1] is None
    assert env.online_predictor.settings["weights"] == str(weights)
    same = env.online_predictor
    env.reset(seed=5)
    assert env.online_predictor is same  # same settings: reused, not reloaded
    env.reset(options={"config": {"prediction": False}})
    assert env.online_predictor is None
    _, _, _, _, info = env.step(None)
    assert "predictions" not in info


def test_hand_set_predictor_is_kept() -> None:
    env = envs.RogueHighwayEnv(
        config={"normal_vehicles_count": 3, "rogue_vehicles_count": 2, "prediction": False}
    )
    mine = OnlinePredictor(cv_params(), 0.05, horizon=2.0)
    env.online_predictor = mine
    _, info = env.reset(seed=0)
    assert env.online_predictor is mine and info["predictions"]["positions"].shape == (2, 40, 2)
    _, _, _, _, info = env.step(1)
    assert info["prediction_accuracy"]["horizons"] == [1.0, 2.0]


def horizon_params(dt: float, seed: int = 3) -> MNNParams:
    """A horizon network reading two context inputs, with every memory coefficient in use."""
    every = round(0.1 / dt)
    base = MNNParams.initial(
        5,
        4.0,
        seed=seed,
        init_scale=0.4,
        norm_scale=(1.5, 0.2, 2.0, 0.05),
        dt=dt,
        settings={"warmup": 10},
        inputs=("dx", "dy", "lead_dv", "lead_inv_gap"),
        horizon=tuple(range(every, round(5.0 / dt) + 1, every)),
    )
    rng = np.random.default_rng(seed)
    return base.replace(
        alpha_i=rng.uniform(0.05, 0.6, 4),
        alpha_h=rng.uniform(0.05, 0.6, 5),
        alpha_L=rng.uniform(0.05, 0.6, base.n_outputs),
        beta=rng.uniform(0.0, 0.5, base.n_outputs),
        out_scale=rng.uniform(0.5, 2.0, base.n_outputs),
    )


@pytest.mark.parametrize("obs_dt, weights_dt", [(0.05, 0.05), (0.05, 0.1)])
def test_horizon_network_first_lookahead_equals_the_offline_forecast(
    obs_dt: float, weights_dt: float
) -> None:
    """With context fed live, the first look-ahead is the offline forecast of the same window."""
    params = horizon_params(weights_dt)
    path = curved_path(200, obs_dt)
    t = np.arange(200) * obs_dt
    context = np.stack([np.sin(t), 0.02 + 0.01 * np.cos(2 * t)], axis=1)
    pred = OnlinePredictor(params, obs_dt)
    n_hist = round(3.0 / obs_dt)
    for i in range(n_hist):
        last = pred.observe(np.array([5]), path[i : i + 1], i * obs_dt, context[i : i + 1])
    assert last.ready[0]
    k = round(weights_dt / obs_dt)
    sel = np.arange(n_hist - 1, -1, -k)[::-1]
    offline = mnn_forecast(params, path[sel][None], round(5.0 / weights_dt), context[sel][None])[0]
    np.testing.assert_allclose(last.positions[0][k - 1 :: k], offline, rtol=0, atol=1e-9)
    with pytest.raises(ConfigError, match="context"):
        OnlinePredictor(params, obs_dt).observe(np.array([1]), path[:1], 0.0)


def test_road_kinematics_equal_the_traffic_snapshot() -> None:
    """The context's inputs gathered live are the snapshot's fields (one definition of each)."""
    from roguesim.envs.road_kinematics import road_kinematics
    from roguesim.envs.snapshot import traffic_snapshot

    env = envs.RogueHighwayEnv(config={"ego_autopilot": True, "prediction": False})
    env.reset(seed=3)
    for _ in range(30):
        env.step(None)
    ids, pos, vx, lane, rogue = road_kinematics(env.unwrapped)
    snap = traffic_snapshot(env)
    np.testing.assert_array_equal(ids, snap.vehicle_id)
    np.testing.assert_array_equal(pos, snap.positions)
    np.testing.assert_allclose(vx, snap.vx, rtol=1e-15, atol=1e-12)
    np.testing.assert_array_equal(lane, snap.lane)
    np.testing.assert_array_equal(rogue, snap.is_rogue)
    env.close()


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape, dtype and bytes (so -0.0 and 0.0 differ, and NaN equals itself)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _traffic(obs_dt: float, steps: int) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Six vehicles that appear, leave and come back under new ids, and a context per step."""
    paths = {}
    for vid in range(6):
        p = curved_path(steps, obs_dt, x0=60.0 * vid, y0=4.0 * (vid % 3), speed=20.0 + 2 * vid)
        p[: 7 * vid] = np.nan  # appear one after another
        if vid == 2:
            p[steps // 2 :] = np.nan  # leaves, and a new id takes over further on
            q = curved_path(steps, obs_dt, x0=-50.0, speed=33.0)
            q[: steps // 2 + 5] = np.nan
            paths[20] = q
        if vid == 4:
            p[40:44] = p[43]  # stands still for a few steps
        paths[vid] = p
    t = np.arange(steps) * obs_dt
    context = np.stack([np.sin(t), 0.02 + 0.01 * np.cos(2 * t), 0.1 * np.sin(3 * t), np.cos(t)], axis=1)
    return paths, context


@pytest.mark.parametrize("kind", ["horizon", "paper"])
@pytest.mark.parametrize("obs_dt, weights_dt", [(0.05, 0.05), (0.05, 0.1), (0.1, 0.05)])
def test_compiled_step_equals_the_numpy_reference_bit_for_bit(
    kind: str, obs_dt: float, weights_dt: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """backend "numba" (compiled passes around the network's NumPy calls) == "numpy" (the reference
    step): every look-ahead, readiness flag, running state and accuracy figure, to the bit. For the
    paper network both roll out with the compiled kernel (its own tolerance is tested above)."""
    if kind == "horizon":
        params = horizon_params(weights_dt).replace(
            inputs=("dx", "dy", "lead_dv", "lead_inv_gap", "lead_closing", "ahead_dv"),
            W_i=np.random.default_rng(1).normal(0, 0.4, (6, 5)),
            F_i=np.random.default_rng(2).normal(0, 0.4, (6, 5)),
            alpha_i=np.random.default_rng(3).uniform(0.05, 0.6, 6),
            norm_scale=(1.5, 0.2, 2.0, 0.05, 0.1, 2.0),
        )
    else:
        params = memory_params(weights_dt)
    steps = round(12.0 / obs_dt)
    paths, context = _traffic(obs_dt, steps)
    fast = OnlinePredictor(params, obs_dt, backend="numba")
    ref = OnlinePredictor(params, obs_dt, backend="numpy")
    if kind == "paper":
        monkeypatch.setattr(
            online, "rollout_positions", lambda p, s, o, n, backend: rollout_positions(p, s, o, n)
        )
    C = len(params.context_inputs)
    for i in range(steps):
        ids = [vid for vid, p in paths.items() if not np.isnan(p[i, 0])]
        pos = np.array([paths[vid][i] for vid in ids]).reshape(len(ids), 2)
        ctx = (context[i, :C] * (1 + np.arange(len(ids)))[:, None]) if C else None
        a = fast.observe(np.array(ids, dtype=np.int64), pos, i * obs_dt, ctx)
        b = ref.observe(np.array(ids, dtype=np.int64), pos, i * obs_dt, ctx)
        for field in ("ids", "ready", "observed", "positions", "offsets"):
            assert _same_bits(getattr(a, field), getattr(b, field)), (i, field)
        assert fast.accuracy() == ref.accuracy()
    assert fast.current.ready.all() and fast.accuracy()["count"][-1] > 0
    for name in ("_state", "_pos_hist", "_age", "_issued", "_pending", "_sse", "_count"):
        assert _same_bits(getattr(fast, name), getattr(ref, name)), name


@pytest.mark.slow
def test_env_predictions_and_warnings_equal_across_backends() -> None:
    """The default scenario stepped with prediction.backend "numba" and "numpy": the same infos."""
    infos = []
    for backend in ("numba", "numpy"):
        env = envs.RogueHighwayEnv(
            config={
                "ego_autopilot": True,
                "terminate_on_ego_crash": False,
                "prediction": {"backend": backend},
            }
        )
        env.reset(seed=11)
        steps = []
        for _ in range(130):
            _, _, _, _, info = env.step(None)
            steps.append((info["predictions"], info["prediction_accuracy"], info["conflicts"]))
        infos.append(steps)
        env.close()
    for (p, acc, conf), (q, acc_ref, conf_ref) in zip(*infos):
        for key in ("ids", "ready", "observed", "positions", "offsets"):
            assert _same_bits(p[key], q[key]), key
        assert acc == acc_ref and conf == conf_ref
    assert infos[0][-1][0]["ready"].all()
