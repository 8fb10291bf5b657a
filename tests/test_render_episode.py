"""Whole clips of rogue traffic: `roguesim render` and `roguesim demo`, decoded and checked.

Clips are short and small (4-5 s at 640x160) except the demo, which runs as a user would.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from roguesim.cli import main
from roguesim.clip import clip_env, render_video
from roguesim.drawing import FrameRenderer, RenderSettings, frame_is_blank, world_to_pixels
from roguesim.frames import KIND_ROGUE, Camera, env_frames, frame_from_env

SIZE = (640, 160)
ZOOM = 5.5  # small test clips keep highway-env's zoom; the default view has its own tests
SEED = 1  # a seed with rogue vehicles near the ego in the first 4.5 s (seed 3 has none since the
# calibrated start-up placement)
SECONDS = 4.5  # look-aheads need 3 s of history, so the last 1.5 s of the clip has them
WEIGHTS = "ngsim"  # a packaged name (--weights); the demo test runs on the packaged default


def headless_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["SDL_VIDEODRIVER"] = "dummy"  # the driver under which stock highway-env frames are black
    return env


def greenish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return (g[..., 1] - g[..., 0] > 60) & (g[..., 1] - g[..., 2] > 40)


def reddish(img: np.ndarray) -> np.ndarray:
    g = img.astype(int)
    return (g[..., 0] - g[..., 1] > 60) & (g[..., 0] - g[..., 2] > 40)


def overlay_spots(seed: int, frames: int) -> list[tuple[int, int, int]]:
    """(frame, x, y) pixels of rogue vehicles with a look-ahead, away from the (green) ego car.

    Found by simulating the same seed in this process: the scenario is deterministic.
    """
    env = clip_env(seed, frames / 20, WEIGHTS)
    recorded = list(env_frames(env, frames))
    settings = RenderSettings(width=SIZE[0], height=SIZE[1], scaling=ZOOM)
    renderer = FrameRenderer(env.unwrapped.road, settings)
    env.close()
    camera = Camera(0)
    spots = []
    for k in range(frames // 2, frames):
        frame = recorded[k]
        origin = renderer.camera_origin(camera.centre(frame))
        ego = world_to_pixels(frame.position_of(0), origin, settings.scaling)
        for vid in frame.pred_ids.tolist():
            x, y = world_to_pixels(frame.position_of(vid), origin, settings.scaling)
            if (
                10 < x < SIZE[0] - 120
                and 10 < y < SIZE[1] - 10
                and not (-40 < ego[0] - x < 140 and abs(ego[1] - y) < 12)
            ):
                spots.append((k, int(x), int(y)))
    return spots


@pytest.mark.slow
def test_render_cli_headless_under_dummy_driver(tmp_path):
    out = tmp_path / "clip.mp4"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "roguesim",
            "render",
            "--out",
            str(out),
            "--seconds",
            str(SECONDS),
            "--seed",
            str(SEED),
            "--size",
            f"{SIZE[0]}x{SIZE[1]}",
            "--zoom",
            str(ZOOM),
            "--weights",
            WEIGHTS,
            "--no-progress",
        ],
        env=headless_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "90 frames, 640x160, 20 fps" in proc.stdout
    assert "MNN" in proc.stdout and "constant velocity" in proc.stdout  # the live RMSE table
    meta = iio.immeta(out)
    video = iio.imread(out)
    assert meta["fps"] == 20.0 and meta["codec"] == "h264"
    assert video.shape == (90, SIZE[1], SIZE[0], 3)
    assert not any(frame_is_blank(f) for f in video)
    assert video.mean() > 60  # grey road, not black

    spots = overlay_spots(SEED, 90)
    assert len(spots) >= 5
    hits_green = hits_red = 0
    for k, x, y in spots:
        ahead = video[k, y - 10 : y + 10, x + 14 : x + 110]  # past the car's nose, 0.7..5 s of look-ahead
        hits_green += greenish(ahead).sum() > 10
        hits_red += reddish(ahead).sum() > 3
    # Nearly every rogue car with a look-ahead shows green and red ahead of it in the decoded video.
    assert hits_green >= 0.8 * len(spots)
    assert hits_red >= 0.6 * len(spots)


def test_camera_follows_a_rogue_vehicle(tmp_path):
    env = clip_env(SEED, 1.0, WEIGHTS)
    start = frame_from_env(env)
    color = np.array(env.unwrapped.config["rogue"]["color"])
    env.close()
    rogue_id = int(start.ids[start.kinds == KIND_ROGUE][0])
    out = tmp_path / "follow.mp4"
    result = render_video(
        out, seconds=1.0, seed=SEED, follow=f"rogue:{rogue_id}", size=SIZE, scaling=ZOOM, weights=WEIGHTS
    )
    assert result.frames == 20
    video = iio.imread(out)
    # The followed car sits 20 m (110 px at 5.5 px/m) from the left edge in every frame, in the rogue colour.
    x = int(20 * ZOOM)
    for img in video[::5]:
        column = img[:, x - 3 : x + 4].astype(int)
        assert (np.abs(column - color).sum(-1) < 60).sum() > 5


def test_follow_rogue_picks_the_rogue_nearest_ahead_of_the_ego():
    from roguesim.clip import parse_follow
    from roguesim.frames import NEAREST_ROGUE, check_follow

    env = clip_env(SEED, 1.0, WEIGHTS)
    start = frame_from_env(env)
    env.close()
    assert parse_follow("rogue") == NEAREST_ROGUE
    chosen = check_follow(start, NEAREST_ROGUE)
    rogues = start.kinds == KIND_ROGUE
    dx = start.positions[rogues, 0] - start.position_of(0)[0]
    assert chosen in start.ids[rogues]
    assert start.position_of(chosen)[0] - start.position_of(0)[0] == dx[dx >= 0].min()
    assert check_follow(start, chosen) == chosen and check_follow(start, 0) == 0


@pytest.mark.slow
def test_default_view_keeps_the_followed_rogue_and_its_whole_look_ahead_in_the_frame(tmp_path):
    env = clip_env(SEED, 5.0, WEIGHTS)
    recorded = list(env_frames(env, 90))
    road = env.unwrapped.road
    env.close()
    rogue_id = int(recorded[70].pred_ids[0])  # a rogue car with a look-ahead at 3.5 s
    out = tmp_path / "follow.mp4"
    result = render_video(out, seconds=1.0, start=3.5, seed=SEED, follow=f"rogue:{rogue_id}", weights=WEIGHTS)
    assert (result.width, result.height) == (1920, 200)
    assert result.view is not None and result.view.frames == 20 and result.view.cut_frames == 0
    assert result.view.warning() is None
    # Every drawn look-ahead point of the followed rogue is inside the frame, in every frame.
    renderer = FrameRenderer(road)
    camera = Camera(rogue_id)
    video = iio.imread(out)
    for k, img in zip(range(70, 90), video):
        frame = recorded[k]
        origin = renderer.camera_origin(camera.centre(frame))
        row = int(np.flatnonzero(frame.pred_ids == rogue_id)[0])
        pix = world_to_pixels(frame.pred_positions[row], origin, renderer.settings.scaling)
        assert ((pix >= 0) & (pix < [1920, 200])).all()
        # The decoded frame shows it: green around its 3 s point (the dashes are up to 34 px long).
        x, y = pix[59]
        assert greenish(img[y - 4 : y + 5, x - 40 : x + 40]).sum() > 5
    # The road spans most of the frame height.
    white = (video[10] > 225).all(-1).mean(axis=1) > 0.9
    rows = np.flatnonzero(white)
    assert (rows.max() - rows.min() + 1) / 200 >= 0.6


def test_a_look_ahead_that_does_not_fit_is_warned_about(tmp_path, capsys):
    env = clip_env(SEED, 5.0, WEIGHTS)
    rogue_id = int(list(env_frames(env, 70))[-1].pred_ids[0])
    env.close()
    rc = main(
        [
            "render",
            "--out",
            str(tmp_path / "small.mp4"),
            *("--seconds", "0.5", "--start", "3.5", "--seed", str(SEED), "--follow", f"rogue:{rogue_id}"),
            *("--size", "320x80", "--zoom", "5.5", "--weights", WEIGHTS, "--no-progress"),
        ]
    )
    assert rc == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"warning: rogue:{rogue_id}'s look-ahead reached up to")
    assert "in 10 of 10 frames" in err[0] and "--zoom 5.5, --size 320x80" in err[0]


@pytest.mark.slow
def test_clip_can_start_once_the_predictor_is_warm(tmp_path):
    kw = dict(seconds=0.5, seed=SEED, size=SIZE, scaling=ZOOM, weights=WEIGHTS)
    cold = render_video(tmp_path / "cold.mp4", **kw)
    warm = render_video(tmp_path / "warm.mp4", start=3.5, **kw)
    assert cold.frames == warm.frames == 10
    first_cold = iio.imread(tmp_path / "cold.mp4", index=0)
    first_warm = iio.imread(tmp_path / "warm.mp4", index=0)
    # At t=0 only the ego car is green; 3.5 s in, the look-aheads are there from the first frame.
    assert greenish(first_warm).sum() > greenish(first_cold).sum() + 100


@pytest.mark.slow
def test_live_mode_draws_the_actual_past(tmp_path):
    out = tmp_path / "live.mp4"
    result = render_video(
        out, seconds=SECONDS, seed=SEED, size=SIZE, scaling=ZOOM, live=True, weights=WEIGHTS
    )
    assert result.mode == "live" and result.frames == 90
    video = iio.imread(out)
    assert video.shape[0] == 90
    spots = overlay_spots(SEED, 90)
    behind = sum(reddish(video[k, y - 10 : y + 10, max(x - 110, 0) : x - 14]).sum() > 3 for k, x, y in spots)
    ahead = sum(greenish(video[k, y - 10 : y + 10, x + 14 : x + 110]).sum() > 10 for k, x, y in spots)
    assert behind >= 0.6 * len(spots)  # red trails behind the cars (their past) ...
    assert ahead >= 0.8 * len(spots)  # ... and the green look-ahead is still ahead


def test_gif_option_from_the_command_line(tmp_path, capsys):
    rc = main(
        [
            "render",
            "--out",
            str(tmp_path / "clip.mp4"),
            "--seconds",
            "0.5",
            "--seed",
            "1",
            "--size",
            "320x80",
            "--gif",
            "--weights",
            WEIGHTS,
            "--no-progress",
        ]
    )
    assert rc == 0
    gif = tmp_path / "clip.gif"
    assert gif.exists() and not (tmp_path / "clip.mp4").exists()
    assert iio.imread(gif).shape[:3] == (10, 80, 320)
    assert iio.immeta(gif)["duration"] == 50
    assert str(gif) in capsys.readouterr().out


def test_still_is_the_middle_frame_lossless(tmp_path):
    out, still = tmp_path / "clip.mp4", tmp_path / "stills" / "mid.png"
    rc = main(
        [
            "render",
            "--out",
            str(out),
            "--seconds",
            "0.5",
            "--size",
            "320x80",
            "--still",
            str(still),
            "--weights",
            WEIGHTS,
            "--no-progress",
        ]
    )
    assert rc == 0
    png = iio.imread(still)
    assert png.shape == (80, 320, 3) and not frame_is_blank(png)
    decoded = iio.imread(out, index=5)  # frame 5 of 10
    assert np.abs(png.astype(int) - decoded).mean() < 8  # the same picture, up to H.264 loss
    assert (
        np.abs(png.astype(int) - iio.imread(out, index=0)).mean() > np.abs(png.astype(int) - decoded).mean()
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["--follow", "rogue:99999"], "rogue:99999"),
        (["--follow", "truck"], "'truck'"),
        (["--size", "641x160"], "641x160"),
        (["--size", "wide"], "'wide'"),
        (["--seconds", "0"], "--seconds"),
        (["--start", "-1"], "--start"),
        (["--still", "frame.jpg"], "frame.jpg"),
        (["--weights", "no-such-weights"], "no-such-weights"),
    ],
)
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, args, message):
    out = tmp_path / "clip.mp4"
    rc = main(["render", "--out", str(out), "--no-progress", "--weights", WEIGHTS, *args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())  # no video, no temporary file


def test_bad_extension_is_rejected(tmp_path, capsys):
    assert main(["render", "--out", str(tmp_path / "clip.avi"), "--no-progress"]) == 2
    assert ".avi" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_with_no_arguments_writes_videos_demo_mp4(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "roguesim", "demo", "--no-progress"],
        cwd=tmp_path,
        env=headless_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = Path(tmp_path, "videos", "demo.mp4")
    assert proc.stdout.startswith(f"wrote {out.resolve()}: 20 s of rogue traffic")  # says where it wrote
    meta = iio.immeta(out)
    assert meta["fps"] == 20.0 and meta["size"] == (1920, 200)
    assert meta["duration"] == pytest.approx(20.0)
    assert "live RMSE" in proc.stdout and "1 s" in proc.stdout and "5 s" in proc.stdout
    last = iio.imread(out, index=399)
    assert greenish(last).sum() > 100 and reddish(last).sum() > 30


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    from roguesim.generate import GenerateSettings, generate_dataset

    out = tmp_path_factory.mktemp("recorded") / "data"
    generate_dataset(
        out, GenerateSettings(episodes=2, duration=5.0, rogues=8, normals=30, seed=4), progress=False
    )
    return out


def test_recorded_look_aheads_equal_the_live_ones(recorded):
    """simulate, record, predict, draw: the online predictor fed the recorded rogue positions
    predicts exactly what it predicts inside the live env for the same traffic."""
    from roguesim import dataset
    from roguesim.envs.online import OnlinePredictor
    from roguesim.envs.prediction_settings import load_prediction_weights
    from roguesim.episode import make_env, run_steps
    from roguesim.frames import recorded_frames
    from roguesim.generate import GenerateSettings

    info = dataset.list_episodes(recorded)[1]
    settings = GenerateSettings(**info.metadata["generator"]["settings"])
    predictor = OnlinePredictor(load_prediction_weights(WEIGHTS), info.dt, horizon=5.0)
    frames = list(recorded_frames(dataset.read_episode(info), info.dt, predictor))
    config = {**settings.env_overrides(), "prediction": {"enabled": True, "weights": WEIGHTS, "horizon": 5.0}}
    env = make_env(config, seed=info.seed)
    live = [env.unwrapped.online_predictor.current]
    live += [env.unwrapped.online_predictor.current for _ in run_steps(env, settings.steps)]
    env.close()
    assert len(frames) == len(live) == 101
    with_lookahead = 0
    for frame, current in zip(frames, live):
        ready = np.asarray(current.ready, bool)
        np.testing.assert_array_equal(frame.pred_ids, current.ids[ready])
        np.testing.assert_array_equal(frame.pred_positions, current.positions[ready])
        with_lookahead += int(ready.any())
    assert with_lookahead >= 40  # from 3 s in, every rogue car has a look-ahead


@pytest.mark.slow
def test_render_a_recorded_episode_from_the_command_line(recorded, tmp_path):
    from roguesim import dataset
    from roguesim.envs.online import OnlinePredictor
    from roguesim.envs.prediction_settings import load_prediction_weights
    from roguesim.frames import recorded_frames

    info = dataset.list_episodes(recorded)[1]
    predictor = OnlinePredictor(load_prediction_weights(WEIGHTS), info.dt, horizon=5.0)
    frames = list(recorded_frames(dataset.read_episode(info), info.dt, predictor))
    rogue_id = int(frames[90].pred_ids[0])  # the rogues are spread over a km: follow one
    out = tmp_path / "recorded.mp4"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "roguesim",
            "render",
            "--data",
            str(recorded),
            "--episode",
            "1",
            "--out",
            str(out),
            "--size",
            f"{SIZE[0]}x{SIZE[1]}",
            "--zoom",
            str(ZOOM),
            "--follow",
            f"rogue:{rogue_id}",
            "--zoom",
            str(ZOOM),
            "--weights",
            WEIGHTS,
            "--no-progress",
        ],
        env=headless_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "101 frames, 640x160, 20 fps" in proc.stdout  # the whole 5 s episode, reset state included
    assert "MNN" in proc.stdout
    video = iio.imread(out)
    assert video.shape == (101, SIZE[1], SIZE[0], 3) and not any(frame_is_blank(f) for f in video)
    assert greenish(video[90]).sum() > greenish(video[10]).sum() + 100  # look-aheads once warm
    assert reddish(video[70]).sum() > 30  # the recorded future, known for every frame


def test_render_refuses_a_missing_recorded_episode_and_a_seed(recorded, tmp_path, capsys):
    rc = main(["render", "--data", str(recorded), "--episode", "7", "--out", str(tmp_path / "x.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and "--episode = 7: not in" in err and "episodes: 0, 1" in err
    rc = main(["render", "--data", str(recorded), "--seed", "3", "--out", str(tmp_path / "x.mp4")])
    assert rc == 2 and "--seed: not with --data" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_killed_render_s_partial_file_is_removed_by_the_next_run(tmp_path):
    stale = tmp_path / ".clip.mp4.partial-999999999-0badcafe.mp4"  # its writer (pid) is gone
    stale.write_bytes(b"half a video")
    result = render_video(tmp_path / "clip.mp4", seconds=0.5, size=(320, 80), weights=WEIGHTS)
    assert result.frames == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["clip.mp4"]
