"""Every shell and Python block of README.md and docs/*.md runs as written (scaled down: docs_blocks).

`ROGUESIM_DOCS_FULL=1 pytest tests/test_docs.py` runs them unscaled, as printed. A block that cannot
run here says why in its page (`<!-- docs-test: skip REASON -->`), and pytest reports that reason.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from docs_blocks import PAGES, ROOT, WORKSPACE_ITEMS, Block, Page, read_page, scaled

pytestmark = pytest.mark.slow
PAGE_OF = {page.path: page for page in map(read_page, PAGES)}
BLOCKS = [block for page in PAGE_OF.values() for block in page.blocks]
TIMEOUT_S = 900


def _environment() -> dict[str, str]:
    env = dict(os.environ, SDL_AUDIODRIVER="dummy", MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")  # `roguesim`
    return env


def _cli(*args: str, cwd: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "roguesim", *args, "--no-progress"], cwd=cwd, check=True, env=_environment()
    )


def build_items(base: Path) -> None:
    """Tiny versions of everything a page may `need` (docs_blocks.WORKSPACE_ITEMS), in `base`."""
    from roguesim.generate import GenerateSettings, generate_dataset
    from roguesim.ngsim_export import export_ngsim

    small = {"duration": 12.0, "rogues": 6, "normals": 20}
    generate_dataset(base / "DIR/large", GenerateSettings(episodes=2, seed=1, **small), progress=False)
    generate_dataset(base / "DIR/heldout", GenerateSettings(episodes=2, seed=2, **small), progress=False)
    # Four episodes: four recording windows, so a window split (test fraction 0.25) holds one out.
    generate_dataset(base / "ngsim-src", GenerateSettings(episodes=4, seed=3, **small), progress=False)
    export_ngsim(base / "ngsim-src", base / "us101-dev.csv")
    # As the docs' own `generate --preset paper` runs scaled, so `--resume` on it matches.
    _cli("generate", "--out", "data/paper", "--preset", "paper", "--duration", "12", cwd=base)
    (base / "predictor/weights").mkdir(parents=True)


def prepare_workspace(page: Page, scratch: Path) -> Path:
    """`scratch`/<page> holding what the page needs (items built once, in `scratch`/items)."""
    items = scratch / "items"
    if not items.exists():
        building = scratch / "items.partial"
        shutil.rmtree(building, ignore_errors=True)
        building.mkdir(parents=True)
        build_items(building)
        building.rename(items)
    work = scratch / page.path.stem
    if work.exists():
        return work
    work.mkdir()
    for item in page.needs:
        target = work / item
        target.parent.mkdir(parents=True, exist_ok=True)
        if item == "benchmarks":
            target.symlink_to(ROOT / "benchmarks")
        else:
            source = items / item
            (shutil.copytree if source.is_dir() else shutil.copy2)(source, target)
    return work


@pytest.fixture(scope="session")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("docs")


def _run(block: Block, cwd: Path) -> subprocess.CompletedProcess:
    code = scaled(block)
    if block.language == "python":
        script = cwd / f"_docs_block_{block.line}.py"
        script.write_text(code)
        command = [sys.executable, str(script)]
    else:
        command = ["bash", "-e", "-o", "pipefail", "-c", code]
    return subprocess.run(
        command, cwd=cwd, env=_environment(), capture_output=True, text=True, timeout=TIMEOUT_S
    )


@pytest.mark.parametrize("block", BLOCKS, ids=[b.id for b in BLOCKS])
def test_docs_block_runs(block: Block, scratch: Path) -> None:
    if block.skip:
        pytest.skip(f"{block.id}: {block.skip}")
    for module in block.requires:
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{block.id}: needs {module}, which is not installed")
    cwd = prepare_workspace(PAGE_OF[block.page], scratch)
    if block.save_as:
        (cwd / block.save_as).write_text(block.text)
        assert (cwd / block.save_as).read_text() == block.text
        return
    out = _run(block, cwd)
    assert out.returncode == 0, (
        f"{block.id} failed (exit {out.returncode}):\n{scaled(block)}\n--- stdout\n{out.stdout[-3000:]}"
        f"\n--- stderr\n{out.stderr[-3000:]}"
    )


def test_every_page_has_runnable_blocks_and_names_only_known_items():
    assert {p.name for p in PAGES} >= {"README.md", "datasets.md", "rendering.md"}
    for page in PAGE_OF.values():
        assert set(page.needs) <= set(WORKSPACE_ITEMS), page.path
    assert len(BLOCKS) >= 25
    skipped = [b for b in BLOCKS if b.skip]
    assert len(skipped) <= len(BLOCKS) // 3, [b.id for b in skipped]  # skipping is the exception
