"""Export a run's logs to .mat (one variable per file, column names kept) or .csv.

A large run's `team.npy` becomes one (ticks, robots) matrix per column in the .mat file
(`team_x`, ..., names in `team_columns`) and one `team.csv` (a row per tick and robot).

Each output is written to a temporary file in the run folder and renamed over its target,
so that a symlink planted at `RUN/robot1.csv` is replaced, never followed. Files that are not
numeric logs (an event list), damaged lines and symlinked inputs are skipped and described
in `notes`.
"""

from __future__ import annotations

import csv
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import numpy as np
import scipy.io

from gcs.logbook.reader import LogFormatError, read_log
from gcs.logbook.team import TEAM_FILE, read_team

MAT_NAME = 63
"""Longest variable name Matlab accepts."""


def _variable(stem: str) -> str:
    name = "".join(c if c.isalnum() else "_" for c in stem)
    return (name if name[:1].isalpha() else f"log_{name}")[: MAT_NAME - len("_columns")]


def _logs(folder: Path, notes: list[str]) -> Iterator[tuple[Path, dict[str, np.ndarray]]]:
    """(path, columns) of every numeric log of a run folder; the others noted."""
    for path in sorted(Path(folder).glob("*.txt")):
        if path.is_symlink() or not path.is_file():
            notes.append(f"{path}: skipped, not a regular file (a symlink is never followed)")
            continue
        try:
            yield path, read_log(path, notes)
        except (LogFormatError, ValueError) as exc:
            notes.append(f"skipped {exc}")


def _team(folder: Path, notes: list[str]) -> dict[str, np.ndarray] | None:
    """The columns of a large run's team file (each (ticks, robots)), or None."""
    path = Path(folder) / TEAM_FILE
    if not path.exists() and not path.is_symlink():
        return None
    if path.is_symlink() or not path.is_file():
        notes.append(f"{path}: skipped, not a regular file (a symlink is never followed)")
        return None
    try:
        return read_team(path)
    except (OSError, ValueError, TypeError) as exc:
        notes.append(f"{path}: skipped, not a readable team file ({exc})")
        return None


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _replace(target: Path, write: Callable[[IO], None], mode: str) -> None:
    """Write through a temporary file beside `target`, then rename it over `target`."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide the export from others
        with os.fdopen(fd, mode, **({"newline": ""} if "b" not in mode else {})) as f:
            write(f)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise


def export_mat(folder: Path, out: Path | None = None, notes: list[str] | None = None) -> Path:
    """One .mat file: per log file a variable (a matrix) and `<name>_columns` (its names)."""
    folder = Path(folder)
    notes = [] if notes is None else notes
    out = Path(out or folder / f"{folder.name}.mat")
    variables: dict[str, object] = {}
    for path, columns in _logs(folder, notes):
        names = list(columns)
        var = _variable(path.stem)
        variables[var] = np.column_stack([columns[c] for c in names]) if names else np.empty(0)
        variables[f"{var}_columns"] = np.array(names, dtype=object)
    team = _team(folder, notes)
    if team is not None:  # a (ticks, robots) matrix per column: team_x(k, i) is robot i's x
        for name, values in team.items():
            variables[_variable(f"team_{name}")] = values
        variables["team_columns"] = np.array(list(team), dtype=object)
    _replace(out, lambda f: scipy.io.savemat(f, variables, do_compression=True), "wb")
    return out


def export_csv(
    folder: Path, out_dir: Path | None = None, notes: list[str] | None = None
) -> list[Path]:
    """One .csv per log file with a header row of column names."""
    folder = Path(folder)
    notes = [] if notes is None else notes
    out_dir = Path(out_dir or folder)
    written = []
    for path, columns in _logs(folder, notes):
        target = out_dir / f"{path.stem}.csv"

        def write(f, columns=columns) -> None:
            writer = csv.writer(f)
            writer.writerow(columns)
            writer.writerows(np.column_stack(list(columns.values())).tolist())

        _replace(target, write, "w")
        written.append(target)
    team = _team(folder, notes)
    if team is not None:  # one row per robot and tick, tick by tick
        target = out_dir / "team.csv"

        def write_team(f) -> None:
            writer = csv.writer(f)
            writer.writerow(team)
            writer.writerows(np.column_stack([v.reshape(-1) for v in team.values()]).tolist())

        _replace(target, write_team, "w")
        written.append(target)
    return written
