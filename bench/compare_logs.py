"""Compare two run folders (or two folders of run folders) log by log, column by column.

Run: python bench/compare_logs.py BEFORE AFTER [--tol 1e-9]

For each `*.txt` log present in both, the largest absolute difference of every column that
both have (NaN equal to NaN); prints the columns above the tolerance and the worst overall.
Used to check that a refactoring gives the same logs as before (bench/README.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.logbook import read_log  # noqa: E402


def worst(before: Path, after: Path) -> dict[str, tuple[float, int]]:
    """Column name → (largest |difference|, first row where it exceeds 0) of one log."""
    a, b = read_log(before), read_log(after)
    out = {}
    for name in a.keys() & b.keys():
        x, y = a[name], b[name]
        if len(x) != len(y):
            out[name] = (np.inf, min(len(x), len(y)))
            continue
        d = np.abs(x - y)
        d[np.isnan(x) & np.isnan(y)] = 0.0
        d[np.isnan(x) != np.isnan(y)] = np.inf
        nz = np.flatnonzero(d > 0)
        out[name] = (float(d.max(initial=0.0)), int(nz[0]) if nz.size else -1)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--tol", type=float, default=1e-9)
    args = ap.parse_args()
    overall = 0.0
    for log in sorted(args.before.rglob("*.txt")):
        other = args.after / log.relative_to(args.before)
        if not other.exists():
            print(f"{log.relative_to(args.before)}: missing after")
            continue
        cols = worst(log, other)
        top = max((d for d, _ in cols.values()), default=0.0)
        overall = max(overall, top)
        bad = {k: v for k, v in cols.items() if v[0] > args.tol}
        line = f"{log.relative_to(args.before)}: worst {top:.3g}"
        if bad:
            line += " over tol: " + ", ".join(
                f"{k} {d:.3g} (from row {r})" for k, (d, r) in sorted(bad.items())
            )
        print(line)
    print(f"overall worst difference {overall:.3g} (tolerance {args.tol:g})")
    return 0 if overall <= args.tol else 1


if __name__ == "__main__":
    raise SystemExit(main())
