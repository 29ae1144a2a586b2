"""The `gcs` command line: one sub-command per module in `gcs.commands`.

Each command module exposes `register(subparsers)`, which adds its parser and sets `func`, a
callable taking the parsed namespace and returning the exit status. Exit status 2 means bad
input (a file, a flag), 1 a refused or failed operation, 0 success.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence

from gcs import __version__

COMMAND_MODULES = ("run", "edf", "logs", "sim", "uav", "formation", "tui", "agent")


class UsageError(Exception):
    """Bad input named for the user; printed as one line and exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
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


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not args_list:
        args_list = ["tui"]
    args = parser.parse_args(args_list)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
