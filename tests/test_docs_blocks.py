"""How the docs test reads pages and scales their blocks down (tests/docs_blocks.py)."""

from __future__ import annotations

import pytest
from docs_blocks import Block, read_page, scaled


def _block(text: str, language: str = "sh") -> Block:
    from docs_blocks import ROOT

    return Block(ROOT / "README.md", 1, language, text)


def test_long_runs_are_scaled_down_and_short_ones_kept(monkeypatch):
    monkeypatch.delenv("ROGUESIM_DOCS_FULL", raising=False)
    shell = _block(
        "roguesim generate --out d --episodes 200 --workers 2   # 200 episodes\n"
        "roguesim stats --episodes 1 --duration 600 --seed 9\n"
        "roguesim train --data DIR/large --out w.npz \\\n  --epochs 1000 --hidden 6\n"
        "roguesim train --ngsim f.csv --out s.npz --model mnn  # the sequence MNN\n"
        "roguesim reproduce --out DIR --workers 2\n"
        "roguesim reproduce --out DIR --dry-run\n"
        "roguesim generate --out data/paper --preset paper\n"
    )
    assert scaled(shell).split("\n") == [
        "roguesim generate --out d --episodes 2 --workers 2 --duration 12  # 200 episodes",
        "roguesim stats --episodes 1 --duration 12 --seed 9",
        "roguesim train --data DIR/large --out w.npz    --epochs 2 --hidden 6",
        "roguesim train --ngsim f.csv --out s.npz --model mnn --hidden-choices 8 --modes 2 --max-seconds 5"
        "  # the sequence MNN",
        "roguesim reproduce --quick --out DIR --workers 2",
        "roguesim reproduce --out DIR --dry-run",
        "roguesim generate --out data/paper --preset paper --duration 12",
        "",
    ]
    python = _block(
        "GenerateSettings(episodes=10, duration=60.0)\nmodel.learn(total_timesteps=4096)\n", "python"
    )
    assert scaled(python) == "GenerateSettings(episodes=2, duration=12.0)\nmodel.learn(total_timesteps=256)\n"
    monkeypatch.setenv("ROGUESIM_DOCS_FULL", "1")
    assert scaled(shell) == shell.text and scaled(python) == python.text


def test_directives_are_read_and_unknown_ones_refused(tmp_path):
    page = tmp_path / "p.md"
    page.write_text(
        "<!-- docs-test: needs data/paper us101-dev.csv -->\n\n"
        "```sh\nroguesim demo\n```\n\n```\nprinted output\n```\n\n"
        "<!-- docs-test: skip needs a cluster -->\n```bash\nray start\n```\n\n"
        "<!-- docs-test: file my_models.py -->\n```python\nx = 1\n```\n"
    )
    read = read_page(page)
    assert read.needs == ("data/paper", "us101-dev.csv")
    assert [(b.line, b.language, b.skip, b.save_as) for b in read.blocks] == [
        (3, "sh", None, None),
        (12, "bash", "needs a cluster", None),
        (17, "python", None, "my_models.py"),
    ]
    page.write_text("<!-- docs-test: skip -->\n```sh\nx\n```\n")
    with pytest.raises(ValueError, match="skip needs a reason"):
        read_page(page)
    page.write_text("<!-- docs-test: needs nowhere -->\n")
    with pytest.raises(ValueError, match=r"needs \['nowhere'\]"):
        read_page(page)
    page.write_text("```ruby\nputs 1\n```\n")
    with pytest.raises(ValueError, match="code block in 'ruby'"):
        read_page(page)
