"""Before/after tables of realism targets from `roguesim stats --json` reports, as Markdown.

    python -m roguesim.realism_compare BEFORE_OFF.json AFTER_OFF.json BEFORE_ON.json AFTER_ON.json

prints one row per target (the union of the reports' targets, in the after reports' order) with its
wanted range and the measured value of each report, "met" or "MISSED" beside it (docs/realism.md).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from roguesim.errors import RoguesimError


def load_targets(path: str) -> dict[str, dict]:
    """The targets of one `roguesim stats --json` report, by name."""
    try:
        report = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RoguesimError(f"{path}: not a readable JSON report ({exc})") from None
    if "targets" not in report:
        raise RoguesimError(f"{path}: no 'targets' key (a report of --episodes, with --json)")
    return {t["target"]: t for t in report["targets"]}


def cell(target: dict | None) -> str:
    """A measured value with its verdict, '-' where the report has no such target."""
    if target is None:
        return "-"
    value = target["measured"]
    shown = "-" if value is None else f"{value:.3g}"
    return f"{shown} {'met' if target['met'] else '**MISSED**'}"


def table(paths: list[str], headers: list[str]) -> str:
    """The Markdown table of the targets of `paths` (columns titled `headers`)."""
    reports = [load_targets(p) for p in paths]
    after_first = reports[1::2] + reports[0::2]  # the after reports' names, order and wanted ranges
    names: list[str] = []
    for r in after_first:
        names += [n for n in r if n not in names]
    lines = ["| target | wanted | " + " | ".join(headers) + " |", "|---|---|" + "---|" * len(headers)]
    for name in names:
        wanted = next(r[name]["wanted"] for r in after_first if name in r)
        lines.append(f"| {name} | {wanted} | " + " | ".join(cell(r.get(name)) for r in reports) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    """Print the table of four reports (before/after, rogues off/on)."""
    if len(argv) != 4:
        print(
            "usage: python -m roguesim.realism_compare BEFORE_OFF AFTER_OFF BEFORE_ON AFTER_ON",
            file=sys.stderr,
        )
        return 2
    try:
        print(
            table(argv, ["before, rogues off", "after, rogues off", "before, rogues on", "after, rogues on"])
        )
    except RoguesimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
