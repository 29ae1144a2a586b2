"""Formation placement, exact against the thesis's method; controller cost per family vs N.

Run: python bench/bench_formation.py [--quick]

1. Placement: time and worst arc-length error (fraction of the perimeter) of
   `controllers.ellipse.ellipse_points` against a faithful re-implementation of the thesis's
   method (Ramanujan I perimeter, arc length by Simpson's rule with 20 panels, bisection on t
   until |s − s*| < 0.01 m, sequential from the previous point), for team sizes 5..50 and
   aspect ratios a/b = 1..10 (a = 2 m), with shift 0 and 0.37 m. Errors of both are measured
   with the exact arc length. Exact times are the best of 7 means over 20 calls, the thesis's
   the best of 7 calls.
2. Controller cost per tick for the whole team against N, on an undirected ring with a leader
   (robot 1): the time of the family's `step` alone (the test loop around it, which builds the
   topology and integrates the robots, is not counted), the median over 30 ticks after a
   warm-up of N/2 + 40 ticks (when every robot has heard the leader), best of 3 runs. Codes 4
   (behind a code-3 leader, whose consensus step is not counted), 6/7, 8/9 and 10/11
   (attitude, `attitude_target` "robot"), 8/9 with "formation", 13/14 and 15/16.
   (`bench/bench_team.py` times the whole `Team.tick` of codes 1-3 up to N = 10 000.)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.ellipse import arc_length, ellipse_points, perimeter  # noqa: E402


# --- the thesis's method, re-implemented ------------------------------------------------
def ramanujan(a: float, b: float) -> float:
    return math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))


SIMPSON_PANELS = 20
_W = [1.0] + [4.0 if i % 2 else 2.0 for i in range(1, SIMPSON_PANELS)] + [1.0]
ITERATIONS: list[int] = []  # bisection iterations per point of the last thesis_points calls


def simpson_arc(t0: float, t1: float, a: float, b: float) -> float:
    """Arc length from t0 to t1 by Simpson's rule (20 panels), in the parametric angle: the
    thesis integrates eq. 3.5 in x, which is singular at x = ±a (hence its ±0.999a clamp) and
    covers half the ellipse; in t the integrand is smooth and the cost per call the same."""
    h = (t1 - t0) / SIMPSON_PANELS
    sin, cos, hyp = math.sin, math.cos, math.hypot
    total = 0.0
    for i, w in enumerate(_W):
        t = t0 + i * h
        total += w * hyp(a * sin(t), b * cos(t))
    return total * h / 3


def thesis_points(a: float, b: float, m: int, tol: float = 0.01) -> np.ndarray:
    """Sequential placement as in thesis §3.3.2: each point found by bisection on the upper
    limit of the arc from the previous point, until the arc is within ±tol of the spacing."""
    p = ramanujan(a, b)
    spacing = p / m
    start = 0.0 if (m % 2 == 1 or m == 2) else 0.5 * spacing
    out = []
    t_prev = 0.0
    for i in range(m):
        want = start if i == 0 else spacing
        n_it = 0
        if want == 0.0:
            t = t_prev
        else:
            lo, hi = t_prev, 2 * math.pi
            t = 0.5 * (lo + hi)
            for n_it in range(1, 61):  # noqa: B007
                s = simpson_arc(t_prev, t, a, b)
                if abs(s - want) < tol:
                    break
                if s < want:
                    lo = t
                else:
                    hi = t
                t = 0.5 * (lo + hi)
        ITERATIONS.append(n_it)
        out.append((a * math.cos(t), b * math.sin(t)))
        t_prev = t
    return np.array(out)


def arc_error(points: np.ndarray, a: float, b: float, m: int, shift: float = 0.0) -> float:
    """Worst deviation of the exact arc positions from the ideal equal spacing, / perimeter."""
    p = perimeter(a, b)
    t = np.mod(np.arctan2(points[:, 1] / b, points[:, 0] / a), 2 * math.pi)
    s = arc_length(t, a, b)
    spacing = p / m
    start = 0.0 if (m % 2 == 1 or m == 2) else 0.5 * spacing
    ideal = start + shift + spacing * np.arange(m)
    d = np.mod(s - ideal + p / 2, p) - p / 2
    return float(np.max(np.abs(d)) / p)


def timeit(fn, repeat: int, number: int = 1) -> float:
    """Best over `repeat` samples of the mean time of `number` calls, seconds."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


SHIFT = 0.37  # m, for the shifted column


def placement_table(sizes, ratios, repeat: int) -> list[dict]:
    """One row per (N, a/b): times in seconds, errors over the perimeter, and the mean
    bisection iterations per point of the thesis method."""
    rows = []
    a = 2.0
    calls = 20
    for m in sizes:
        for r in ratios:
            b = a / r
            row = {"N": m, "ratio": r}
            row["cold"] = timeit(lambda a=a, b=b, m=m: ellipse_points(a, b, m), repeat, calls)
            row["shift"] = timeit(
                lambda a=a, b=b, m=m: ellipse_points(a, b, m, SHIFT), repeat, calls
            )
            ITERATIONS.clear()
            row["thesis"] = timeit(lambda a=a, b=b, m=m: thesis_points(a, b, m), repeat)
            row["iters"] = float(np.mean(ITERATIONS))
            row["err"] = arc_error(ellipse_points(a, b, m), a, b, m)
            row["err_shift"] = arc_error(ellipse_points(a, b, m, SHIFT), a, b, m, SHIFT)
            row["err_thesis"] = arc_error(thesis_points(a, b, m), a, b, m)
            rows.append(row)
    return rows


def spread(key: str, rows: list[dict]) -> str:
    """Smallest / median speed-up of the `key` time over the thesis's, over rows."""
    x = [w["thesis"] / w[key] for w in rows]
    return f"{min(x):5.1f}x / {float(np.median(x)):5.1f}x"


def print_placement(rows: list[dict]) -> None:
    print("placement: a = 2 m, b = a / ratio; exact (shift 0, shift 0.37 m) and thesis, µs")
    print(
        f"{'N':>3} {'a/b':>4} {'exact us':>9} {'shift us':>9} {'thesis us':>10} {'exact x':>8} "
        f"{'exact err/P':>12} {'shift err/P':>12} {'thesis err/P':>13} {'bisect':>6}"
    )
    for w in rows:
        tt = w["thesis"]
        print(
            f"{w['N']:>3} {w['ratio']:>4} {w['cold'] * 1e6:>9.1f} {w['shift'] * 1e6:>9.1f} "
            f"{tt * 1e6:>10.0f} {tt / w['cold']:>7.1f}x {w['err']:>12.2e} "
            f"{w['err_shift']:>12.2e} {w['err_thesis']:>13.2e} {w['iters']:>6.1f}"
        )
    print(
        f"exact: worst error {max(w['err'] for w in rows):.2e} of the perimeter, shifted "
        f"{max(w['err_shift'] for w in rows):.2e}"
    )
    print("speed-up over the thesis method, smallest / median over a/b:")
    for m in sorted({w["N"] for w in rows}):
        per = [w for w in rows if w["N"] == m]
        print(f"  N = {m:>2}: exact {spread('cold', per)}, shift {spread('shift', per)}")


COST_CASES = (
    # (column: follower/leader codes, family, leader code, follower code, extra gains)
    ("4", "VelocityConsensusFamily", 3, 4, {}),
    ("6/7", "AttitudeFamily", 7, 6, {}),
    ("8/9", "AttitudeFamily", 9, 8, {}),
    ("10/11", "AttitudeFamily", 11, 10, {}),
    ("8/9 form", "AttitudeFamily", 9, 8, {"attitude_target": "formation"}),
    ("13/14", "DynamicFormationFamily", 14, 13, {}),
    ("15/16", "OscillatorFamily", 16, 15, {}),
)
"""Columns of the controller-cost table."""


def _timed(step, samples: list[float]):
    """`step` that appends the duration of each call to `samples`."""

    def timed(*args):
        t0 = time.perf_counter()
        step(*args)
        samples.append(time.perf_counter() - t0)

    return timed


def controller_cost(ns, timed_ticks: int = 30, repeat: int = 3) -> list[tuple]:
    """(N, seconds per tick of each COST_CASES family step) for each N: the median over the
    timed ticks of a run, the best of `repeat` runs (this VM's other load varies)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "controllers"))
    from conftest import make_reference, run_lockstep  # type: ignore

    from controllers import registry
    from controllers.base import Gains
    from controllers.oscillator import reference_oscillator

    def reference(k: int):
        osc = reference_oscillator(np.array([1.5, 0, 0, 0.1]), [0.0044] * 2, k / 10)
        return make_reference(
            vc=(0.01 * k, 0.0, 0.3), vc_rate=(0.1, 0.0, 0.0), shape=(2, 1, 5, 0), oscillator=osc
        )

    families = {type(f).__name__: type(f) for f in registry.build_families()}
    rows = []
    for n in ns:
        ring = np.zeros((n, n))
        for i in range(n):
            ring[i, (i + 1) % n] = ring[(i + 1) % n, i] = 1
        pose0 = np.column_stack((np.cos(np.arange(n)), np.sin(np.arange(n)), np.zeros(n))) * 2
        warm = n // 2 + 40
        out = []
        for _, name, lead, follow, extra in COST_CASES:
            best = float("inf")
            for _ in range(repeat):
                fams = [families[name]()]
                if lead == 3:
                    fams.insert(0, families["ConsensusFamily"]())
                samples: list[float] = []
                fams[-1].step = _timed(fams[-1].step, samples)
                codes = [lead] + [follow] * (n - 1)
                gains = Gains(extra=dict(extra))
                run_lockstep(fams, codes, ring, reference, warm + timed_ticks, pose0, gains, ())
                best = min(best, float(np.median(samples[warm:])))
            out.append(best)
        rows.append((n, *out))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    args = ap.parse_args()
    sizes = (5, 20, 50) if args.quick else (5, 10, 20, 30, 40, 50)
    ratios = (1, 3, 10) if args.quick else (1, 2, 3, 5, 10)
    print_placement(placement_table(sizes, ratios, 3 if args.quick else 7))
    print()
    print("controller cost per tick, whole team, ring + leader: the family's step (us)")
    print(f"{'N':>4} " + " ".join(f"{c[0]:>9}" for c in COST_CASES))
    sizes = (4, 8, 16, 32) if args.quick else (4, 8, 16, 32, 64, 256)
    for n, *cost in controller_cost(sizes, repeat=1 if args.quick else 3):
        print(f"{n:>4} " + " ".join(f"{c * 1e6:>9.0f}" for c in cost))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
