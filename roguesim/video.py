"""MP4 (H.264) and GIF writing through imageio-ffmpeg's ffmpeg, encoding while frames are drawn.

ffmpeg runs in its own process and a background thread feeds its pipe, so drawing the next frame
overlaps with encoding the previous ones (a pipe write blocks whenever ffmpeg falls behind; the
queue absorbs that). The file is written under a temporary name next to the target and renamed
into place only when ffmpeg has finished successfully, so a reader never sees half a video.
"""

from __future__ import annotations

import os
import queue
import subprocess
import tempfile
import threading
from pathlib import Path
from types import TracebackType
from typing import cast

import numpy as np

from roguesim.errors import RoguesimError
from roguesim.predictor.atomic_files import atomic_path, remove_stale_temporaries, temporary_path

FORMATS = {".mp4": "mp4", ".gif": "gif"}
_STOP = object()


def video_format(path: str | os.PathLike[str], where: str = "video") -> str:
    """'mp4' or 'gif' from a file name; any other extension is bad input."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise RoguesimError(f"{where} = {path}: unsupported video extension {suffix!r}; use .mp4 or .gif")
    return FORMATS[suffix]


# Raw input layouts accepted, with their bytes per pixel ('bgr0' is a 32-bit pygame surface's memory).
PIXEL_FORMATS = {
    "rgb24": 3,
    "bgr24": 3,
    "bgr0": 4,
    "rgb0": 4,
    "0rgb": 4,
    "0bgr": 4,
    "bgra": 4,
    "rgba": 4,
    "argb": 4,
    "abgr": 4,
}


def ffmpeg_command(
    width: int,
    height: int,
    fps: float,
    fmt: str,
    out: str,
    crf: int,
    preset: str,
    pixel_format: str = "rgb24",
) -> list[str]:
    """The ffmpeg command line that reads raw frames on stdin and writes `out`."""
    import imageio_ffmpeg

    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(),
        "-nostdin",
        "-y",
        "-v",
        "error",
        "-f",
        "rawvideo",
        "-vcodec",
        "rawvideo",
        "-pix_fmt",
        pixel_format,
        "-s",
        f"{width}x{height}",
        "-r",
        f"{fps:g}",
        "-i",
        "-",
        "-an",
    ]
    if fmt == "mp4":
        # yuv420p plays everywhere; +faststart puts the index first so browsers stream it.
        cmd += [
            "-vcodec",
            "libx264",
            "-preset",
            preset,
            "-crf",
            str(crf),
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
        ]
    else:
        # One palette per frame keeps memory flat (a whole-clip palette buffers every frame).
        cmd += [
            "-filter_complex",
            "split[a][b];[a]palettegen=stats_mode=single:reserve_transparent=0[p];[b][p]paletteuse=new=1:dither=none",
            "-loop",
            "0",
            "-f",
            "gif",
        ]
    return cmd + [out]


class VideoWriter:
    """Writes frames to an MP4 or GIF file: bytes in `pixel_format`, or (H, W, 3) uint8 RGB arrays."""

    # x264's speed/size trade-off, measured side by side at 1280x320 (benchmarks/render_bench.py):
    # drawing plus encoding costs ~4.8 ms of CPU per frame (Python and ffmpeg) with "ultrafast",
    # ~6.6 ms with "superfast" (0.6x the bytes), ~9.5 ms with "veryfast" (0.2x the bytes). On a
    # shared 2-core machine the fastest keeps well above real time x 5; files stay small anyway
    # (~160 kB per second of video).
    DEFAULT_PRESET = "ultrafast"

    def __init__(
        self,
        path: str | os.PathLike[str],
        width: int,
        height: int,
        fps: float = 20.0,
        crf: int = 23,
        preset: str = DEFAULT_PRESET,
        queue_frames: int = 32,
        pixel_format: str = "rgb24",
    ) -> None:
        self.path = Path(path)
        self.fmt = video_format(self.path)
        if self.fmt == "mp4" and (width % 2 or height % 2):
            raise RoguesimError(
                f"VideoWriter.width/height = {width}x{height}: MP4 (yuv420p) needs even width and height"
            )
        if not fps > 0:
            raise RoguesimError(f"VideoWriter.fps = {fps}: must be positive")
        if pixel_format not in PIXEL_FORMATS:
            raise RoguesimError(
                f"VideoWriter.pixel_format = {pixel_format!r}: expected one of {', '.join(PIXEL_FORMATS)}"
            )
        self.width, self.height, self.fps, self.pixel_format = width, height, fps, pixel_format
        self.frame_bytes = width * height * PIXEL_FORMATS[pixel_format]
        self.frames_written = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RoguesimError(
                f"{self.path.parent}: cannot create output directory ({exc.strerror})"
            ) from exc
        # Hidden partial files of a killed earlier render are removed; ffmpeg creates the temporary
        # file itself, so it gets the usual permissions (umask).
        remove_stale_temporaries(self.path.parent)
        self._tmp = temporary_path(self.path)
        self._log = tempfile.TemporaryFile()
        cmd = ffmpeg_command(width, height, fps, self.fmt, str(self._tmp), crf, preset, pixel_format)
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log)
        self._queue: queue.Queue[object] = queue.Queue(maxsize=queue_frames)
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._feed, name="roguesim-video", daemon=True)
        self._thread.start()

    def _feed(self) -> None:
        """Background thread: move queued frames into ffmpeg's pipe (the write releases the GIL)."""
        assert self._proc.stdin is not None
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            if self._error is not None:
                continue  # keep draining so the producer never blocks on a dead encoder
            try:
                self._proc.stdin.write(cast(bytes, item))  # only frames and _STOP are queued
            except (BrokenPipeError, OSError) as exc:
                self._error = exc
        try:
            self._proc.stdin.close()
        except OSError:
            pass

    def write(self, frame: bytes | np.ndarray) -> None:
        """Queue one frame; raises if the encoder has failed."""
        if self._closed:
            raise RoguesimError(f"{self.path}: writer already closed")
        if self._error is not None:
            raise RoguesimError(f"{self.path}: ffmpeg failed: {self._ffmpeg_message()}")
        if isinstance(frame, np.ndarray):
            if self.pixel_format != "rgb24":
                raise RoguesimError(f"array frames are RGB; this writer takes {self.pixel_format} bytes")
            if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
                raise RoguesimError(
                    f"frame shape {frame.shape} {frame.dtype}: "
                    f"expected ({self.height}, {self.width}, 3) uint8"
                )
            frame = np.ascontiguousarray(frame).tobytes()
        elif len(frame) != self.frame_bytes:
            raise RoguesimError(
                f"frame of {len(frame)} bytes: expected {self.frame_bytes} "
                f"({self.width}x{self.height} {self.pixel_format})"
            )
        self._queue.put(frame)
        self.frames_written += 1

    def _ffmpeg_message(self) -> str:
        """ffmpeg's first complaint: the cause (the lines after it are consequences)."""
        self._log.seek(0)
        text = self._log.read().decode(errors="replace").strip().splitlines()
        return text[0] if text else "no message"

    def close(self) -> Path:
        """Finish encoding and move the file into place; returns its path."""
        if self._closed:
            return self.path
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join()
        rc = self._proc.wait()
        try:
            if self.frames_written == 0:
                raise RoguesimError(f"{self.path}: no frames written")
            if rc != 0 or self._error is not None:
                raise RoguesimError(f"{self.path}: ffmpeg exited with status {rc}: {self._ffmpeg_message()}")
            os.replace(self._tmp, self.path)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        finally:
            self._log.close()
        return self.path

    def abort(self) -> None:
        """Stop ffmpeg and delete the partial file; the target path is left untouched."""
        if self._closed:
            return
        self._closed = True
        self._proc.kill()
        self._queue.put(_STOP)
        self._thread.join()
        self._proc.wait()
        self._tmp.unlink(missing_ok=True)
        self._log.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def save_png(rgb: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write an (H, W, 3) RGB frame as a PNG, atomically (temporary file, then rename)."""
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out.parent)
    with atomic_path(out) as tmp:
        Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(tmp, format="PNG")
    return out
