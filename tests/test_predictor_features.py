"""The sequence MNN's feature module: a hand-made frame, and online == offline on the same frames."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.feature_ring import FeatureRing
from roguesim.predictor.features import (
    FRAME_FEATURES,
    SLOT_RANGE,
    FeatureConfig,
    Frame,
    FrameTable,
    frame_features,
    frames_features,
    window_sequences,
)


def col(name: str) -> int:
    return FRAME_FEATURES.index(name)


def hand_frame() -> Frame:
    # Target 0 in lane 1 at x = 100; lane 0 is to its left, lane 2 to its right.
    #   id:    0      1      2      3      4      5      6
    x = [100.0, 120.0, 150.0, 90.0, 110.0, 95.0, 300.0]
    lane = [1, 1, 1, 1, 0, 2, 1]
    y = [4.5, 4.0, 4.2, 3.9, 0.3, 8.1, 4.0]
    vx = [25.0, 20.0, 22.0, 27.0, 30.0, 24.0, 10.0]
    vy = [0.5, 0.0, 0.1, 0.0, -0.2, 0.0, 0.0]
    return Frame.of(np.arange(7) + 10, x, y, vx, vy, lane, [5.0, 4.0, 4.5, 5.0, 5.0, 12.0, 5.0])


def test_hand_made_frame_neighbours_and_masks():
    f = frame_features(hand_frame(), np.array([0]))[0]
    assert f[col("vx")] == 25.0 and f[col("vy")] == 0.5
    assert f[col("lat_off")] == pytest.approx(0.5)  # lane 1 centred at y = 4
    assert f[col("length")] == 5.0
    assert f[col("lanes_left")] == 1 and f[col("lanes_right")] == 1
    # Leader: id 11 at +20 m; leader's leader: id 12 at +50 m (id 16 at +200 m is out of range).
    assert [f[col(f"lead_{v}")] for v in ("dx", "dy", "dvx", "dvy", "mask")] == pytest.approx(
        [20.0, -0.5, -5.0, -0.5, 1.0]
    )
    assert [f[col(f"lead2_{v}")] for v in ("dx", "dvx", "mask")] == pytest.approx([50.0, -3.0, 1.0])
    assert [f[col(f"follow_{v}")] for v in ("dx", "dvx", "mask")] == pytest.approx([-10.0, 2.0, 1.0])
    # Left lane (0): one vehicle ahead, none behind; right lane (2): one behind, none ahead.
    assert [f[col(f"left_ahead_{v}")] for v in ("dx", "dy", "dvx", "mask")] == pytest.approx(
        [10.0, -4.2, 5.0, 1.0]
    )
    assert f[col("left_behind_mask")] == 0.0 and f[col("left_behind_dx")] == -SLOT_RANGE
    assert f[col("left_behind_dvx")] == 0.0
    assert [f[col(f"right_behind_{v}")] for v in ("dx", "dvx", "mask")] == pytest.approx([-5.0, -1.0, 1.0])
    assert f[col("right_ahead_mask")] == 0.0 and f[col("right_ahead_dx")] == SLOT_RANGE
    # Traffic ahead in lane within 100 m: ids 11, 12 (dv -5, -3); left within 50 m: id 14 (+5).
    assert f[col("ahead_dv")] == pytest.approx(-4.0)
    assert f[col("ahead_count")] == pytest.approx(0.2)
    assert f[col("left_ahead_dv")] == pytest.approx(5.0)
    assert f[col("right_ahead_dv")] == 0.0


def test_rows_are_vectorised_and_equal_one_by_one():
    frame = hand_frame()
    every = frame_features(frame)
    one = np.concatenate([frame_features(frame, np.array([i])) for i in range(7)])
    np.testing.assert_array_equal(every, one)
    # The far vehicle (id 16): nobody within 100 m in its lane (id 12 is 150 m behind).
    assert every[6, col("lead_mask")] == 0.0 and every[6, col("follow_mask")] == 0.0
    assert every[2, col("follow_dx")] == -30.0  # id 12 follows id 11, 30 m behind


def test_bad_frame_refused():
    with pytest.raises(PredictorError, match="same shape"):
        Frame.of([1, 2], [0.0], [0.0, 1.0], [0, 0], [0, 0], [0, 0], [5, 5])


def random_recording(frames: int = 40, n: int = 9, seed: int = 3) -> FrameTable:
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0, 200, n)
    v = rng.uniform(15, 30, n)
    lane = rng.integers(0, 3, n)
    t = np.arange(frames)[:, None] * 0.05
    x = x0 + v * t + np.sin(t * (1 + np.arange(n)))  # (frames, n)
    y = lane * 4.0 + 0.3 * np.cos(t * 2 + np.arange(n))
    # Rows sorted by vehicle then frame, as tracks are stored.
    vid = np.repeat(np.arange(n), frames)
    fr = np.tile(np.arange(frames), n)
    xr, yr = x.T.reshape(-1), y.T.reshape(-1)
    return FrameTable(
        frame=fr,
        group=np.zeros_like(fr),
        vehicle=vid,
        x=xr,
        y=yr,
        vx=np.gradient(x, axis=0).T.reshape(-1) / 0.05,
        vy=np.gradient(y, axis=0).T.reshape(-1) / 0.05,
        lane=np.repeat(lane, frames),
        length=np.full(len(fr), 5.0),
        dt=0.05,
    )


def test_online_ring_equals_offline_sequences():
    table = random_recording()
    config = FeatureConfig(history_s=1.0, seq_dt=0.2)  # 5 samples, 4 frames apart
    frames = 40
    offline = frames_features(table, np.arange(len(table)), config.road)
    ring = FeatureRing(config, dt=0.05)
    targets = np.array([0, 3, 7])
    stride, steps = config.stride(0.05), config.seq_steps
    assert (steps, stride) == (5, 4)
    for f in range(frames):
        idx = np.flatnonzero(table.frame == f)  # one frame as the live table would give it
        frame = table.frame_at(idx)
        rows = np.flatnonzero(np.isin(frame.vehicle, targets))
        ring.push(frame, rows)
        seq, ready = ring.sequences(targets)
        need = (steps - 1) * stride
        assert ready.all() == (f >= need)
        if f >= need:
            ends = targets * frames + f  # row of (vehicle, frame f) in the table
            want = window_sequences(offline, ends, steps, stride)
            np.testing.assert_allclose(seq, want, rtol=0, atol=1e-12)
    # An id the ring never saw is not ready.
    _, ready = ring.sequences(np.array([99]))
    assert not ready[0]


def test_stride_must_be_whole_frames():
    with pytest.raises(PredictorError, match="seq_dt"):
        FeatureConfig(seq_dt=0.15).stride(0.1)
