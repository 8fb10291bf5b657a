"""Interruptions tests/test_generate_interrupt.py leaves out: SIGTERM (what `kill` and batch schedulers
send; Python has no handler for it, so nothing is cleaned up) of a single-process run, that
resume itself killed in turn, and a last --resume; the result equals an uninterrupted run byte for
byte. (That file covers SIGINT with one and two workers and SIGKILL with two.)"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import start_cli

from roguesim import dataset
from roguesim.generate import GenerateSettings, generate_dataset

EPISODES = 8
SETTINGS = GenerateSettings(episodes=EPISODES, duration=1.5, rogues=3, normals=3, seed=23)
ARGS = [
    "--episodes",
    str(EPISODES),
    "--duration",
    "1.5",
    "--rogues",
    "3",
    "--normals",
    "3",
    "--seed",
    "23",
    "--no-progress",
]


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir()) if not p.name.startswith(".")}


def _complete(directory: Path) -> int:
    return len(list(directory.glob("_episode_*.json")))


def _run_until(out: Path, episodes: int, sig: int, resume: bool) -> int:
    """Start `roguesim generate` (one process), send `sig` once `episodes` are complete; its status."""
    proc = start_cli(
        ["generate", "--out", str(out), *ARGS, *(["--resume"] if resume else [])],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 90
    while _complete(out) < episodes:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "generation made no progress"
        time.sleep(0.01)
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    return proc.returncode


@pytest.mark.slow
def test_sigterm_then_killed_resume_then_resume_equals_uninterrupted(tmp_path):
    reference = tmp_path / "reference"
    generate_dataset(reference, SETTINGS, progress=False)
    out = tmp_path / "out"

    assert _run_until(out, 2, signal.SIGTERM, resume=False) == -signal.SIGTERM
    done = [i.index for i in dataset.list_episodes(out)]
    assert 2 <= len(done) <= EPISODES - 3  # room left for the next interruption
    for info in dataset.list_episodes(out):  # whatever is listed is whole
        dataset.read_episode(info)

    assert _run_until(out, len(done) + 1, signal.SIGKILL, resume=True) == -signal.SIGKILL
    assert len(dataset.list_episodes(out)) > len(done)

    final = subprocess.run(
        [sys.executable, "-m", "roguesim", "generate", "--out", str(out), *ARGS, "--resume"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert final.returncode == 0, final.stderr
    assert _files(out) == _files(reference)
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")], "no temporary file remains"
