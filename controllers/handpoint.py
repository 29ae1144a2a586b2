"""Hand-point (near-identity) feedback linearisation of the unicycle (control-laws §4.1).

The hand point h = (x + L cos θ, y + L sin θ) of a differential-drive robot moves as a single
integrator under  v = cos θ·u_x + sin θ·u_y,  ω = (−sin θ·u_x + cos θ·u_y)/L.

These run every tick on arrays of a few robots, where each numpy call costs a fraction of a
microsecond whatever the size, and more for broadcasting or strided 2-D operands or a Python
float operand (a 0-d array is cheaper): they work on 1-D columns and fill preallocated
arrays (not `np.column_stack`), and callers that hold cos θ, sin θ already pass them.
"""

from __future__ import annotations

import numpy as np

_ONE = np.array(1.0)
"""1 as a 0-d array: a ufunc on a few elements costs less with it than with a Python float."""

Heading = tuple[np.ndarray, np.ndarray]
"""cos θ and sin θ of a set of headings."""


def hand_point(pose: np.ndarray, distance: float, heading: Heading | None = None) -> np.ndarray:
    """Hand points (N, 2) of poses (N, 3); `heading` = (cos θ, sin θ) when known already."""
    c, s = heading if heading is not None else (np.cos(pose[:, 2]), np.sin(pose[:, 2]))
    h = np.empty((len(c), 2))
    h[:, 0] = c
    h[:, 1] = s
    h *= distance
    h += pose[:, :2]
    return h


def unicycle_command(
    pose: np.ndarray,
    u: np.ndarray,
    distance: float,
    max_speed: float,
    max_rot: float,
    heading: Heading | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) that move each hand point with velocity u (N, 2), scaled to the limits.

    `heading` = (cos θ, sin θ) of the poses when the caller has them already.
    """
    c, s = heading if heading is not None else (np.cos(pose[:, 2]), np.sin(pose[:, 2]))
    return hand_command(c, s, u[:, 0], u[:, 1], distance, max_speed, max_rot)


def hand_command(
    c: np.ndarray,
    s: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    distance: float,
    max_speed: float,
    max_rot: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) for hand-point velocities (ux, uy) at headings with cos c, sin s, scaled to the
    limits as a pair: the direction of the hand-point velocity is kept when a limit binds."""
    v = c * ux + s * uy
    omega = (c * uy - s * ux) / distance
    excess = np.maximum(np.abs(v) / max_speed, np.abs(omega) / max_rot)
    scale = _ONE / np.maximum(excess, _ONE)
    v *= scale
    omega *= scale
    return v, omega


def rotate(offsets: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotate offsets (N, 2) by angles theta (N,) or by one angle."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = offsets[:, 0], offsets[:, 1]
    x = c * dx - s * dy
    out = np.empty((len(x), 2))
    out[:, 0] = x
    out[:, 1] = s * dx + c * dy
    return out
