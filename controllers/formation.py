"""The fixed circular formation of codes 1-11: slots evenly spaced on a circle."""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def circle_offsets(active: np.ndarray, radius: float) -> np.ndarray:
    """Slot offsets (N, 2) in m in the virtual-centre frame; NaN for inactive robots.

    Active robots take slots in robot-number order, n the number of active robots. Slot k
    (0-based) sits at angle (π/n if n is even else 0) − 2πk/n from the virtual centre's
    heading: the order and angles of thesis algorithm 2.4, which places the robots on the
    same circle at the start, so a team placed that way starts in formation.
    """
    active = np.asarray(active, dtype=bool)
    return _offsets(active.tobytes(), float(radius)).copy()


@lru_cache(maxsize=16)
def _offsets(active: bytes, radius: float) -> np.ndarray:
    """`circle_offsets` of the active mask's bytes: the slots hold for a stage, and the
    families ask for them every tick."""
    active = np.frombuffer(active, dtype=bool)
    offsets = np.full((len(active), 2), np.nan)
    n = int(active.sum())
    if n == 0:
        return offsets
    angles = (np.pi / n if n % 2 == 0 else 0.0) - 2.0 * np.pi * np.arange(n) / n
    offsets[active] = radius * np.column_stack((np.cos(angles), np.sin(angles)))
    return offsets
