"""Same seed -> identical video frames and identical training results; different seed -> different.

Datasets are covered where they are made: tests/test_generate.py checks byte-identical output for
the same seed (whatever the worker count) and different data for another seed;
tests/test_generate_interrupt.py checks that runs interrupted by SIGINT or SIGKILL and resumed
equal an uninterrupted run byte for byte. Here: video frames (drawn and decoded) and training.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from roguesim.clip import clip_env, draw_clip
from roguesim.drawing import FrameRenderer, RenderSettings, frame_is_blank
from roguesim.frames import env_frames
from roguesim.predictor import MNNParams, Track, load_weights
from roguesim.predictor.train import TrainSettings, train_mnn

WEIGHTS = "ngsim"  # packaged and tracked
ARRAYS = ("W_i", "F_i", "W_h", "F_h", "alpha_i", "alpha_h", "alpha_L", "beta", "norm_scale")


class _Frames:
    """A writer that keeps every frame's bytes."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


def raw_clip(seed: int, frames: int = 8, skip: int = 64) -> tuple[list[bytes], FrameRenderer]:
    """Raw frames of a short live-mode clip starting once the predictor is warm (3.2 s in)."""
    env = clip_env(seed, (skip + frames) / 20.0, WEIGHTS)
    try:
        renderer = FrameRenderer(env.unwrapped.road, RenderSettings(width=320, height=96, scaling=3.0))
        sink = _Frames()
        source = env_frames(env, skip + frames)
        drawn, _, _ = draw_clip(source, sink, renderer, frames, 20.0, future=False, skip=skip)
        assert drawn == frames
        assert env.unwrapped.online_predictor.current.ready.any(), "the clip shows look-aheads"
    finally:
        env.close()
    return sink.frames, renderer


def test_same_seed_draws_identical_frames_and_another_seed_does_not():
    first, renderer = raw_clip(seed=5)
    again, _ = raw_clip(seed=5)
    other, _ = raw_clip(seed=6)
    assert not any(frame_is_blank(renderer.to_rgb(f)) for f in first)
    assert len(first) == len(again) and all(a == b for a, b in zip(first, again))
    assert sum(a != b for a, b in zip(first, other)) == len(first)


def _headless() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["SDL_VIDEODRIVER"] = "dummy"
    return env


def _start(*argv: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "roguesim", *argv],
        cwd=cwd,
        env=_headless(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _finish(proc: subprocess.Popen) -> None:
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err


@pytest.mark.slow
def test_rendered_videos_decode_to_identical_frames(tmp_path):
    """The whole path, simulation to encoder, twice in separate processes with one seed."""
    args = ("--seconds", "1", "--size", "320x96", "--zoom", "3", "--weights", WEIGHTS, "--no-progress")
    procs = [
        _start("render", "--out", f"clip{i}.mp4", "--seed", str(seed), *args, cwd=tmp_path)
        for i, seed in enumerate((5, 5, 6))
    ]
    for proc in procs:
        _finish(proc)
    a, b, c = (iio.imread(tmp_path / f"clip{i}.mp4") for i in range(3))
    assert a.shape == (20, 96, 320, 3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def _tracks(n: int = 6, length: int = 90) -> list[Track]:
    rng = np.random.default_rng(11)
    tracks = []
    for i in range(n):
        u = np.column_stack(
            [np.full(length, 2.0) + 0.2 * rng.normal(size=length), 0.05 * rng.normal(size=length)]
        )
        tracks.append(Track(f"t:veh={i}", np.cumsum(u, axis=0), 0.1, meta={"vehicle": f"v{i}"}))
    return tracks


def _recorded(params: MNNParams) -> dict:
    """Training settings as recorded, without the wall-clock duration (which no run repeats)."""
    return {k: v for k, v in params.settings.items() if k != "seconds"}


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_same_seed_trains_identical_weights(backend):
    settings = TrainSettings(epochs=4, seed=3, backend=backend, eta=1e-3)
    a = train_mnn(_tracks(), settings, progress=False)
    b = train_mnn(_tracks(), settings, progress=False)
    c = train_mnn(_tracks(), TrainSettings(epochs=4, seed=4, backend=backend, eta=1e-3), progress=False)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert _recorded(a) == _recorded(b) and a.provenance == b.provenance
    assert not np.array_equal(a.W_i, c.W_i)  # another seed: other initial weights and order


@pytest.mark.slow
def test_train_command_twice_gives_identical_weights(tmp_path):
    """Two `roguesim train` processes with one seed write the same arrays and settings; the files
    differ only in the recorded training time."""
    lines = ["Vehicle_ID,Frame_ID,Local_X,Local_Y"]
    rng = np.random.default_rng(0)
    for veh in range(1, 9):
        y = np.cumsum(np.full(120, 4.0) + rng.normal(scale=0.1, size=120))
        x = 6.0 + np.cumsum(rng.normal(scale=0.05, size=120))
        lines += [f"{veh},{f},{x[f]:.4f},{y[f]:.4f}" for f in range(120)]
    (tmp_path / "ngsim.csv").write_text("\n".join(lines) + "\n")
    args = ("--ngsim", "ngsim.csv", "--epochs", "30", "--no-progress", "--test-fraction", "0.25")
    procs = [
        _start("train", *args, "--seed", str(seed), "--out", f"w{i}.npz", cwd=tmp_path)
        for i, seed in enumerate((7, 7, 8))
    ]
    for proc in procs:
        _finish(proc)
    a, b, c = (load_weights(tmp_path / f"w{i}.npz") for i in range(3))
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert _recorded(a) == _recorded(b)
    assert json.dumps(a.provenance, sort_keys=True) == json.dumps(b.provenance, sort_keys=True)
    assert not np.array_equal(a.W_i, c.W_i)  # another seed: another split, init and order
