"""The code blocks of README.md and docs/*.md, as tests/test_docs.py runs them.

Every fenced ``sh``/``bash``/``python`` block is run as written, in a scratch directory per
markdown file (blocks of one file share it, in order, as a reader following the page would).
Blocks without a language or in ``json`` are printed output and are not run.

Directives: an HTML comment on the line right above a block's fence,
``<!-- docs-test: skip REASON -->`` (not run; the reason is reported as the test's skip reason),
``<!-- docs-test: file NAME -->`` (the block is a file the page asks you to save: written, not run),
``<!-- docs-test: requires MODULE -->`` (skipped, with that reason, when MODULE is not installed).
Once anywhere in a page, ``<!-- docs-test: needs ITEM ... -->`` names what its blocks expect to
exist (see `WORKSPACE_ITEMS`).

Long runs are scaled down (`scaled`: fewer episodes, shorter durations, fewer training steps) unless
``ROGUESIM_DOCS_FULL=1`` is set, which runs every block literally as printed.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN_LANGUAGES = {"sh": "shell", "bash": "shell", "python": "python"}
OUTPUT_LANGUAGES = {"", "json", "text", "console"}
# What a page's `needs` may name; tests/test_docs.py builds each (tiny) before the page runs.
WORKSPACE_ITEMS = (
    "us101-dev.csv",  # an NGSIM-layout file (the docs' name for the US-101 sample)
    "data/paper",  # a dataset written by `roguesim generate`
    "DIR/large",  # a training dataset
    "DIR/heldout",  # a held-out dataset of another seed
    "predictor/weights",  # the folder the "rebuild the packaged weights" commands write into
    "benchmarks",  # the repository's benchmark scripts
)

_FENCE = re.compile(r"^```([A-Za-z]*)[ \t]*\n(.*?)^```[ \t]*$", re.M | re.S)
_DIRECTIVE = re.compile(r"<!--\s*docs-test:\s*(\w+)\s*(.*?)\s*-->", re.S)


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    page: Path
    line: int  # 1-based line of the opening fence
    language: str
    text: str
    skip: str | None = None
    save_as: str | None = None
    requires: tuple[str, ...] = ()

    @property
    def id(self) -> str:
        """`page:line`, as the test ids show it."""
        return f"{self.page.relative_to(ROOT)}:{self.line}"


@dataclass
class Page:
    """A markdown page's runnable blocks, in order, and what they need."""

    path: Path
    blocks: list[Block] = field(default_factory=list)
    needs: tuple[str, ...] = ()


def read_page(path: Path) -> Page:
    """Every code block of `path` with its directives; ValueError for a directive it does not know."""
    text = path.read_text(encoding="utf-8")
    page = Page(path)
    for m in _DIRECTIVE.finditer(text):
        if m.group(1) == "needs":
            unknown = [item for item in m.group(2).split() if item not in WORKSPACE_ITEMS]
            if unknown:
                raise ValueError(f"{path.name}: docs-test needs {unknown}: not one of {WORKSPACE_ITEMS}")
            page.needs += tuple(m.group(2).split())
    for m in _FENCE.finditer(text):
        language = m.group(1).lower()
        line = text.count("\n", 0, m.start()) + 1
        above = text[: m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        directive = _DIRECTIVE.fullmatch(above.strip())
        kwargs: dict = {}
        if directive:
            key, value = directive.group(1), directive.group(2)
            if key == "skip":
                if not value:
                    raise ValueError(f"{path.name}:{line}: docs-test skip needs a reason")
                kwargs["skip"] = value
            elif key == "file":
                kwargs["save_as"] = value
            elif key == "requires":
                kwargs["requires"] = tuple(value.split())
            elif key != "needs":
                raise ValueError(f"{path.name}:{line}: unknown docs-test directive {key!r}")
        if "save_as" in kwargs:  # a file the page asks you to save, in any language
            page.blocks.append(Block(path, line, language, m.group(2), **kwargs))
            continue
        if language in OUTPUT_LANGUAGES:
            continue
        if language not in RUN_LANGUAGES:
            raise ValueError(
                f"{path.name}:{line}: code block in {language!r}: the docs test runs sh, bash, python"
            )
        page.blocks.append(Block(path, line, language, m.group(2), **kwargs))
    return page


def full_run() -> bool:
    """ROGUESIM_DOCS_FULL=1: run every block literally, nothing scaled down."""
    return os.environ.get("ROGUESIM_DOCS_FULL", "") == "1"


def _at_most(limit: float):
    """A re.sub replacement: the matched number (group 2) capped at `limit`, written as it was."""

    def sub(m: re.Match) -> str:
        written = m.group(2)
        if float(written) <= limit:
            return m.group(0)
        return m.group(1) + (f"{limit:g}" if "." not in written else f"{float(limit):.1f}")

    return sub


def _append(line: str, extra: str) -> str:
    """`line` with `extra` arguments added before its trailing comment, if any."""
    code, hash_, comment = line.partition(" #")
    return f"{code.rstrip()} {extra}" + (f"  #{comment}" if hash_ else "")


# Shell: (pattern, replacement) applied to every line of a block.
_SHELL_SCALING = (
    (re.compile(r"(--episodes )(\d+)"), _at_most(2)),
    (re.compile(r"(--duration )([\d.]+)"), _at_most(12)),
    (re.compile(r"(--seconds )([\d.]+)"), _at_most(1)),
    (re.compile(r"(--epochs )(\d+)"), _at_most(2)),
    (re.compile(r"(--timesteps )(\d+)"), _at_most(256)),
    (re.compile(r"(--eval-episodes )(\d+)"), _at_most(1)),
    (re.compile(r"(--min-events )(\d+)"), _at_most(1)),
    (re.compile(r"--seeds 0 1 2\b"), "--seeds 0"),
    (re.compile(r"--preset paper\b(?!.*--duration)"), "--preset paper --duration 12"),
)
# Python: keyword arguments and loops shortened.
_PYTHON_SCALING = (
    (re.compile(r"(episodes=)(\d+)"), _at_most(2)),
    (re.compile(r"(duration=)([\d.]+)"), _at_most(12.0)),
    (re.compile(r"(seconds=)([\d.]+)"), _at_most(1)),
    (re.compile(r"(total_timesteps=)(\d+)"), _at_most(256)),
    (re.compile(r"(n_eval_episodes=)(\d+)"), _at_most(1)),
    (re.compile(r"(n_steps=)(\d+)"), _at_most(128)),
    (re.compile(r"(batch_size=)(\d+)"), _at_most(64)),
    (re.compile(r'("duration": )(\d+)'), _at_most(5)),
)


def _scale_shell_line(line: str) -> str:
    for pattern, repl in _SHELL_SCALING:
        line = pattern.sub(repl, line)  # type: ignore[arg-type]
    code = line.partition(" #")[0]  # the command, not its comment (which may name other commands)
    command = re.match(r"\s*(?:\w+=\S+\s+)*roguesim (\w+)", code)
    name = command.group(1) if command else None
    # Simulating commands run 12 s episodes unless the page gives a duration (the default is 60 s).
    simulates = name in ("generate", "conflicts") or (name == "stats" and "--episodes" in code)
    if simulates and "--duration" not in code:
        line = _append(line, "--duration 12")
    if name == "reproduce" and "--dry-run" not in code and "--quick" not in code:
        line = line.replace("roguesim reproduce", "roguesim reproduce --quick", 1)
    if name == "train" and "--model mnn" in code and "--max-seconds" not in code:
        line = _append(line, "--hidden-choices 8 --modes 2 --max-seconds 5")
    elif name == "train" and "--epochs" not in code:
        line = _append(line, "--epochs 2")
    return line


def scaled(block: Block) -> str:
    """The block's code as the docs test runs it (scaled down unless full_run())."""
    if full_run():
        return block.text
    if block.language == "python":
        text = block.text
        for pattern, repl in _PYTHON_SCALING:
            text = pattern.sub(repl, text)  # type: ignore[arg-type]
        return text
    # Continuation lines are joined first so a flag and its value are seen together.
    joined = block.text.replace("\\\n", " ")
    return "\n".join(_scale_shell_line(line) for line in joined.split("\n"))
