"""The command line's dispatch and its handling of bad input."""

import subprocess
import sys


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "roguesim", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    assert "roguesim" in out.stdout


def test_no_command_exits_2():
    out = subprocess.run([sys.executable, "-m", "roguesim"], capture_output=True, text=True)
    assert out.returncode == 2
