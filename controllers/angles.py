"""The one angle-wrapping rule of the project: an angle difference in (−π, π] rad.

Every heading difference in the control laws (θ_j − θ_i, a change of estimate over a tick, a
course error) is taken through `wrap_angle`, so that a heading crossing ±π never produces a
2π jump in an estimate or in ω. Headings themselves stay continuous (unwrapped) where they are
integrated, as the planner's virtual-centre heading does.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angle(s) a (rad) wrapped into (−π, π] rad: π stays π, −π becomes π."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)
