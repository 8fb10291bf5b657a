"""Packaging: the roguesim namespace, the version, the licence, and a user's own `envs/` folder."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from importlib.metadata import metadata, version
from pathlib import Path

import pytest

import roguesim

ROOT = Path(__file__).resolve().parents[1]


def test_version_flag_prints_the_installed_version() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "roguesim", "--version"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"roguesim {version('roguesim')}"
    assert roguesim.__version__ == version("roguesim")


def test_licence_is_an_spdx_expression_with_its_file() -> None:
    meta = metadata("roguesim")
    assert meta["License-Expression"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_no_top_level_envs_or_predictor_is_installed() -> None:
    import importlib.util

    import roguesim.envs
    import roguesim.predictor

    assert roguesim.envs.__name__ == "roguesim.envs"
    assert roguesim.predictor.__name__ == "roguesim.predictor"
    # Run from outside the source tree, where the top-level folders are not on sys.path.
    probe = "import importlib.util as u; print(u.find_spec('envs'), u.find_spec('predictor'))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd="/", timeout=60)
    assert out.stdout.split() == ["None", "None"], out.stdout + out.stderr
    assert importlib.util.find_spec("roguesim.envs.rogue_highway") is not None


@pytest.mark.slow
def test_works_beside_a_user_folder_named_envs(tmp_path: Path) -> None:
    """A project with its own `envs/` and `predictor/` (common in RL code) keeps both working."""
    for name in ("envs", "predictor"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(f"WHO = 'user {name}'\n")
    script = textwrap.dedent(
        """
        import gymnasium as gym
        import envs, predictor  # the user's own folders
        env = gym.make("roguesim.envs:rogue-highway-v0",
                       config={"normal_vehicles_count": 3, "rogue_vehicles_count": 1})
        obs, info = env.reset(seed=0)
        env.step(env.action_space.sample())
        from roguesim.predictor import load_weights
        load_weights(None)
        print(envs.WHO, "|", predictor.WHO, "|", type(env.unwrapped).__module__)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path, timeout=180
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "user envs | user predictor | roguesim.envs.rogue_highway"


def test_the_checkout_package_finds_envs_and_predictor_beside_it() -> None:
    """Run from the repository root, the folder roguesim/ is imported whatever is installed; it
    must still find envs/ and predictor/ (a non-editable install used to fail there)."""
    import roguesim

    root = Path(roguesim.__file__).resolve().parent.parent
    if not (root / "pyproject.toml").is_file():
        pytest.skip("roguesim is imported from an installed copy, not a checkout")
    assert str(root) in roguesim.__path__
