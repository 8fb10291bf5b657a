"""A generation killed with SIGINT or SIGKILL leaves only complete episodes; --resume finishes it
byte for byte as an uninterrupted run."""

from __future__ import annotations

import hashlib
import json
import os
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
SETTINGS = GenerateSettings(episodes=EPISODES, duration=2.0, rogues=3, normals=3, seed=11)
ARGS = [
    "--episodes",
    str(EPISODES),
    "--duration",
    "2",
    "--rogues",
    "3",
    "--normals",
    "3",
    "--seed",
    "11",
    "--no-progress",
]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict[str, bytes]:
    out = tmp_path_factory.mktemp("reference")
    generate_dataset(out, SETTINGS, progress=False)
    return _files(out)


def _files(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _complete(directory: Path) -> list[Path]:
    return sorted(directory.glob("_episode_*.json"))


def _start(out: Path, workers: int) -> subprocess.Popen:
    # SIGINT as a terminal's Ctrl-C, even when pytest runs as a background job (SIGINT ignored).
    return start_cli(
        ["generate", "--out", str(out), "--workers", str(workers), *ARGS],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _wait_for_episodes(proc: subprocess.Popen, out: Path, n: int) -> None:
    deadline = time.monotonic() + 90
    while len(_complete(out)) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "generation made no progress"
        time.sleep(0.01)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _still_alive(pids: list[int], within: float = 10.0) -> list[int]:
    """The processes among `pids` still running after up to `within` seconds (exiting takes a moment)."""
    deadline = time.monotonic() + within
    while (alive := [pid for pid in pids if _alive(pid)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


def _check_only_complete_episodes(out: Path, allow_hidden: bool) -> int:
    listed = dataset.list_episodes(out)
    for info in listed:
        assert hashlib.sha256(info.data_file.read_bytes()).hexdigest() == info.metadata["data_sha256"]
        dataset.read_episode(info)
    visible = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    expected = {"_dataset.json"} | {i.metadata_file.name for i in listed} | {i.data_file.name for i in listed}
    if allow_hidden:
        # SIGKILL can land between the two renames of one episode: its data file is then not listed
        # (no metadata) and is rewritten by --resume.
        assert len(visible - expected) <= 1
    else:
        assert visible == expected
        assert not [p for p in out.iterdir() if p.name.startswith(".")]
    return len(listed)


@pytest.mark.slow
def test_sigint_then_resume(tmp_path, reference):
    out = tmp_path / "out"
    # As under `pytest &`: this process ignores SIGINT and children inherit that unless told otherwise.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc = _start(out, workers=1)
    finally:
        signal.signal(signal.SIGINT, previous)
    _wait_for_episodes(proc, out, 2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "roguesim generate: interrupted"
    done = _check_only_complete_episodes(out, allow_hidden=False)
    assert 2 <= done < EPISODES
    summary = generate_dataset(out, SETTINGS, resume=True, progress=False)
    assert summary.skipped == done and summary.written == EPISODES - done
    assert _files(out) == reference


@pytest.mark.slow
def test_sigint_with_workers_stops_them(tmp_path, reference):
    out = tmp_path / "out"
    proc = _start(out, workers=2)
    _wait_for_episodes(proc, out, 2)
    workers = _children(proc.pid)
    assert workers, "the pool has worker processes"
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert not _still_alive(workers)
    done = _check_only_complete_episodes(out, allow_hidden=False)
    assert done < EPISODES
    resumed = subprocess.run(
        [
            sys.executable,
            "-m",
            "roguesim",
            "generate",
            "--out",
            str(out),
            "--workers",
            "2",
            "--resume",
            *ARGS,
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert f"{EPISODES - done} written, {done} already complete" in resumed.stdout
    assert _files(out) == reference


@pytest.mark.slow
def test_sigkill_then_resume(tmp_path, reference):
    out = tmp_path / "out"
    proc = _start(out, workers=2)
    _wait_for_episodes(proc, out, 3)
    workers = _children(proc.pid)
    assert workers, "the pool has worker processes"
    proc.kill()
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    # The workers die with their parent (PR_SET_PDEATHSIG), so nothing runs on behind our back.
    assert not _still_alive(workers)
    done = _check_only_complete_episodes(out, allow_hidden=True)
    assert 3 <= done < EPISODES
    generate_dataset(out, SETTINGS, resume=True, progress=False)
    assert _files(out) == reference


@pytest.mark.slow
def test_manifest_is_the_first_file(tmp_path):
    out = tmp_path / "out"
    proc = _start(out, workers=1)
    _wait_for_episodes(proc, out, 1)
    proc.kill()
    proc.communicate(timeout=60)
    manifest = json.loads((out / "_dataset.json").read_text())
    assert manifest["settings"]["episodes"] == EPISODES
    assert os.path.getsize(out / "_dataset.json") > 0


@pytest.mark.parametrize("fail_at", ["data-rename", "metadata-rename", "after-metadata-rename"])
def test_an_interrupt_anywhere_in_an_episode_write_leaves_it_whole_or_absent(tmp_path, monkeypatch, fail_at):
    """Ctrl-C landing at each point of writing one episode (data rename, metadata rename, the
    directory sync after it): never metadata without its data file, never data without metadata."""
    import roguesim.predictor.atomic_files as atomic

    table = dataset.synthetic_table(frames=10)
    episode = dataset.encode_episode(0, table, {"seed": 1, "dt": 0.05}, "parquet")
    real_replace, real_sync = os.replace, atomic._fsync_directory
    calls = {"replace": 0}

    def replace(src, dst):
        calls["replace"] += 1
        if (fail_at, calls["replace"]) in (("data-rename", 1), ("metadata-rename", 2)):
            raise KeyboardInterrupt
        real_replace(src, dst)

    def sync(directory):
        if fail_at == "after-metadata-rename" and calls["replace"] == 2:
            raise KeyboardInterrupt
        real_sync(directory)

    monkeypatch.setattr(atomic.os, "replace", replace)
    monkeypatch.setattr(atomic, "_fsync_directory", sync)
    with pytest.raises(KeyboardInterrupt):
        dataset.write_encoded_episode(tmp_path, episode)
    names = sorted(p.name for p in tmp_path.iterdir())
    if fail_at == "after-metadata-rename":
        assert names == ["_episode_000000.json", "episode_000000.parquet"]  # complete: kept
        assert dataset.read_episode(dataset.list_episodes(tmp_path)[0]).equals(table)
    else:
        assert names == []  # nothing half there, no temporary left
