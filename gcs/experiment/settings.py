"""Simulator settings an experiment carries: its arena, obstacles, ghost mode and path.

An experiment file may hold one `SIM` section (docs/edf.md) so that `gcs run NAME` and the
console give the documented result with no flags; command-line flags override it. Files
without one get the defaults: a 5 m x 5 m walled arena, no obstacles, robots that collide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from gcs.experiment.paths import PATH_NAMES

Box = tuple[float, float, float, float]
"""(xmin, ymin, xmax, ymax) in metres."""

DEFAULT_ARENA = (5.0, 5.0)
MIN_SIDE, MAX_SIDE = 1.0, 1e4
"""An arena side in metres: room for a robot (0.33 m across) to move, at most 10 km."""
MAX_COORDINATE = 1e4


@dataclass(frozen=True)
class SimSettings:
    arena: tuple[float, float] | None = DEFAULT_ARENA
    """Width and height (m) of the walls centred on the origin; None: no walls."""
    obstacles: list[Box] = field(default_factory=list)
    ghost: bool = False
    """Robots pass through each other (MobileSim's ghost mode), e.g. oscillators sharing one
    reference point."""
    path: str | None = None
    """The virtual-centre path the experiment is meant for (None: the runner's default)."""

    def __hash__(self) -> int:
        return hash((self.arena, tuple(self.obstacles), self.ghost, self.path))

    @property
    def is_default(self) -> bool:
        return self == SimSettings()


class SettingError(ValueError):
    """A bad SIM line; the message says what was expected (the reader adds file and line)."""


def _finite(token: str, what: str, lo: float, hi: float) -> float:
    try:
        value = float(token)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and lo <= value <= hi):
        raise SettingError(f"expected {what} from {lo:g} to {hi:g} m, found {token!r}")
    return value


def apply_line(settings: SimSettings, tokens: list[str]) -> SimSettings:
    """`settings` with one SIM line applied: `arena W H`, `arena none`, `obstacle X0 Y0 X1 Y1`
    (repeatable), `ghost 0|1` or `path line|circle|figure8|rotate`."""
    key, values = tokens[0].lower(), tokens[1:]
    if key == "arena":
        if [v.lower() for v in values] == ["none"]:
            return replace(settings, arena=None)
        if len(values) != 2:
            raise SettingError(f"expected 'arena W H' in metres or 'arena none', found {values}")
        side = tuple(_finite(v, "an arena side", MIN_SIDE, MAX_SIDE) for v in values)
        return replace(settings, arena=side)
    if key == "obstacle":
        if len(values) != 4:
            raise SettingError(f"expected 'obstacle X0 Y0 X1 Y1' in metres, found {values}")
        x0, y0, x1, y1 = (
            _finite(v, "a corner coordinate", -MAX_COORDINATE, MAX_COORDINATE) for v in values
        )
        if x0 == x1 or y0 == y1:
            raise SettingError("expected an obstacle box with an area")
        box = (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        return replace(settings, obstacles=[*settings.obstacles, box])
    if key == "ghost":
        if values not in (["0"], ["1"]):
            raise SettingError(f"expected 'ghost 0' or 'ghost 1', found {values}")
        return replace(settings, ghost=values == ["1"])
    if key == "path":
        if len(values) != 1 or values[0].lower() not in PATH_NAMES:
            raise SettingError(
                f"expected 'path' and one of {', '.join(PATH_NAMES)}, found {values}"
            )
        return replace(settings, path=values[0].lower())
    raise SettingError(
        f"expected a SIM setting (arena, obstacle, ghost, path), found {tokens[0]!r}"
    )


def _fmt(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else repr(float(value))


def format_lines(settings: SimSettings) -> list[str]:
    """The SIM section's lines (empty for the defaults, so classic files stay classic)."""
    if settings.is_default:
        return []
    out = ["SIM"]
    if settings.arena != DEFAULT_ARENA:
        out.append(
            "arena none"
            if settings.arena is None
            else f"arena {_fmt(settings.arena[0])} {_fmt(settings.arena[1])}"
        )
    out += ["obstacle " + " ".join(_fmt(v) for v in box) for box in settings.obstacles]
    if settings.ghost:
        out.append("ghost 1")
    if settings.path is not None:
        out.append(f"path {settings.path}")
    return out
