"""Code 4: velocity consensus (second-order consensus on the hand points, control-laws §2.2).

Each robot carries a hand-point velocity state ζ_i and commands it:

    u_i      = −Σ_j a_ij [ k_p ((h_i − δ_i) − (h_j − δ_j)) + k_v (ζ_i − ζ_j) ]
    ζ_i[k+1] = ζ_i[k] + T u_i[k]          (|ζ_i| clipped to max_speed: no wind-up)

δ_i are world-frame offsets of the fixed circular formation of codes 1-11 (radius
`formation_radius`, robot-number order, heading 0). The outcome on a graph with a spanning
tree: every ζ_i agrees (pᵀζ(0) leaderless) and the hand points hold the formation while
drifting at the agreed velocity. Neighbours that run another code (a code-3 leader, say) are
heard through their measured hand-point velocity, J(θ_j)(v_j, ω_j), so code-4 robots follow a
leader's velocity. ζ_i starts at the robot's own measured hand-point velocity.

Gains: `extra["velocity_kp"]` = 0.5 s⁻², `extra["velocity_kv"]` = 1 s⁻¹ (stable on a directed
ring of 6, where k_p = k_v = 1 is not).
"""

from __future__ import annotations

import numpy as np

from controllers.base import ControllerFamily, FieldSpec, TickInput, TickOutput, finite_rows
from controllers.formation import circle_offsets
from controllers.handpoint import hand_command


def measured_hand_velocity(pose: np.ndarray, velocity: np.ndarray, distance: float) -> np.ndarray:
    """ḣ = [[cos θ, −L sin θ], [sin θ, L cos θ]] (v, ω) (m/s) for poses (N, 3) and measured
    velocities (N, 2) (m/s, rad/s)."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    v, w = velocity[:, 0], velocity[:, 1]
    return np.column_stack((c * v - distance * s * w, s * v + distance * c * w))


class VelocityConsensusFamily(ControllerFamily):
    codes = frozenset({4})
    fields = {"hvel": FieldSpec((2,))}

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        g = inp.gains
        kp = float(g.extra.get("velocity_kp", 0.5))
        kv = float(g.extra.get("velocity_kv", 1.0))
        L = g.hand_distance
        delta = np.nan_to_num(circle_offsets(inp.codes != 0, g.formation_radius))
        # Own state: hand point as published last tick (the neighbours' tick), ζ_i; where
        # none was published yet, the hand point and hand-point velocity measured now.
        hand = inp.prev["hand"][rows].copy()
        stale = ~finite_rows(hand)
        hand[stale] = inp.hand[rows][stale]
        zeta = inp.prev["hvel"][rows].copy()
        fresh = ~finite_rows(zeta)
        zeta[fresh] = measured_hand_velocity(inp.pose[rows][fresh], inp.velocity[rows][fresh], L)
        # Neighbours: h_j − δ_j and ζ_j (a neighbour without ζ, a code-3 leader say, is
        # heard through its measured hand-point velocity), counted where both are known.
        heard = inp.delivered
        zetas = heard["hvel"].copy()
        missing = ~finite_rows(zetas)
        zetas[missing] = measured_hand_velocity(
            heard["pose"][missing], heard["velocity"][missing], L
        )
        total, count = inp.topology.heard(np.hstack((heard["hand"] - delta, zetas)))
        total, count = total[rows], count[rows][:, None]
        u = -(
            kp * (count * (hand - delta[rows]) - total[:, :2]) + kv * (count * zeta - total[:, 2:])
        )
        zeta = zeta + g.T * u
        speed = np.hypot(zeta[:, 0], zeta[:, 1])
        too_fast = speed > g.max_speed
        zeta[too_fast] *= (g.max_speed / speed[too_fast])[:, None]
        theta = inp.pose[rows, 2]
        out.v[rows], out.omega[rows] = hand_command(
            np.cos(theta), np.sin(theta), zeta[:, 0], zeta[:, 1], L, g.max_speed, g.max_rot_speed
        )
        out.next.write("hvel", rows, zeta)
