"""The `roguesim` command line: parses arguments and hands each sub-command to its module."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

# Each module in roguesim.commands defines `add_parser(subparsers)`, which registers its
# sub-command with `set_defaults(func=run)`. Modules keep heavy imports (highway-env, pygame)
# inside `run` so `roguesim --help` and `roguesim train` stay fast.
COMMAND_MODULES = ("demo", "generate", "train", "evaluate", "render", "reproduce")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="roguesim",
        description="Rogue-vehicle traffic in highway-env with live MNN trajectory look-aheads.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"roguesim.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"roguesim.commands.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def _input_errors() -> tuple[type[Exception], ...]:
    from envs.errors import ConfigError
    from predictor.errors import PredictorError
    from roguesim.errors import RoguesimError

    return (PredictorError, ConfigError, RoguesimError)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: run one sub-command; bad input prints one line and exits with status 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        result = args.func(args)
    except _input_errors() as exc:
        print(f"roguesim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"roguesim {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
