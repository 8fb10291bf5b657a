"""The compiled online passes equal their references: the forward-only inference pass against the
training model's forward and `SeqMNN.predict`, the compiled frame features against the NumPy ones,
and the fixed feature ring against its own gathered sequences through vehicles leaving and coming."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.predictor.errors import PredictorError
from roguesim.predictor.feature_ring import FeatureRing
from roguesim.predictor.features import (
    FRAME_FEATURES,
    HIGHWAY_ROAD,
    NGSIM_ROAD,
    FeatureConfig,
    Frame,
    frame_features,
)
from roguesim.predictor.frame_kernel import frame_features_compiled
from roguesim.predictor.seqfast import SeqInference, knot_plan
from roguesim.predictor.seqmnn import SeqMNN, forward, init_params, n_outputs
from roguesim.predictor.seqtrain import knot_steps
from roguesim.predictor.weights_io import load_model


def random_model(hidden: int = 9, modes: int = 4, dt: float = 0.05, seed: int = 3) -> SeqMNN:
    """A model with every parameter random (memory coefficients spread over (0, 1))."""
    F, knots = len(FRAME_FEATURES), knot_steps(dt)
    rng = np.random.default_rng(seed)
    p = init_params(F, hidden, n_outputs(modes, len(knots)), seed)
    for name in p:
        p[name] = p[name] + rng.normal(scale=0.8, size=p[name].shape)
    p["theta_i"] = rng.normal(scale=2.0, size=F)
    p["theta_h"] = rng.normal(scale=2.0, size=hidden)
    return SeqMNN(
        params=p,
        x_mean=rng.normal(size=F),
        x_scale=rng.uniform(0.5, 3.0, F),
        y_scale=rng.uniform(0.2, 5.0, (len(knots), 2)),
        knots=knots,
        modes=modes,
        dt=dt,
        features=FeatureConfig(),
        sigma_scale=rng.uniform(0.5, 2.0, (len(knots), 2)),
    )


def random_sequences(model: SeqMNN, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T, F = model.features.seq_steps, len(FRAME_FEATURES)
    return model.x_mean + model.x_scale * rng.normal(scale=3.0, size=(n, T, F))


@pytest.mark.parametrize("weights", ["random", "synthetic-seq", "ngsim-seq"])
def test_inference_equals_the_training_forward_and_predict(weights):
    model = random_model() if weights == "random" else load_model(weights)
    steps = model.knots[-1]
    fast = SeqInference(model, steps)
    rng = np.random.default_rng(1)
    for n in (1, 20, 37):  # 37: the buffers grow
        seq = random_sequences(model, n, seed=n)
        last, u = rng.normal(scale=100.0, size=(n, 2)), rng.normal(size=(n, 2))
        z_ref, _ = forward(model.params, (seq - model.x_mean) / model.x_scale)
        np.testing.assert_allclose(fast.outputs_z(seq), z_ref, rtol=0, atol=1e-9)
        want = model.predict(seq, last, u, steps)
        got = fast.predict(seq, last, u)
        for name in ("positions", "modes", "mode_probs", "sigma"):
            np.testing.assert_allclose(got[name], want[name], rtol=0, atol=1e-9, err_msg=name)
        assert np.abs(got["positions"] - last[:, None]).max() > 1.0  # not the stand-in


def test_saturated_and_tiny_activations_match_tanh():
    # Pre-activations from 1e-12 to 1e3: the polynomial tanh against NumPy's at both ends.
    model = random_model(hidden=5, modes=2)
    fast = SeqInference(model, model.knots[-1])
    for scale in (1e-12, 1e-3, 1.0, 30.0, 1e3):
        seq = model.x_mean + model.x_scale * scale * random_sequences(model, 4, seed=7)
        z_ref, _ = forward(model.params, (seq - model.x_mean) / model.x_scale)
        np.testing.assert_allclose(fast.outputs_z(seq), z_ref, rtol=0, atol=1e-9 * max(1.0, scale))


def test_stand_in_rows_and_shorter_horizons():
    model = random_model()
    fast = SeqInference(model, 37)  # 37 steps: between two knots
    seq = random_sequences(model, 3)
    last, u = np.arange(8.0).reshape(4, 2), np.ones((4, 2))
    out = fast.empty_outputs(4)
    src = np.array([2, -1, 0, 1])
    fast.predict_into(seq, src, last, u, out)
    want = model.predict(seq, last[[0, 2, 3]][[1, 2, 0]], u[:3], 37)  # windows 0, 1, 2 at rows 2, 3, 0
    for name in ("positions", "modes", "mode_probs", "sigma"):
        np.testing.assert_allclose(out[name][[2, 3, 0]], want[name], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(out["positions"][1], np.repeat(last[1][None], 37, axis=0))
    np.testing.assert_array_equal(out["mode_probs"][1], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(out["sigma"][1], 0.0)
    with pytest.raises(PredictorError, match="steps ahead"):
        knot_plan(model.knots, model.knots[-1] + 1)
    with pytest.raises(PredictorError, match="shape"):
        fast.outputs_z(seq[:, :3])


def random_frame(rng: np.random.Generator, n: int, ties: bool) -> Frame:
    x = rng.uniform(0, 600, n)
    if ties:
        x = np.round(x / 25.0) * 25.0  # equal gaps: the first vehicle of the frame wins
    return Frame.of(
        rng.permutation(n) + 5,
        x,
        rng.uniform(-2, 14, n),
        rng.uniform(15, 35, n),
        rng.normal(0, 1, n),
        rng.integers(0, 4, n),
        rng.uniform(4, 12, n),
    )


def test_compiled_frame_features_equal_numpy():
    rng = np.random.default_rng(1)
    for trial in range(200):
        frame = random_frame(rng, int(rng.integers(1, 120)), ties=trial % 3 == 0)
        rows = rng.choice(len(frame.x), size=min(len(frame.x), 20), replace=False)
        for road in (HIGHWAY_ROAD, NGSIM_ROAD):
            want = frame_features(frame, rows, road)
            np.testing.assert_allclose(frame_features_compiled(frame, rows, road), want, rtol=0, atol=1e-12)
    assert frame_features_compiled(frame, np.zeros(0, np.int64), HIGHWAY_ROAD).shape == (
        0,
        len(FRAME_FEATURES),
    )


def test_ring_reuses_slots_and_forgets_vehicles_that_left():
    config = FeatureConfig(history_s=1.0, seq_dt=0.2)  # 5 samples 4 frames apart: a ring of 17
    ring = FeatureRing(config, dt=0.05)
    rng = np.random.default_rng(2)
    history: list[dict[int, np.ndarray]] = []  # per frame: id -> its features
    for f in range(240):
        # 60 ids over time, about 12 on the road at once; some skip frames, some leave for good.
        ids = np.array(
            [i for i in range(60) if f // 4 <= i + 6 and i <= f // 4 + 6 and (i + f) % 9], np.int64
        )
        n = len(ids)
        frame = Frame.of(ids, rng.uniform(0, 200, n), rng.uniform(0, 8, n), rng.uniform(20, 30, n),
                         np.zeros(n), rng.integers(0, 3, n), np.full(n, 5.0))  # fmt: skip
        feats = ring.push(frame, np.arange(n))
        history.append(dict(zip(ids.tolist(), feats)))
        asked = np.arange(-1, 61)
        seq, ready = ring.sequences(asked)
        for k, vid in enumerate(asked.tolist()):
            frames = [f - (4 - s) * 4 for s in range(5)]
            expect = frames[0] >= 0 and all(vid in history[g] for g in frames)
            assert ready[k] == expect, (f, vid)
            if expect:
                np.testing.assert_array_equal(seq[k], np.stack([history[g][vid] for g in frames]))
            else:
                assert not seq[k].any()
    assert ring.ring.shape[1] <= 32  # slots grow with the vehicles at once (~13), not with all 60 ids


class _Tables:
    """An owner of slot tables, as FeatureRing and SeqOnlinePredictor are."""

    def __init__(self) -> None:
        self.id, self.seen = np.full(2, -1, np.int64), np.zeros(2, np.int64)

    def get(self) -> tuple[np.ndarray, np.ndarray]:
        return self.id, self.seen

    def grow(self, k: int) -> None:
        extra = max(2, k)
        self.id = np.concatenate([self.id, np.full(extra, -1, np.int64)])
        self.seen = np.concatenate([self.seen, np.zeros(extra, np.int64)])


@pytest.mark.parametrize("keep", [0, 3])
def test_slot_assignment_frees_after_keep_frames_and_grows(keep):
    from roguesim.predictor.slot_kernel import assign_slots

    tables = _Tables()
    held: dict[int, int] = {}  # the expected id -> slot
    last: dict[int, int] = {}
    rng = np.random.default_rng(keep)
    for now in range(60):
        ids = rng.choice(12, size=int(rng.integers(0, 7)), replace=False)
        slots, new = assign_slots(tables.get, tables.grow, now, keep, ids)
        for vid in list(held):  # the reference: free what was not seen for more than keep frames
            if vid not in ids and last[vid] < now - keep:
                del held[vid]
        taken = set(held.values())
        for k, vid in enumerate(ids.tolist()):
            if vid in held:
                assert slots[k] == held[vid] and not new[k]
            else:
                free = min(s for s in range(len(tables.id)) if s not in taken)
                assert slots[k] == free and new[k]
                held[vid] = free
                taken.add(free)
            last[vid] = now
        assert {int(v) for v in tables.id if v >= 0} == set(held)
    assert len(tables.id) <= 16  # grown with the ids held at once (at most 12), not with all those seen
