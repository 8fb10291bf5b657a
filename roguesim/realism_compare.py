"""Before/after tables of realism targets from `roguesim stats --json` reports, as Markdown.

    python -m roguesim.realism_compare BEFORE_OFF.json AFTER_OFF.json BEFORE_ON.json AFTER_ON.json
    python -m roguesim.realism_compare ... --doc docs/realism.md

prints one row per target (the union of the reports' targets, in the after reports' order) with its
wanted range and the measured value of each report, "met" or "MISSED" beside it, then the targets
the after reports miss; with --doc, writes the same between the document's START and END markers
instead (docs/realism.md).
"""

from __future__ import annotations

import json
import os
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


HEADERS = ["before, rogues off", "after, rogues off", "before, rogues on", "after, rogues on"]
# The block of a document `--doc` rewrites.
START = "<!-- realism_compare: start -->"
END = "<!-- realism_compare: end -->"


def missed(paths: list[str], headers: list[str]) -> str:
    """One Markdown line per report: the targets it misses with their figures, or that it meets all."""
    lines = []
    for path, header in zip(paths, headers):
        gone = [t for t in load_targets(path).values() if not t["met"]]
        what = "; ".join(f"{t['target']} {cell(t).split()[0]} (wanted {t['wanted']})" for t in gone)
        lines.append(f"- {header}: " + (f"missed {len(gone)}: {what}" if gone else "every target met"))
    return "\n".join(lines)


def write_block(doc: str, text: str) -> None:
    """Replace what lies between the START and END markers of the document `doc` by `text` (the
    whole file written anew, never half)."""
    path = Path(doc)
    try:
        old = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RoguesimError(f"{doc}: cannot read it ({exc.strerror})") from None
    head, start, rest = old.partition(START)
    body, end, tail = rest.partition(END)
    if not start or not end:
        raise RoguesimError(f"{doc}: no {START} ... {END} block to write the table into")
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(f"{head}{START}\n{text}\n{END}{tail}", encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str]) -> int:
    """Print (or write into --doc) the table of four reports (before/after, rogues off/on)."""
    doc = None
    if len(argv) == 6 and argv[4] == "--doc":
        argv, doc = argv[:4], argv[5]
    if len(argv) != 4:
        print(
            "usage: python -m roguesim.realism_compare BEFORE_OFF AFTER_OFF BEFORE_ON AFTER_ON [--doc FILE]",
            file=sys.stderr,
        )
        return 2
    try:
        text = table(argv, HEADERS) + "\n\n" + missed(argv[1::2], HEADERS[1::2])
        if doc is None:
            print(text)
        else:
            write_block(doc, text)
    except RoguesimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
