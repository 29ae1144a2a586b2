"""Reading the logbook's ASCII files by column name."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np


class LogFormatError(ValueError):
    """A file that is not one of our ASCII logs."""


def read_header(path: str | Path) -> tuple[list[str], list[str]]:
    """(comment lines without the column line, column names) of a log file."""
    comments: list[str] = []
    try:
        with open(path, encoding="ascii", errors="replace") as f:
            for line in f:
                if not line.startswith("%"):
                    break
                comments.append(line[1:].strip())
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read the file ({exc.strerror})") from None
    if not comments or not comments[-1].split():
        raise LogFormatError(f"{path}: no '%' header line with column names")
    return comments[:-1], comments[-1].split()


def read_log(path: str | Path, notes: list[str] | None = None) -> dict[str, np.ndarray]:
    """Columns of a log file by name (each a 1-D array, empty if the file has no data).

    Strict by default: a line that is not as many numbers as there are columns raises
    LogFormatError. With `notes`, such lines (a half line left by a full disk, a killed
    writer) are skipped and each is described there, naming the file and line.
    """
    _, columns = read_header(path)
    try:
        with warnings.catch_warnings():  # a run that has only just started has no data yet
            warnings.filterwarnings("ignore", "loadtxt: input contained no data")
            data = np.loadtxt(path, comments="%", ndmin=2)
    except ValueError as exc:
        if notes is None:
            raise LogFormatError(f"{path}: {exc}") from None
        data = _whole_lines(Path(path), len(columns), notes)
    if data.size == 0:
        data = np.empty((0, len(columns)))
    if data.shape[1] != len(columns):
        raise LogFormatError(
            f"{path}: {data.shape[1]} values per line but {len(columns)} column names"
        )
    return {name: data[:, i] for i, name in enumerate(columns)}


def _whole_lines(path: Path, width: int, notes: list[str]) -> np.ndarray:
    """The data lines of `path` that are `width` numbers; the others noted by line number."""
    rows: list[list[float]] = []
    bad: list[int] = []
    with open(path, encoding="ascii", errors="replace") as f:
        for number, line in enumerate(f, start=1):
            if line.startswith("%") or not line.strip():
                continue
            try:
                row = [float(v) for v in line.split()]
            except ValueError:
                row = []
            if len(row) == width:
                rows.append(row)
            else:
                bad.append(number)
    if bad and not rows:
        raise LogFormatError(f"{path}: not a numeric log (line {bad[0]} is not {width} numbers)")
    if bad:
        lines = ", ".join(map(str, bad[:5])) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        notes.append(
            f"{path}: skipped {len(bad)} line(s) that are not {width} numbers: line {lines}"
        )
    return np.array(rows, dtype=float).reshape(-1, width)
