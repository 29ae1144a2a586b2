"""`gcs formation`: the dynamic-formation slots for given ellipse parameters, with a plot."""

from __future__ import annotations

import math

import numpy as np

from controllers.ellipse import ellipse_slots, perimeter
from gcs.commands.common import LENGTH, Real, Whole

MAX_TEAM = 10_000


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "formation",
        help="print the formation slots of an ellipse (codes 12-14)",
        description="Print each robot's slot (x, y in metres, in the virtual-centre frame: x "
        "along its heading) for the dynamic formation of thesis chapter 3: equal arc length "
        "on the ellipse, extra robots on the chords, and a small plot. All lengths are in "
        "METRES here (experiment files hold a, b and shift in tenths of a metre).",
    )
    p.add_argument(
        "--a", type=LENGTH, required=True, metavar="M", help="semi-axis along the heading (m)"
    )
    p.add_argument("--b", type=LENGTH, required=True, metavar="M", help="other semi-axis (m)")
    p.add_argument(
        "--poe",
        type=Whole(1, MAX_TEAM, "a number of positions"),
        required=True,
        metavar="K",
        help=f"positions on the ellipse, 1 to {MAX_TEAM}",
    )
    p.add_argument(
        "--shift",
        type=Real(-LENGTH.hi, LENGTH.hi, "m"),
        default=0.0,
        metavar="M",
        help="arc shift (m, default 0)",
    )
    p.add_argument(
        "--robots",
        type=Whole(1, MAX_TEAM, "a team size"),
        required=True,
        metavar="N",
        help=f"team size, 1 to {MAX_TEAM}",
    )
    p.add_argument(
        "--width",
        type=Whole(20, 400, "a width in columns"),
        default=60,
        metavar="COLS",
        help="plot width, 20 to 400 (default 60)",
    )
    p.add_argument("--no-plot", action="store_true", help="print the table only")
    p.set_defaults(func=run)


def plot(slots: np.ndarray, a: float, b: float, width: int = 60, height: int | None = None) -> str:
    """The ellipse (dots) and the slots (robot numbers) on a character grid."""
    width = max(20, width)
    reach = max(abs(a), abs(b), float(np.abs(slots).max(initial=0.0)), 1e-9) * 1.1
    rows = height or 21
    # Terminal cells are about twice as tall as wide: y uses half the x scale.
    sx = min((width - 1) / (2 * reach), (rows - 1) / reach)
    sy = sx * 0.5
    width = int(2 * reach * sx) + 1
    height = int(2 * reach * sy) + 1
    grid = [[" "] * width for _ in range(height)]

    def cell(x: float, y: float) -> tuple[int, int]:
        c = int(round((x + reach) * sx))
        r = int(round((height - 1) / 2 - y * sy))
        return min(max(r, 0), height - 1), min(max(c, 0), width - 1)

    for t in np.linspace(0, 2 * math.pi, 4 * width, endpoint=False):
        r, c = cell(a * math.cos(t), b * math.sin(t))
        grid[r][c] = "."
    r, c = cell(0.0, 0.0)
    grid[r][c] = "+"
    for i, (x, y) in enumerate(slots, start=1):
        r, c = cell(float(x), float(y))
        label = str(i) if i < 10 else chr(ord("a") + (i - 10) % 26)
        grid[r][c] = label
    return "\n".join("".join(row).rstrip() for row in grid)


def run(args) -> int:
    slots = ellipse_slots(args.a, args.b, args.poe, args.robots, args.shift)
    on = min(args.poe, args.robots)
    print(
        f"ellipse a = {args.a:g} m, b = {args.b:g} m, perimeter {perimeter(args.a, args.b):.4f} m; "
        f"{on} on the ellipse, {args.robots - on} on chords; shift {args.shift:g} m"
    )
    print(f"{'robot':>5}  {'x (m)':>10}  {'y (m)':>10}  place")
    for i, (x, y) in enumerate(slots, start=1):
        place = "ellipse" if i <= on else "chord"
        print(f"{i:>5}  {x:>10.4f}  {y:>10.4f}  {place}")
    if not args.no_plot:
        print()
        print(plot(slots, args.a, args.b, args.width))
        print("(x along the virtual centre's heading, to the right; + is the centre)")
    return 0
