"""Codes 1-3: consensus on the virtual centre, then hand-point formation tracking.

Every robot keeps its own estimate ξ_i = (x, y, θ) (m, m, rad) of the virtual centre (the
coordination variable of Ren & Sorensen 2008). Leaders copy the planner; followers agree with
their neighbours (control-laws §2.1.2), ⊖ the difference with the θ part wrapped:

- code 1, simple follower (P-like):   ξ_i += (Tγ/η_i) Σ_j a_ij (ξ_j ⊖ ξ_i)
- code 2, intelligent follower (PD-like): also the neighbours' last change,
  ξ_i += (1/η_i) Σ_j a_ij [β (ξ_j ⊖ ξ_j⁻) + Tγ (ξ_j ⊖ ξ_i)]
- code 3, leader: ξ_i = ξ^r.

η_i counts the neighbours with an estimate. A robot's first estimate is the mean of its
neighbours'; a follower with no informed neighbour yet has none and stays still. Each robot
then drives its hand point to its slot r_i = ξ_xy + R(ξ_θ) δ_i on the fixed circle, with the
estimate's own rate as feed-forward (§2.1.5).
"""

from __future__ import annotations

import numpy as np

from controllers.angles import wrap_angle
from controllers.base import ControllerFamily, TickInput, TickOutput, at, finite_rows
from controllers.formation import circle_offsets
from controllers.handpoint import hand_command


def consensus_update(inp: TickInput, rows: np.ndarray, beta: float | None) -> np.ndarray:
    """The next VC estimates (len(rows), 3) of `rows`: P-like (beta None) or PD-like."""
    g, links = inp.gains, inp.topology
    xi, own = inp.delivered["vc"], inp.prev["vc"]
    total, count = links.heard(xi)  # Σ_j a_ij ξ_j and η_i over the neighbours with one
    pull = total - count[:, None] * own  # Σ_j a_ij (ξ_j − ξ_i) ...
    pull[:, 2] = links.angle_sum(xi[:, 2], own[:, 2])  # ... with θ_j − θ_i wrapped
    step = (g.T * g.gamma) * pull
    if beta is not None:
        change = xi - inp.delivered["vc_prev"]  # ξ_j ⊖ ξ_j⁻, 0 where unknown
        change[:, 2] = wrap_angle(change[:, 2])
        step += beta * links.sum(np.where(np.isnan(change), 0.0, change))
    new = own + step / np.maximum(count, 1.0)[:, None]
    if not np.isfinite(own).all():  # no estimate yet: the neighbours' mean
        first = ~finite_rows(own) & (count > 0)
        new = np.where(first[:, None], total / np.maximum(count, 1.0)[:, None], new)
    if not count.all():  # hearing nobody with an estimate: keep its own
        new = np.where((count == 0)[:, None], own, new)
    return at(new, rows)


def track_slots(
    inp: TickInput, out: TickOutput, rows: np.ndarray, vc_new: np.ndarray, delta: np.ndarray
) -> None:
    """Drive the hand points of `rows` to their slots about their own new VC estimate.

    Slot r = ξ_xy + R(ξ_θ) δ; feed-forward ṙ = Δξ_xy/T + (Δξ_θ/T) J R(ξ_θ) δ from the
    estimate's change over the tick (none on its first tick); u = ṙ − k_f (h − r) (m/s).
    Rows without an estimate or a slot (δ NaN) stay idle.
    """
    g = inp.gains
    if not (np.isfinite(vc_new).all() and np.isfinite(delta).all()):
        ready = finite_rows(vc_new) & finite_rows(delta)
        rows, vc_new, delta = rows[ready], vc_new[ready], delta[ready]
    x, y, th = vc_new.T
    c, s = np.cos(th), np.sin(th)
    dx, dy = delta.T
    rx, ry = c * dx - s * dy, s * dx + c * dy  # R(θ) δ
    tx, ty = x + rx, y + ry
    rate = vc_new - at(inp.prev["vc"], rows)
    rate[:, 2] = wrap_angle(rate[:, 2])
    rate /= g.T
    rate = np.where(np.isnan(rate), 0.0, rate)  # no rate on an estimate's first tick
    vx, vy, w = rate.T
    hx, hy = at(inp.hand, rows).T
    ux = vx - w * ry - g.k_track * (hx - tx)  # J R δ = (−ry, rx)
    uy = vy + w * rx - g.k_track * (hy - ty)
    heading = at(inp.pose, rows)[:, 2]
    command = hand_command(
        np.cos(heading), np.sin(heading), ux, uy, g.hand_distance, g.max_speed, g.max_rot_speed
    )
    out.drive(rows, command, np.column_stack((tx, ty)))


class ConsensusFamily(ControllerFamily):
    """Codes 1 (simple follower), 2 (intelligent follower) and 3 (leader)."""

    codes = frozenset({1, 2, 3})

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        codes = at(inp.codes, rows)
        vc_new = np.full((len(rows), 3), np.nan)
        for code, beta in ((1, None), (2, float(inp.gains.extra.get("beta", 1.0)))):
            mine = codes == code
            if mine.any():
                vc_new = np.where(mine[:, None], consensus_update(inp, rows, beta), vc_new)
        lead = codes == 3
        if lead.any():
            vc_new = np.where(lead[:, None], inp.reference(rows[lead]).vc, vc_new)
        delta = at(circle_offsets(inp.codes != 0, inp.gains.formation_radius), rows)
        track_slots(inp, out, rows, vc_new, delta)
        out.next.write("vc_prev", rows, at(inp.prev["vc"], rows))
        out.next.write("vc", rows, vc_new)
