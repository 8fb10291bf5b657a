"""The output lock: one writer at a time, released by the operating system however the run ends."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

from roguesim.errors import RoguesimError
from roguesim.outputs import OutputLock

HOLD = (
    "import sys, time; from roguesim.outputs import OutputLock; "
    "OutputLock(sys.argv[1], directory=True).acquire(); print('held', flush=True); time.sleep(60)"
)


def _holder(target):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(target)], stdout=subprocess.PIPE)
    assert proc.stdout is not None and proc.stdout.readline() == b"held\n"
    return proc


def test_a_held_lock_refuses_a_second_run_naming_it_and_how_it_clears(tmp_path):
    holder = _holder(tmp_path)
    try:
        with pytest.raises(RoguesimError) as err:
            OutputLock(tmp_path, directory=True).acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert str(err.value) == (
        f"{tmp_path}: another roguesim run (pid {holder.pid}) is writing it; wait for it to finish or "
        f"choose another output (the lock {tmp_path / '.roguesim.lock'} is released when that run ends, "
        "even if it is killed)"
    )
    # Killed: the lock went with the process, though its file (and pid) stayed behind.
    assert (tmp_path / ".roguesim.lock").read_text() == f"{holder.pid}\n"
    with OutputLock(tmp_path, directory=True):
        assert (tmp_path / ".roguesim.lock").exists()
    assert not (tmp_path / ".roguesim.lock").exists()


def test_a_lock_file_naming_a_live_pid_but_not_locked_is_not_a_lock(tmp_path):
    """A pid can be reused (or be 1 in every container): only a held lock counts."""
    (tmp_path / ".out.csv.lock").write_text("1\n")
    with OutputLock(tmp_path / "out.csv") as lock:
        assert lock.path.read_text().strip().isdigit()
    assert not (tmp_path / ".out.csv.lock").exists()


def test_the_same_process_cannot_take_one_output_twice(tmp_path):
    with OutputLock(tmp_path / "v.mp4"):
        with pytest.raises(RoguesimError, match="already being written by this process"):
            OutputLock(tmp_path / "v.mp4").acquire()


def test_many_racing_takers_never_hold_the_lock_together(tmp_path):
    """Ten processes try at once, each recording whether anyone else held it while it did."""
    script = (
        "import os, sys, time\n"
        "from roguesim.errors import RoguesimError\n"
        "from roguesim.outputs import OutputLock\n"
        "d = sys.argv[1]\n"
        "while not os.path.exists(os.path.join(d, 'go')): time.sleep(0.001)\n"
        "lock = OutputLock(os.path.join(d, 'out'))\n"
        "try:\n"
        "    lock.acquire()\n"
        "except RoguesimError:\n"
        "    sys.exit(3)\n"
        "mark = os.path.join(d, 'inside')\n"
        "fd = os.open(mark, os.O_CREAT | os.O_EXCL)\n"  # fails if another holder is inside
        "time.sleep(0.05)\n"
        "os.close(fd); os.unlink(mark); lock.release()\n"
    )
    procs = [subprocess.Popen([sys.executable, "-c", script, str(tmp_path)]) for _ in range(10)]
    (tmp_path / "go").write_text("")
    codes = [p.wait(timeout=120) for p in procs]
    assert set(codes) <= {0, 3} and 0 in codes, codes  # 1 would be two holders inside at once
