"""Helpers for the command-line tests: the installed `gcs` as a user runs it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def gcs_command() -> list[str]:
    """The `gcs` entry point installed beside this interpreter (pip install -e .)."""
    script = Path(sys.executable).parent / "gcs"
    if script.exists():
        return [str(script)]
    found = shutil.which("gcs")
    return [found] if found else [sys.executable, "-m", "gcs"]


def gcs(*args: str, cwd=None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*gcs_command(), *args], capture_output=True, text=True, timeout=timeout, cwd=cwd
    )


def call(capsys, *args: str) -> tuple[int, str, str]:
    """`gcs ARGS` through its entry point in this process: (exit status, stdout, stderr)."""
    from gcs.cli import main

    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return int(code or 0), out.out, out.err


def one_message(out: subprocess.CompletedProcess | tuple[int, str]) -> str:
    """The single stderr line of a refused command (exit status 2), asserting there is one."""
    code, err = (out.returncode, out.stderr) if hasattr(out, "returncode") else out
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def load_whole(path: Path) -> np.ndarray:
    """A log as numpy reads it, asserting every data line is whole (as many values as names)."""
    header = [line for line in path.read_text().splitlines() if line.startswith("%")][-1]
    data = np.loadtxt(path, comments="%", ndmin=2)
    assert data.shape[1] == len(header[1:].split()), path
    return data


@pytest.fixture
def logs(tmp_path) -> Path:
    return tmp_path / "logs"


def printed_options(capsys, *argv: str) -> list[tuple[str, list[str] | None, str]]:
    """(flag, choices or None, whole help entry) of every option `gcs ARGV --help` prints:
    read from the help a user sees rather than from argparse's private parser attributes."""
    import re

    from gcs.cli import main

    with pytest.raises(SystemExit):
        main([*argv, "--help"])
    body = capsys.readouterr().out.split("options:", 1)[1]
    found = []
    for entry in re.split(r"\n(?=  -)", body):
        tokens = entry.split()
        if not tokens or not tokens[0].startswith("-"):
            continue
        flags = []
        for token in tokens:  # "-a, --alt M" or "--mode {a,b}": flags lead the entry
            if not token.startswith("-"):
                break
            flags.append(token.rstrip(","))
        after = tokens[len(flags)] if len(tokens) > len(flags) else ""
        choices = after.strip("{}").split(",") if after.startswith("{") else None
        found.append((flags[-1], choices, " ".join(tokens)))
    return found
