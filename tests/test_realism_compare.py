"""The before/after Markdown table of realism targets (roguesim.realism_compare)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from roguesim.errors import RoguesimError
from roguesim.realism_compare import END, START, main, missed, table


def report(path: Path, targets: list[tuple[str, float, str, bool]]) -> str:
    rows = [{"target": n, "measured": v, "wanted": w, "met": ok} for n, v, w, ok in targets]
    path.write_text(json.dumps({"targets": rows}))
    return str(path)


def test_one_row_per_target_with_each_reports_verdict(tmp_path: Path) -> None:
    before = report(tmp_path / "b.json", [("braking", 7.84, "<= 0.5", False)])
    after = report(
        tmp_path / "a.json", [("braking", 0.0, "<= 5 (rogues off: 0.5)", True), ("new", 1.5, "1-2", True)]
    )
    lines = table([before, after], ["before", "after"]).splitlines()
    assert lines[0] == "| target | wanted | before | after |"
    assert lines[2] == "| braking | <= 5 (rogues off: 0.5) | 7.84 **MISSED** | 0 met |"
    assert lines[3] == "| new | 1-2 | - | 1.5 met |"


def test_a_report_without_targets_is_named(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "dataset.json"
    bad.write_text(json.dumps({"samples": 3}))
    with pytest.raises(RoguesimError, match="dataset.json: no 'targets' key"):
        table([str(bad), str(bad)], ["x", "y"])
    assert main([str(bad)] * 4) == 1
    assert "dataset.json" in capsys.readouterr().err


def test_missed_targets_are_listed_with_their_figures(tmp_path: Path) -> None:
    a = report(tmp_path / "a.json", [("rise", 0.28, "<= 0.1", False), ("braking", 0.0, "<= 5", True)])
    b = report(tmp_path / "b.json", [("braking", 0.0, "<= 5", True)])
    assert missed([a, b], ["off", "on"]).splitlines() == [
        "- off: missed 1: rise 0.28 (wanted <= 0.1)",
        "- on: every target met",
    ]


def test_doc_block_is_rewritten_between_its_markers_only(tmp_path: Path) -> None:
    paths = [report(tmp_path / f"{k}.json", [("rise", 0.1 * k, "<= 0.1", k < 2)]) for k in range(4)]
    doc = tmp_path / "realism.md"
    doc.write_text(f"# Title\n\n{START}\nold table\n{END}\n\nkept\n")
    assert main([*paths, "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("# Title\n\n" + START + "\n| target | wanted |") and text.endswith(
        END + "\n\nkept\n"
    )
    assert "old table" not in text and "- after, rogues on: missed 1: rise 0.3 (wanted <= 0.1)" in text
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    assert main([*paths, "--doc", str(plain)]) == 1
    assert plain.read_text() == "no markers\n"  # untouched
