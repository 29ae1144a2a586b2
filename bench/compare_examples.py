"""Every shipped example run by two checkouts, logs compared column by column (by name).

    python bench/compare_examples.py /path/to/base/.venv/bin/gcs .venv/bin/gcs

Prints, per example and log file, the largest difference of any shared column and the
column where it is, and the columns only one side has. Each example's SIM settings are also
given as flags, so that a checkout whose example files have no SIM section runs the same
experiment.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

RUNS = {
    "chapter2": [],
    "dynamic_membership": ["--path", "line", "--arena", "6x6"],
    "dynamic_formation": ["--path", "line", "--arena", "14x14"],
    "oscillator": ["--ghost"],
    "oscillator_fast": ["--ghost"],
    "chapter2-noise": ["--noise", "0.0075"],
    "chapter2-obstacle": ["--obstacle", "0.5,-2,0.8,2"],
}


def _run(gcs: str, name: str, args: list[str], logs: Path) -> Path:
    example = name.split("-")[0]
    out = subprocess.run(
        [gcs, "run", example, "--logs", str(logs), *args], capture_output=True, text=True
    )
    if out.returncode:
        raise SystemExit(f"{gcs} run {example}: {out.stderr}")
    return Path(out.stdout.strip().splitlines()[-1])


def _columns(path: Path) -> dict[str, np.ndarray]:
    names = [line for line in path.read_text().splitlines() if line.startswith("%")][-1]
    data = np.loadtxt(path, comments="%", ndmin=2)
    return {c: data[:, i] for i, c in enumerate(names[1:].split())}


def main() -> None:
    base, new = sys.argv[1:3]
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in RUNS.items():
            a = _run(base, name, args, Path(tmp) / "a")
            b = _run(new, name, args, Path(tmp) / "b")
            worst = (0.0, "", "")
            only: set[str] = set()
            for path in sorted(a.glob("*.txt")):
                ca, cb = _columns(path), _columns(b / path.name)
                only |= set(ca) ^ set(cb)
                for c in set(ca) & set(cb):
                    if len(ca[c]) != len(cb[c]):
                        worst = (np.inf, path.name, c)
                        continue
                    d = np.abs(ca[c] - cb[c])
                    d = d[~(np.isnan(ca[c]) & np.isnan(cb[c]))]
                    if d.size and np.nanmax(d) > worst[0]:
                        worst = (float(np.nanmax(d)), path.name, c)
            print(
                f"{name:20s} max |diff| {worst[0]:.3g} ({worst[1]} {worst[2]})  "
                f"columns on one side only: {sorted(only)}"
            )


if __name__ == "__main__":
    main()
