"""The sequence MNN stepped frame by frame equals its offline evaluation on the same frames."""

from __future__ import annotations

import numpy as np

from roguesim.predictor.features import FRAME_FEATURES, FeatureConfig, FrameTable
from roguesim.predictor.seqmnn import SeqMNN, init_params, n_outputs
from roguesim.predictor.seqonline import SeqLookahead
from roguesim.predictor.seqtrain import Recording, feature_windows, knot_steps
from roguesim.predictor.tracks import Track


def recording(frames: int = 180, n: int = 6, dt: float = 0.05) -> Recording:
    rng = np.random.default_rng(4)
    x0, v, lane = rng.uniform(0, 150, n), rng.uniform(18, 30, n), rng.integers(0, 3, n)
    t = np.arange(frames)[:, None] * dt
    x = x0 + v * t + 2.0 * np.sin(0.7 * t + np.arange(n))
    y = lane * 4.0 + 0.5 * np.sin(1.3 * t + np.arange(n))
    vid, fr = np.repeat(np.arange(n), frames), np.tile(np.arange(frames), n)
    table = FrameTable(
        frame=fr,
        group=np.zeros_like(fr),
        vehicle=vid,
        x=x.T.reshape(-1),
        y=y.T.reshape(-1),
        vx=(np.gradient(x, axis=0) / dt).T.reshape(-1),
        vy=(np.gradient(y, axis=0) / dt).T.reshape(-1),
        lane=np.repeat(lane, frames),
        length=np.full(n * frames, 5.0),
        dt=dt,
    )
    tracks = [
        Track(
            key=f"veh={i}",
            positions=np.stack([x[:, i], y[:, i]], axis=1),
            dt=dt,
            meta={"rows": [i * frames, (i + 1) * frames], "episode": 0},
        )
        for i in range(n)
    ]
    return Recording(table, tracks, FeatureConfig().road)


def model(dt: float = 0.05, modes: int = 3) -> SeqMNN:
    F, knots = len(FRAME_FEATURES), knot_steps(dt)
    rng = np.random.default_rng(1)
    p = init_params(F, 6, n_outputs(modes, len(knots)), 0)
    p["b_o"] = rng.normal(size=p["b_o"].shape)
    return SeqMNN(
        params=p,
        x_mean=np.zeros(F),
        x_scale=np.full(F, 10.0),
        y_scale=np.full((len(knots), 2), 0.7),
        knots=knots,
        modes=modes,
        dt=dt,
        features=FeatureConfig(),
    )


def test_online_lookahead_equals_offline_on_the_same_frames():
    rec, m = recording(), model()
    sw = feature_windows(rec, rec.tracks, m.features)
    w = sw.windows
    steps = w.future.shape[1]
    last = w.history[:, -1]
    offline = m.predict(sw.seq, last, last - w.history[:, -2], steps)
    h = w.history.shape[1]
    per_track = len(rec.tracks[0]) - h - steps + 1
    look = SeqLookahead(m)
    targets = np.array([1, 4])
    checked = 0
    for f in range(len(rec.tracks[0])):
        idx = np.flatnonzero(rec.table.frame == f)
        frame = rec.table.frame_at(idx)
        out = look.step(frame, np.flatnonzero(np.isin(frame.vehicle, targets)))
        assert out["modes"].shape == (2, 3, steps, 2) and out["sigma"].shape == (2, 3, steps, 2)
        np.testing.assert_allclose(out["mode_probs"].sum(axis=1), 1.0)
        start = f - (h - 1)
        if 0 <= start < per_track:
            assert out["ready"].all()
            for r, v in enumerate(out["ids"]):
                i = int(v) * per_track + start  # window of track v starting at `start`
                for name in ("positions", "modes", "mode_probs", "sigma"):
                    np.testing.assert_allclose(out[name][r], offline[name][i], rtol=0, atol=1e-9)
                checked += 1
        elif f < 56:  # under the 15 samples 4 frames apart
            assert not out["ready"].any()
            here = np.stack([frame.x, frame.y], axis=1)[np.isin(frame.vehicle, targets)]
            np.testing.assert_array_equal(out["positions"][:, -1], here)  # the stand-in: where it is
    assert checked == 2 * per_track
