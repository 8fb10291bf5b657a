"""Bad input through the command line: exit status 2, exactly one line on stderr naming the
file/column/key/value, no traceback, no output left behind.

Each test runs its own case through `roguesim.cli.main` in this process (the cases are about what
the command says and leaves behind); a few run as `python -m roguesim` subprocesses, for what only a
real process shows (the interpreter's own output at exit, a closed pipe).
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import ngsim_rows, write_lines
from reliability_cases import CASES, EVAL_CASES, OK_CASES, Case
from reliability_inputs import make_inputs

from roguesim.cli import main

BY_NAME = {c.name: c for c in CASES + OK_CASES + EVAL_CASES}


@dataclass(frozen=True)
class Ran:
    """What one command line did: exit status, stdout and stderr text, and its working directory."""

    returncode: int
    stdout: str
    stderr: str
    out: Path


def _argv(case: Case, d: Path, out: Path) -> list[str]:
    return [a.format(d=d, out=out) for a in case.argv]


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["SDL_VIDEODRIVER"] = "dummy"
    return env


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("inputs")
    make_inputs(d)
    return d


@pytest.fixture
def run_case(inputs, tmp_path, capsys, monkeypatch):
    """`run_case(name)`: the case's command line through `main` in this process, from an empty
    working directory that is also its {out}."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")

    def run(name: str) -> Ran:
        case = BY_NAME[name]
        out = tmp_path / "out" / case.name
        out.mkdir(parents=True)
        monkeypatch.chdir(out)
        capsys.readouterr()
        try:
            code = main(_argv(case, inputs, out))
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return Ran(code, captured.out, captured.err, out)

    return run


def _subprocess(case: Case, d: Path, out_root: Path) -> Ran:
    out = out_root / case.name
    out.mkdir(parents=True)
    proc = subprocess.run(
        [sys.executable, "-m", "roguesim", *_argv(case, d, out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=out,
        env=_env(),
    )
    return Ran(proc.returncode, proc.stdout, proc.stderr, out)


def _check_refused(ran: Ran, case: Case) -> None:
    lines = ran.stderr.splitlines()
    assert ran.returncode == 2, ran.stderr
    assert len(lines) == 1, ran.stderr
    command = case.argv[0] if case.name != "unknown-command" else ""
    assert lines[0].startswith(f"roguesim {command}".rstrip() + ": error: "), lines[0]
    for text in case.expect:
        assert text in lines[0], (text, lines[0])
    for text in case.refuse:
        assert text not in ran.stderr
    assert ran.stdout == ""
    for name in case.creates:
        assert not (ran.out / name).exists(), f"{name} was left behind"
    assert not [p.name for p in ran.out.iterdir()], "nothing at all is written"


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_is_one_line_and_status_2(run_case, case):
    _check_refused(run_case(case.name), case)


# One case per kind of input (weights, NGSIM, dataset, settings, argparse), as real processes.
PROCESS_CASES = ["weights-nan", "ngsim-binary", "dataset-deeply-nested-metadata", "config-zero-episodes"]


@pytest.mark.slow
@pytest.mark.parametrize("name", PROCESS_CASES + ["unknown-command"])
def test_bad_input_is_one_line_and_status_2_in_a_real_process(inputs, tmp_path, name):
    _check_refused(_subprocess(BY_NAME[name], inputs, tmp_path), BY_NAME[name])


@pytest.mark.parametrize("case", OK_CASES, ids=[c.name for c in OK_CASES])
def test_repaired_input_is_reported(run_case, case):
    ran = run_case(case.name)
    assert ran.returncode == 0, ran.stderr
    assert "Traceback" not in ran.stderr
    summary = ran.stderr.splitlines()[0]
    for text in case.expect:
        assert text in summary, (text, summary)
    assert (ran.out / "w.npz").is_file()


def test_unsorted_and_duplicated_ngsim_rows_train_the_same_network(run_case):
    """The loader sorts rows and drops repeats, so those files give the very same weights."""
    arrays = {}
    for name in ("ngsim-sorted", "ngsim-unsorted", "ngsim-duplicates-dropped-with-a-count"):
        ran = run_case(name)
        assert ran.returncode == 0, ran.stderr
        with np.load(ran.out / "w.npz") as npz:
            arrays[name] = {k: npz[k] for k in ("W_i", "F_i", "W_h", "F_h", "alpha_h", "beta")}
    reference = arrays.pop("ngsim-sorted")
    for other in arrays.values():
        for key, value in reference.items():
            np.testing.assert_array_equal(other[key], value)


@pytest.mark.parametrize("case", EVAL_CASES, ids=[c.name for c in EVAL_CASES])
def test_evaluation_counts_tracks_too_short_for_a_window(run_case, case):
    ran = run_case(case.name)
    assert ran.returncode == 0, ran.stderr
    first = ran.stdout.splitlines()[0]
    for text in case.expect:
        assert text in first, (text, first)


def test_train_refuses_a_bad_out_path_before_training(tmp_path):
    """`--out` into a missing directory fails at once, as the only line on stderr (no summary of a
    load and a training that were wasted)."""
    csv_file = write_lines(tmp_path / "ngsim.csv", ngsim_rows(range(1, 9), 100))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "roguesim",
            "train",
            "--ngsim",
            str(csv_file),
            "--out",
            str(tmp_path / "missing" / "w.npz"),
            "--epochs",
            "1",
            "--no-progress",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert "missing" in proc.stderr


@pytest.mark.slow
def test_a_closed_stdout_ends_quietly(inputs):
    """`roguesim evaluate ... | head -0`: the reader is gone before the table is printed."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "roguesim",
            "evaluate",
            "--weights",
            str(inputs / "w-good.npz"),
            "--ngsim",
            str(inputs / "good.csv"),
            "--test-fraction",
            "1",
            "--allow-overlap",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""
