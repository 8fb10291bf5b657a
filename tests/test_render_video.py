"""The video writer: decodable MP4/GIF with the right frame count, size and fps, written atomically."""

from __future__ import annotations

import imageio.v3 as iio
import numpy as np
import pytest

from roguesim.errors import RoguesimError
from roguesim.video import VideoWriter, video_format

W, H = 160, 64


def frames(n: int) -> list[np.ndarray]:
    """A moving bright square on grey: easy to recognise after lossy coding."""
    out = []
    for k in range(n):
        img = np.full((H, W, 3), 100, np.uint8)
        img[20:40, 4 + 4 * k : 24 + 4 * k] = (20, 235, 20)
        out.append(img)
    return out


def test_mp4_decodes_with_frame_count_size_and_fps(tmp_path):
    path = tmp_path / "clip.mp4"
    with VideoWriter(path, W, H, fps=20) as writer:
        for img in frames(30):
            writer.write(img.tobytes())
    meta = iio.immeta(path)
    decoded = iio.imread(path)
    assert meta["codec"] == "h264"
    assert meta["fps"] == 20.0
    assert decoded.shape == (30, H, W, 3)
    # Content survives: the green square is where it was drawn in the last frame.
    last = decoded[-1].astype(int)
    assert last[30, 4 + 4 * 29 + 10, 1] > 180 and last[30, 4, 1] < 130
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]  # no temporary file left


def test_gif_option(tmp_path):
    path = tmp_path / "clip.gif"
    with VideoWriter(path, W, H, fps=20) as writer:
        for img in frames(8):
            writer.write(img)
    decoded = iio.imread(path)
    assert decoded.shape[:3] == (8, H, W)
    assert iio.immeta(path)["duration"] == 50  # ms per frame: real time at 20 fps


def test_failed_render_leaves_no_file_and_keeps_an_old_one(tmp_path):
    path = tmp_path / "clip.mp4"
    path.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with VideoWriter(path, W, H) as writer:
            writer.write(frames(1)[0])
            raise RuntimeError("drawing failed")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


def test_creates_the_output_directory(tmp_path):
    path = tmp_path / "a" / "b" / "clip.mp4"
    with VideoWriter(path, W, H) as writer:
        writer.write(frames(1)[0])
    assert iio.imread(path).shape == (1, H, W, 3)


@pytest.mark.parametrize(
    "call",
    [
        lambda p: VideoWriter(p / "clip.avi", W, H),
        lambda p: VideoWriter(p / "clip.mp4", 161, 64),
        lambda p: VideoWriter(p / "clip.mp4", W, H, fps=0),
    ],
)
def test_bad_arguments_raise_roguesim_error(tmp_path, call):
    with pytest.raises(RoguesimError):
        call(tmp_path)


def test_wrong_frame_size_is_rejected(tmp_path):
    writer = VideoWriter(tmp_path / "clip.mp4", W, H)
    try:
        with pytest.raises(RoguesimError, match="expected"):
            writer.write(np.zeros((H, W + 2, 3), np.uint8))
        with pytest.raises(RoguesimError, match="bytes"):
            writer.write(bytes(10))
    finally:
        writer.abort()
    assert not list(tmp_path.iterdir())


def test_closing_without_frames_is_an_error(tmp_path):
    writer = VideoWriter(tmp_path / "clip.mp4", W, H)
    with pytest.raises(RoguesimError, match="no frames"):
        writer.close()
    assert not list(tmp_path.iterdir())


def test_video_format_from_extension():
    assert video_format("x/demo.MP4") == "mp4"
    assert video_format("demo.gif") == "gif"


def test_encoder_failure_is_reported_and_leaves_nothing(tmp_path):
    writer = VideoWriter(tmp_path / "clip.mp4", W, H, preset="no-such-preset")  # ffmpeg refuses it
    with pytest.raises(RoguesimError, match="ffmpeg.*preset"):
        for img in frames(40):  # the pipe breaks once ffmpeg has exited
            writer.write(img)
        writer.close()
    writer.abort()
    assert not list(tmp_path.iterdir())
