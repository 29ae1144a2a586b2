"""AmigoBot models: geometry, sonar layout and drive limits.

Numbers from ARIA's robot parameter files (``amigo.p`` / ``amigo-sh.p``) and the
MobileSim/AMRISim ``PioneerRobotModels.world.inc`` models).  Units: m, m/s, rad, rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import radians

#: Wheel track (m) from ARIA's DiffConvFactor 0.011 with ω = (v_R − v_L)·DiffConv/2 (mm/s):
#: 2 / (0.011 · 1000) = 0.1818 m.  Only used to report wheel speeds and stall bits.
TRACK_WIDTH = 2.0 / (0.011 * 1000.0)


def _table(rows: tuple[tuple[float, float, float], ...]) -> tuple[tuple[float, float, float], ...]:
    return tuple((x / 1000.0, y / 1000.0, radians(h)) for x, y, h in rows)


#: amigo-sh.p sonar table (x mm, y mm, heading deg), +x forward, +y left.
SONAR_AMIGO_SH = _table(
    (
        (70, 100, 90),
        (125, 75, 41),
        (144, 30, 15),
        (144, -30, -15),
        (120, -75, -41),
        (70, -100, -90),
        (-146, -58, -145),
        (-146, 58, 145),
    )
)

#: amigo.p sonar table.
SONAR_AMIGO = _table(
    (
        (76, 100, 90),
        (125, 75, 41),
        (150, 30, 15),
        (150, -30, -15),
        (125, -75, -41),
        (76, -100, -90),
        (-140, -58, -145),
        (-140, 58, 145),
    )
)


@dataclass(frozen=True)
class AmigoBotModel:
    """A robot model: the absolute drive limits and the body/sonar geometry."""

    name: str  # "amigo-sh" or "amigo"
    max_speed: float  # m/s
    max_rot_speed: float  # rad/s
    accel: float  # m/s²
    decel: float  # m/s²
    rot_accel: float  # rad/s²
    rot_decel: float  # rad/s²
    length: float = 0.330
    width: float = 0.279
    front: float = 0.160  # rotation centre to front face
    rear: float = 0.170  # rotation centre to rear face
    sonar: tuple[tuple[float, float, float], ...] = SONAR_AMIGO_SH  # (x, y, heading)
    sonar_min: float = 0.1
    sonar_max: float = 5.0
    track: float = TRACK_WIDTH  # m, for wheel speeds
    mass: float = 3.6  # kg
    chamfer: float = 0.05  # m, corner cut of the octagonal body

    def outline(self) -> tuple[tuple[float, float], ...]:
        """Octagonal body outline (counter-clockwise), robot frame, origin = rotation centre."""
        f, r, h, c = self.front, -self.rear, self.width / 2.0, self.chamfer
        return (
            (f, -h + c),
            (f, h - c),
            (f - c, h),
            (r + c, h),
            (r, h - c),
            (r, -h + c),
            (r + c, -h),
            (f - c, -h),
        )


AMIGO_SH = AmigoBotModel(
    name="amigo-sh",
    max_speed=0.75,
    max_rot_speed=0.87,
    accel=0.3,
    decel=0.75,
    rot_accel=0.87,
    rot_decel=2.5,
    sonar=SONAR_AMIGO_SH,
)

AMIGO = AmigoBotModel(
    name="amigo",
    max_speed=0.5,
    max_rot_speed=0.87,
    accel=0.3,
    decel=0.75,
    rot_accel=0.87,
    rot_decel=2.5,
    sonar=SONAR_AMIGO,
)

MODELS: dict[str, AmigoBotModel] = {m.name: m for m in (AMIGO_SH, AMIGO)}
