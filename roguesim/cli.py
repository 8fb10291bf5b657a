"""The `roguesim` command line: parses arguments and hands each sub-command to its module."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from roguesim import __version__

# Each module in roguesim.commands defines `add_parser(subparsers)`, which registers its
# sub-command with `set_defaults(func=run)`. Modules keep heavy imports (highway-env, pygame)
# inside `run` so `roguesim --help` and `roguesim train` stay fast.
COMMAND_MODULES = (
    "demo",
    "generate",
    "train",
    "evaluate",
    "render",
    "reproduce",
    "stats",
    "conflicts",
    "warmup",
)


def _one_line(text: str) -> str:
    """A message on one line, whatever the exception put in it."""
    return " ".join(str(text).split())


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line on stderr, like every other bad input."""

    def _print_message(self, message: str, file=None) -> None:  # type: ignore[no-untyped-def]
        """argparse's output (help, usage errors); a closed or broken stream is not an error."""
        try:
            super()._print_message(message, file)
        except (OSError, ValueError, AttributeError):
            _quiet_streams()

    def error(self, message: str) -> NoReturn:
        """Print `PROG: error: MESSAGE (see 'PROG --help')` and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {_one_line(message)} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command."""
    # Sub-command parsers are made with the parent's class, so they share its one-line errors.
    parser = _Parser(
        prog="roguesim",
        description="Rogue-vehicle traffic in highway-env with live MNN trajectory look-aheads.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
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
    """The packages' bad-input error types (evaluated only once something was raised)."""
    from roguesim.errors import RoguesimError
    from roguesim.predictor.errors import PredictorError

    errors: list[type[Exception]] = [PredictorError, RoguesimError]
    # Importing envs loads highway-env (0.7 s); if nothing imported it, no ConfigError was raised.
    config_errors = sys.modules.get("roguesim.envs.errors")
    if config_errors is not None:
        errors.append(config_errors.ConfigError)
    return tuple(errors)


def _flag_names(func: object, message: str) -> str:
    """A library error names its class or function argument (`GenerateSettings.duration`); the
    command's module maps those names to its own flags (`--duration`) in `FLAGS`."""
    module = sys.modules.get(getattr(func, "__module__", ""), None)
    for name, flag in sorted(getattr(module, "FLAGS", {}).items(), key=lambda kv: -len(kv[0])):
        message = message.replace(name, flag)
    return message


def _fail(command: str, message: object, func: object = None) -> int:
    text = _flag_names(func, _one_line(str(message)))
    _say(f"roguesim {command}: error: {text}")
    return 2


def _say(line: str) -> None:
    """One line on stderr; a closed or broken stderr is not an error (the exit status tells)."""
    try:
        if sys.stderr is not None:
            print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        _quiet_streams()


def _quiet_streams() -> None:
    """A reader went away (`roguesim ... | head`, `2>&-`): drop further output on stdout and stderr
    silently, so nothing fails again when the interpreter flushes them at exit."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    for fd in (1, 2):
        try:
            os.dup2(devnull, fd)
        except OSError:
            pass
    os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: run one sub-command; bad input prints one line and exits with status 2."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        result = args.func(args)
        if sys.stdout is not None:  # None when started with stdout closed (`>&-`)
            sys.stdout.flush()
    except _input_errors() as exc:
        return _fail(args.command, exc, args.func)
    except KeyboardInterrupt:
        _say(f"roguesim {args.command}: interrupted")
        return 130
    except BrokenPipeError:
        _quiet_streams()
        return 141  # 128 + SIGPIPE, as a shell reports a command killed by a closed pipe
    except OSError as exc:
        # The file system refused a path the user gave (permission, a directory where a file
        # belongs, a full disk): input to fix, so the same one line and status as bad input.
        return _fail(args.command, exc)
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
