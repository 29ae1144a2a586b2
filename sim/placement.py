"""Initial robot placement (thesis algorithm 2.4, the SIM_SET_POSE loop of ServerTest.exe)."""

from __future__ import annotations

import numpy as np


def circle_placement(team_size: int, radius: float = 1.0) -> np.ndarray:
    """(team_size, 3) poses x, y, theta of thesis algorithm 2.4.

    ``ang = (0 if n odd else pi/n) - 2*pi*i/n``, ``x = R cos ang``, ``y = R sin ang``,
    ``theta = 0`` for ``i = 0..n-1``.  (The thesis truncates to whole millimetres via
    ``ArTypes::Byte4``; we keep full precision.)
    """
    n = int(team_size)
    if n < 0:
        raise ValueError(f"team_size must be >= 0, got {team_size}")
    poses = np.zeros((n, 3))
    if n == 0:
        return poses
    i = np.arange(n)
    ang = (0.0 if n % 2 == 1 else np.pi / n) - 2.0 * np.pi * i / n
    poses[:, 0] = radius * np.cos(ang)
    poses[:, 1] = radius * np.sin(ang)
    return poses


ROBOT_SPACING = 0.5
"""Least distance (m) between the centres of two robots placed at the start: an AmigoBot's
body (skin included) fits in a circle of radius 0.202 m, so 0.5 m leaves 0.1 m between two."""


def team_placement(team_size: int, radius: float = 1.0) -> np.ndarray:
    """Algorithm 2.4's circle, widened when needed so that neighbours on it are at least
    `ROBOT_SPACING` apart: the radius is max(radius, spacing / (2 sin(pi/n)))."""
    n = int(team_size)
    if n >= 2:
        radius = max(radius, ROBOT_SPACING / (2.0 * np.sin(np.pi / n)))
    return circle_placement(n, radius)
