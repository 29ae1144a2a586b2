"""Hand-point (near-identity) feedback linearisation of the unicycle (control-laws §4.1).

The hand point h = (x + L cos θ, y + L sin θ) of a differential-drive robot moves as a single
integrator under  v = cos θ·u_x + sin θ·u_y,  ω = (−sin θ·u_x + cos θ·u_y)/L  (thesis §4.3.1),
so every law of the testbed commands a hand-point velocity u (m/s) and this turns it into
(v, ω) (m/s, rad/s).
"""

from __future__ import annotations

import numpy as np


def hand_point(pose: np.ndarray, distance: float) -> np.ndarray:
    """Hand points (N, 2) in m of poses (N, 3) (m, m, rad), L = `distance` m ahead."""
    theta = pose[:, 2]
    return pose[:, :2] + distance * np.column_stack((np.cos(theta), np.sin(theta)))


def unicycle_command(
    pose: np.ndarray, u: np.ndarray, distance: float, max_speed: float, max_rot: float
) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) that move each hand point with velocity u (N, 2) m/s, scaled to the limits."""
    theta = pose[:, 2]
    return hand_command(
        np.cos(theta), np.sin(theta), u[:, 0], u[:, 1], distance, max_speed, max_rot
    )


def hand_command(
    c: np.ndarray,
    s: np.ndarray,
    ux: np.ndarray,
    uy: np.ndarray,
    distance: float,
    max_speed: float,
    max_rot: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω) for hand-point velocities (ux, uy) m/s at headings with cos c, sin s, scaled
    to |v| <= max_speed m/s and |ω| <= max_rot rad/s as a pair, so that the direction of the
    hand-point velocity is kept when a limit binds."""
    v = c * ux + s * uy
    omega = (c * uy - s * ux) / distance
    excess = np.maximum(np.abs(v) / max_speed, np.abs(omega) / max_rot)
    scale = 1.0 / np.maximum(excess, 1.0)
    return v * scale, omega * scale


def rotate(offsets: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Offsets (N, 2) rotated by angles theta (N,) or by one angle (rad): R(θ) δ."""
    c, s = np.cos(theta), np.sin(theta)
    dx, dy = offsets[:, 0], offsets[:, 1]
    return np.column_stack((c * dx - s * dy, s * dx + c * dy))
