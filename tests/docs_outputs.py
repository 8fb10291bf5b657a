"""Regenerate the printed output blocks of README.md and docs/*.md from the code.

    python tests/docs_outputs.py                 # every page: rerun, rewrite the blocks in place
    python tests/docs_outputs.py docs/rendering.md --check   # report blocks that differ, change nothing

An output block is a fence without a language (or ``text``/``json``) whose line above is
``<!-- docs-output: COMMAND -->``: COMMAND (bash, run in a scratch directory that holds the items
the page `needs`, as tests/test_docs.py builds them) prints the block's new content. Timings differ
from run to run and machine to machine; the rest of each block is a function of the code and seeds.
Whole pages with tables of their own have their own generators (benchmarks/results_tables.py,
the realism report); this script covers the outputs printed inline.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from docs_blocks import PAGES, ROOT, read_page

_OUTPUT = re.compile(r"<!--\s*docs-output:\s*(.*?)\s*-->\n```([A-Za-z]*)\n(.*?)^```", re.M | re.S)


def output_blocks(text: str) -> list[re.Match]:
    """The `docs-output` blocks of a page's text, in order."""
    return list(_OUTPUT.finditer(text))


def regenerate(page: Path, workspace: Path, check: bool) -> list[str]:
    """Rerun every output block of `page`; rewrite them (or, with `check`, only report). Returns
    the `page:line` of each block whose output changed."""
    text = page.read_text(encoding="utf-8")
    changed: list[str] = []
    pieces: list[str] = []
    last = 0
    for m in output_blocks(text):
        command, old = m.group(1), m.group(3)
        out = subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", command], cwd=workspace, capture_output=True, text=True
        )
        line = text.count("\n", 0, m.start()) + 1
        if out.returncode != 0:
            raise SystemExit(
                f"{page.name}:{line}: `{command}` failed (exit {out.returncode}): {out.stderr[-500:]}"
            )
        new = out.stdout if out.stdout.endswith("\n") else out.stdout + "\n"
        if new != old:
            changed.append(f"{page.relative_to(ROOT)}:{line}")
        pieces.append(text[last : m.start(3)] + new)
        last = m.end(3)
    pieces.append(text[last:])
    if changed and not check:
        page.write_text("".join(pieces), encoding="utf-8")
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("pages", nargs="*", type=Path, help="pages (default: README.md and docs/*.md)")
    parser.add_argument("--check", action="store_true", help="report blocks that differ; change nothing")
    args = parser.parse_args(argv)
    pages = [p.resolve() for p in args.pages] or PAGES
    from test_docs import prepare_workspace

    changed: list[str] = []
    with tempfile.TemporaryDirectory() as scratch:
        for page in pages:
            if not output_blocks(page.read_text(encoding="utf-8")):
                continue
            workspace = prepare_workspace(read_page(page), Path(scratch))
            changed += regenerate(page, workspace, args.check)
    verb = "differ" if args.check else "rewritten"
    print(f"{len(changed)} output blocks {verb}" + "".join(f"\n  {c}" for c in changed))
    return 1 if (args.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
