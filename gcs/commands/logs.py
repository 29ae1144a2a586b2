"""`gcs logs`: list run folders and export them to .mat or .csv.

Damaged folders (half lines, a metadata file cut short, a file that is not a numeric log)
are listed and exported as far as they can be, with one note per damaged file on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gcs.commands.common import UsageError, logs_to_read
from gcs.logbook import export_csv, export_mat, list_runs, log_files, read_metadata


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "logs", help="list and export run logs", description="List run folders and export them."
    )
    sub = p.add_subparsers(dest="logs_command", metavar="ACTION", required=True)
    ls = sub.add_parser(
        "list",
        help="list run folders, newest first",
        description="List run folders under the logs folder, newest first: robot runs "
        "(experiment, path) and UAV runs (kind).",
    )
    ls.add_argument(
        "--logs", type=logs_to_read, default="logs", metavar="DIR", help="default ./logs"
    )
    ls.set_defaults(func=list_folders)
    ex = sub.add_parser(
        "export",
        help="export a run to .mat or .csv",
        description="Export every numeric log file of a run: --mat writes one .mat "
        "file (one variable per log file, its column names in NAME_columns); --csv writes "
        "one .csv per log file. Other files (event lists) and damaged lines are skipped "
        "with a note.",
    )
    ex.add_argument("run", metavar="RUN", help="run folder (path, or a name under --logs)")
    fmt = ex.add_mutually_exclusive_group(required=True)
    fmt.add_argument("--mat", action="store_true", help="Matlab .mat file")
    fmt.add_argument("--csv", action="store_true", help="CSV files")
    ex.add_argument(
        "--logs", type=logs_to_read, default="logs", metavar="DIR", help="default ./logs"
    )
    ex.set_defaults(func=export)


def resolve_run(run: str, logs_dir: Path) -> Path:
    for candidate in (Path(run), logs_dir / run):
        try:
            if candidate.is_dir() and log_files(candidate):
                return candidate
        except OSError as exc:  # a name too long, a folder we may not read
            raise UsageError(f"{run[:80]}: {exc.strerror}") from None
    raise UsageError(f"{run[:80]}: not a run folder with log files")


def _print_notes(notes: list[str]) -> None:
    for note in notes:
        print(f"gcs logs: {note}", file=sys.stderr)


def list_folders(args: argparse.Namespace) -> int:
    notes: list[str] = []
    for folder in list_runs(args.logs):
        meta = read_metadata(folder, notes)
        what = meta.get("experiment") or meta.get("kind") or "?"
        print(f"{folder}  {what}  path {meta.get('path', '-')}  {len(log_files(folder))} files")
    _print_notes(notes)
    return 0


def export(args: argparse.Namespace) -> int:
    folder = resolve_run(args.run, args.logs)
    notes: list[str] = []
    try:
        if args.mat:
            print(export_mat(folder, notes=notes))
        else:
            for path in export_csv(folder, notes=notes):
                print(path)
    except OSError as exc:
        _print_notes(notes)
        print(f"gcs logs: error: cannot write the export in {folder}: {exc}", file=sys.stderr)
        return 1
    _print_notes(notes)
    return 0
