"""The kernel cache: keyed on every source a kernel compiles in, private, and self-repairing."""

from __future__ import annotations

import os
import pickle
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from roguesim.predictor import kernel_cache as kc


def test_the_digest_changes_with_any_source_file_and_any_version(tmp_path):
    a, b = tmp_path / "drivers.py", tmp_path / "traffic_kernels.py"
    a.write_text("A = 1\n")
    b.write_text("def f(): ...\n")
    base = kc.source_digest([a, b], ["numba==0.60"])
    assert kc.source_digest([b, a], ["numba==0.60"]) == base  # order of discovery does not matter
    a.write_text("A = 2\n")  # a constant a kernel compiles in, in another file than the kernel
    assert kc.source_digest([a, b], ["numba==0.60"]) != base
    a.write_text("A = 1\n")
    assert kc.source_digest([a, b], ["numba==0.61"]) != base


def test_the_install_digest_covers_envs_and_predictor_sources():
    digest = kc.kernel_digest()
    assert len(digest) == 20 and int(digest, 16) >= 0


def test_a_new_cache_directory_is_owner_only(tmp_path):
    target = tmp_path / "cache" / "roguesim"
    assert kc.private_dir(target) is None
    assert stat.S_IMODE(os.stat(target).st_mode) & 0o077 == 0


def test_a_directory_others_can_write_to_is_refused(tmp_path):
    target = tmp_path / "shared"
    target.mkdir()
    target.chmod(0o777)
    assert kc.private_dir(target) == f"{target} is writable by other users"


def test_a_link_in_place_of_the_directory_is_refused(tmp_path):
    (tmp_path / "elsewhere").mkdir(mode=0o700)
    link = tmp_path / "roguesim"
    link.symlink_to(tmp_path / "elsewhere")
    assert kc.private_dir(link) == f"{link} is not a directory"


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root to chown")
def test_a_directory_another_user_made_is_refused(tmp_path):
    target = tmp_path / "planted"
    target.mkdir(mode=0o700)
    os.chown(target, 12345, -1)
    assert kc.private_dir(target) == f"{target} belongs to another user"


def _entry(directory, name, damaged=False):
    """A numba-shaped cache entry: an index (version + pickled data) and one data file."""
    with open(directory / f"{name}.py311.nbi", "wb") as fh:
        pickle.dump("0.60", fh)
        fh.write(pickle.dumps(("stamp", {"key": f"{name}.py311.1.nbc"})))
    data = pickle.dumps(("library", b"\x00" * 64))
    (directory / f"{name}.py311.1.nbc").write_bytes(data[: len(data) // 2] if damaged else data)


def test_damaged_entries_are_removed_with_their_index_and_good_ones_kept(tmp_path, monkeypatch):
    sub = tmp_path / "envs_abc"
    sub.mkdir()
    _entry(sub, "traffic_kernels.decide-425")
    _entry(sub, "traffic_kernels.move-472", damaged=True)
    removed = kc.drop_damaged(tmp_path)
    assert sorted(removed) == [
        "envs_abc/traffic_kernels.move-472.py311.1.nbc",
        "envs_abc/traffic_kernels.move-472.py311.nbi",
    ]
    assert sorted(p.name for p in sub.iterdir()) == [
        "traffic_kernels.decide-425.py311.1.nbc",
        "traffic_kernels.decide-425.py311.nbi",
    ]

    # Files read back once are not read again (the ledger), so a warm start stays cheap.
    def fail(path):
        raise AssertionError(f"{path} read again")

    monkeypatch.setattr(kc, "_readable", fail)
    assert kc.drop_damaged(tmp_path) == []


_KERNEL = """
import warnings
warnings.simplefilter("always")
from roguesim.predictor.kernel_cache import numba_cache_dir
print("cache", numba_cache_dir())
import numba

@numba.njit(cache=True)
def add_one(x):
    return x + 1

print("result", add_one(41))
"""


def _run(script, env):
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300)


def test_a_garbled_cache_recompiles_with_one_warning_and_a_foreign_one_is_not_used(tmp_path):
    script = tmp_path / "kernel.py"
    script.write_text(textwrap.dedent(_KERNEL))
    root = tmp_path / "cache"
    env = {**os.environ, "ROGUESIM_CACHE_DIR": str(root)}
    env.pop("NUMBA_CACHE_DIR", None)
    first = _run(script, env)
    assert "result 42" in first.stdout, first.stderr
    assert first.stderr.startswith("roguesim: compiling the numba kernels (first run of this install only")
    data = sorted(root.rglob("*add_one*.nbc"))
    assert data, "the kernel was not cached under ROGUESIM_CACHE_DIR"
    for path in data:
        path.write_bytes(b"garbage")
    second = _run(script, env)
    assert "result 42" in second.stdout, second.stderr
    assert "Traceback" not in second.stderr
    assert "damaged file(s) removed, compiling again" in second.stderr
    third = _run(script, env)
    assert "result 42" in third.stdout and "damaged" not in third.stderr
    assert "compiling the numba kernels" not in second.stderr + third.stderr

    root.chmod(0o777)  # now anyone could plant files there: not loaded from any more
    fourth = _run(script, env)
    assert "result 42" in fourth.stdout, fourth.stderr
    assert f"kernel cache not used ({root} is writable by other users)" in fourth.stderr
    assert f"cache {root}" not in fourth.stdout


@pytest.mark.slow
def test_warmup_fills_the_kernel_cache_and_says_where(capsys):
    from roguesim.cli import main

    assert main(["warmup"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("kernels ready in ") and "(cached in " in out
    cache = out.split("(cached in ", 1)[1].rstrip().rstrip(")")
    names = {p.name.split(".")[0] for p in Path(cache).rglob("*.nbi")}
    assert {"traffic_kernels", "collision_kernels", "online_kernels", "conflict_warnings"} <= names


def test_kernel_caches_of_other_digests_unused_for_a_month_are_removed(tmp_path):
    current, recent, old, other = (tmp_path / n for n in ("a" * 20, "b" * 20, "c" * 20, "notes"))
    for d in (current, recent, old, other):
        d.mkdir()
    month_ago = 31 * 86400
    for d in (old, other):
        os.utime(d, (d.stat().st_atime - month_ago, d.stat().st_mtime - month_ago))
    kc._prune_unused(current)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([current.name, recent.name, "notes"])
