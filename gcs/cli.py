"""The `gcs` command line: one sub-command per module in `gcs.commands`.

Each command module exposes `register(subparsers)`, which adds its parser and sets `func`, a
callable taking the parsed namespace and returning the exit status. Exit status 2 means bad
input (a file, a flag), 1 a refused or failed operation, 0 success, 128 + N stopped by
signal N (130 for Ctrl-C). SIGTERM and SIGHUP take the path of Ctrl-C: the handlers raise
`Interrupted`, a KeyboardInterrupt, so every command's cleanup runs.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from gcs import __version__
from gcs.commands.common import Interrupted, StopSignals, UsageError, stop_signals

__all__ = ["COMMAND_MODULES", "Interrupted", "UsageError", "build_parser", "main"]

COMMAND_MODULES = ("run", "edf", "logs", "sim", "uav", "formation", "tui", "agent")
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
SELF_HANDLED = frozenset({"tui"})
"""Commands that handle the stop signals themselves (the console exits its app cleanly)."""


class Parser(argparse.ArgumentParser):
    """argparse with one line for bad input: `gcs run: error: ... (see gcs run --help)`."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="gcs",
        description="Ground-control station for AmigoBot consensus experiments and fixed-wing "
        "UAVs. With no command, opens the operator console on the embedded simulator.",
    )
    parser.add_argument("--version", action="version", version=f"gcs {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if importlib.util.find_spec(f"gcs.commands.{name}") is None:
            continue  # a command whose module is not part of this build
        module = importlib.import_module(f"gcs.commands.{name}")
        module.register(subparsers)
    return parser


@contextmanager
def _stop_signals(install: bool) -> Iterator[StopSignals]:
    handler = stop_signals
    handler.received, handler.count = None, 0
    if not install:
        yield handler
        return
    previous = {}
    try:
        for signum in STOP_SIGNALS:
            previous[signum] = signal.signal(signum, handler)
    except ValueError:  # not the main thread (an embedding program): keep its handlers
        pass
    try:
        yield handler
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args_list:
        args_list = ["tui"]
    try:
        args = parser.parse_args(args_list)
    except KeyboardInterrupt:
        return 130
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    with _stop_signals(args.command not in SELF_HANDLED) as signals:
        try:
            status = int(args.func(args) or 0)
        except UsageError as exc:
            print(f"gcs: error: {exc}", file=sys.stderr)
            status = 2
        except KeyboardInterrupt as exc:
            signals.received = signals.received or getattr(exc, "signum", signal.SIGINT)
        except BrokenPipeError:  # the reader of our output went away (`gcs ... | head`)
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 128 + signal.SIGPIPE
        if signals.received is not None:  # the command stopped on a signal and cleaned up
            return 128 + int(signals.received)
        return status
