"""The command line's dispatch, its output lock, and closed or broken output streams."""

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import start_cli


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "roguesim", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "roguesim" in out.stdout


@pytest.mark.parametrize("command", ["evaluate", "render"])
def test_help_names_every_packaged_weights_file(command):
    from roguesim.predictor.weights_io import packaged_weights

    cmd = [sys.executable, "-m", "roguesim", command, "--help"]
    out = subprocess.run(cmd, capture_output=True, text=True)
    text = " ".join(out.stdout.split())  # argparse wraps lines
    names = packaged_weights()
    assert len(names) >= 4
    for name in names:
        assert f" {name}," in text or f"({name}," in text or f" {name};" in text or f" {name})" in text, name


def test_no_command_exits_2():
    out = subprocess.run([sys.executable, "-m", "roguesim"], capture_output=True, text=True)
    assert out.returncode == 2


TINY_GENERATE = ["--episodes", "1", "--duration", "1", "--rogues", "2", "--normals", "4", "--no-progress"]


def _run(args: list[str], **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, SDL_AUDIODRIVER="dummy", SDL_VIDEODRIVER="dummy")
    return subprocess.run(
        [sys.executable, "-m", "roguesim", *args], env=env, timeout=180, text=True, **kwargs
    )


@pytest.mark.slow
def test_a_second_run_on_the_same_output_directory_is_refused(tmp_path):
    out = tmp_path / "data"
    first = start_cli(
        ["generate", "--out", str(out), "--episodes", "100", "--duration", "5", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lock = out / ".roguesim.lock"
    deadline = time.monotonic() + 60
    while not lock.exists():
        assert first.poll() is None, first.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    second = _run(["generate", "--out", str(out), "--resume", *TINY_GENERATE], capture_output=True)
    assert second.returncode == 2
    assert f"another roguesim run (pid {first.pid}) is writing it" in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1 and "Traceback" not in second.stderr
    first.send_signal(signal.SIGINT)  # the first run need not finish: Ctrl-C releases the lock too
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130, err
    assert not lock.exists()


@pytest.mark.slow
def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    (out / ".roguesim.lock").write_text("999999999\n")  # no such process
    proc = _run(["generate", "--out", str(out), *TINY_GENERATE], capture_output=True)
    assert proc.returncode == 0, proc.stderr
    assert not (out / ".roguesim.lock").exists()


# A process that takes the output lock of argv[1] the way a command does, and keeps it.
HOLD_LOCK = (
    "import sys, time; from roguesim.outputs import OutputLock; OutputLock(sys.argv[1]).acquire(); "
    "print('held', flush=True); time.sleep(60)"
)


@pytest.mark.slow
def test_a_render_to_a_video_another_run_is_writing_is_refused(tmp_path):
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(tmp_path / "clip.mp4")], stdout=subprocess.PIPE
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline() == b"held\n"
        proc = _run(
            ["render", "--out", str(tmp_path / "clip.mp4"), "--seconds", "0.5", "--size", "320x80"],
            capture_output=True,
        )
    finally:
        holder.kill()
        holder.wait()
    assert proc.returncode == 2
    assert f"another roguesim run (pid {holder.pid}) is writing it" in proc.stderr
    assert not (tmp_path / "clip.mp4").exists()


COMMANDS = {
    "generate": lambda d: ["generate", "--out", str(d / "data"), *TINY_GENERATE],
    "render": lambda d: ["render", "--out", str(d / "c.mp4"), "--seconds", "0.3", "--size", "160x48"],
    "render-bad": lambda d: ["render", "--out", str(d / "c.avi")],
    "demo-bad": lambda d: ["demo", "--out", str(d)],
    "generate-bad": lambda d: ["generate", "--out", str(d / "x"), "--episodes", "0"],
    "usage": lambda d: ["generate", "--episodes"],
    "help": lambda d: ["render", "--help"],
}


def _closed(fd: int):  # type: ignore[no-untyped-def]
    def close() -> None:
        os.close(fd)

    return close


@pytest.mark.slow
@pytest.mark.parametrize(
    "how", ["stdout-reader-gone", "stderr-reader-gone", "stdout-closed", "stderr-closed"]
)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_closed_or_broken_output_streams_never_end_in_a_traceback(tmp_path, command, how):
    args = [sys.executable, "-m", "roguesim", *COMMANDS[command](tmp_path)]
    env = dict(os.environ, SDL_AUDIODRIVER="dummy", SDL_VIDEODRIVER="dummy")
    stream = 1 if how.startswith("stdout") else 2
    if how.endswith("reader-gone"):
        pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
        proc = subprocess.Popen(args, env=env, **pipes)
        (proc.stdout if stream == 1 else proc.stderr).close()  # the reader goes away at once
        other = (proc.stderr if stream == 1 else proc.stdout).read().decode()
    else:
        proc = subprocess.Popen(
            args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=_closed(stream)
        )
        out, err = proc.communicate(timeout=180)
        other = (err if stream == 1 else out).decode()
    status = proc.wait(timeout=180)
    assert status in (0, 2, 141), (status, other)  # never 1 (an uncaught exception) or 120
    assert "Traceback" not in other and "Exception ignored" not in other
    if stream == 2 and command.endswith("bad"):
        assert status == 2


def _stderr_on_a_terminal(args: list[str]) -> tuple[int, str]:
    """Run the CLI with stderr on a pseudo-terminal (as in an interactive shell); (status, what it showed)."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a 100-column window
    env = dict(os.environ, SDL_AUDIODRIVER="dummy", SDL_VIDEODRIVER="dummy", COLUMNS="100")
    proc = subprocess.Popen(
        [sys.executable, "-m", "roguesim", *args], env=env, stdout=subprocess.DEVNULL, stderr=slave
    )
    os.close(slave)
    shown = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    return proc.wait(timeout=180), shown.decode(errors="replace")


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, bar",
    [
        (["generate", "--episodes", "2", "--duration", "2", "--rogues", "2", "--normals", "4"], "episodes"),
        (["render", "--seconds", "1", "--size", "160x48"], "rendering"),
    ],
)
def test_progress_bars_on_a_terminal_and_only_there(tmp_path, args, bar):
    out = ["--out", str(tmp_path / ("data" if args[0] == "generate" else "c.mp4"))]
    status, shown = _stderr_on_a_terminal([*args, *out])
    assert status == 0 and f"{bar}:" in shown and "%|" in shown
    if args[0] == "render":  # counts the clip's 20 frames, not the simulation ahead of them
        assert "/20 " in shown and "/160" not in shown
    status, quiet = _stderr_on_a_terminal(
        [*args, "--no-progress", "--out", str(tmp_path / "q" / out[1].split("/")[-1])]
    )
    assert status == 0 and bar not in quiet and "%" not in quiet
    piped = _run([*args, "--out", str(tmp_path / "p" / out[1].split("/")[-1])], capture_output=True)
    assert piped.returncode == 0 and piped.stderr == ""  # not a terminal: no bar
