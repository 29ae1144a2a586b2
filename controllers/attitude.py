"""Codes 5-11: attitude consensus, one configurable family (control-laws §2.3).

"Attitude" is a heading φ_i. By default (`extra["attitude_target"] = "robot"`) it is the
robot's own heading θ_i: the robot turns in place (v = 0) with the rate the law gives, and
hears its neighbours' published poses. With `"formation"` it is the heading θ̂_i of the
robot's virtual-centre estimate: the law moves θ̂_i, the position part of the estimate follows
the P-like rule of code 1 (leaders copy the planner), and the robot tracks its slot on the
fixed circle of codes 1-11 — the formation turns about its centre as the headings agree.
θ_c, θ̇_c are the planner's heading and rate (leaders only); every difference is wrapped.

- **5, simple attitude** (leaderless):  φ̇_i = (γ_θ/η_i) Σ_j a_ij wrap(φ_j − φ_i).
- **6/7, attitude 1** (P-like, leader pinned): follower 6 as code 5; leader 7 adds
  θ̇_c + k_G wrap(θ_c − φ_i). Followers lag a turning leader by about hops·θ̇_c/γ_θ.
- **8/9, attitude 2** (estimator): each robot keeps an estimate θ̂_i of the leader's heading,
  the leader (9) θ̂_i = θ_c, followers (8) the PD-like rule of code 2 on θ̂ (β = 1):
  θ̂_i += (1/η_i) Σ_j a_ij [β wrap(θ̂_j − θ̂_j⁻) + Tγ_θ wrap(θ̂_j − θ̂_i)]; then tracks it,
  φ̇_i = wrap(θ̂_i[k+1] − θ̂_i[k])/T + k_G wrap(θ̂_i − φ_i). No lag on a constant turn rate.
- **10/11, attitude 3** (second order, rigid-body style): a rate state w_i,
  w_i += T τ_i, φ̇_i = w_i, with
  τ_i = −Σ_j a_ij [k_θ wrap(φ_i − φ_j) + D (w_i − w_j)] for followers (10), and for the
  leader (11) additionally −k_G wrap(φ_i − θ_c) − D_G (w_i − θ̇_c) (θ̈_c taken as 0).

Gains (`extra`): attitude_gamma γ_θ = 1 s⁻¹, attitude_k k_G = 1 s⁻¹ (variants 1, 2),
attitude_kp k_θ = k_G = 0.5 s⁻², attitude_kd D = D_G = 1 s⁻¹ (variant 3).
"""

from __future__ import annotations

import numpy as np

from controllers.angles import wrap_angle
from controllers.base import (
    ControllerFamily,
    FieldSpec,
    Reference,
    TickInput,
    TickOutput,
    Topology,
)
from controllers.consensus import consensus_update, track_slots
from controllers.formation import circle_offsets

VARIANT = {5: 1, 6: 1, 7: 1, 8: 2, 9: 2, 10: 3, 11: 3}
LEADERS = frozenset({7, 9, 11})


class AttitudeFamily(ControllerFamily):
    codes = frozenset(VARIANT)
    fields = {
        "att_est": FieldSpec(()),
        "att_est_prev": FieldSpec(()),
        "att_rate": FieldSpec(()),
    }

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        """φ̇ of every row by its variant, then the robot turns in place (robot mode) or
        its virtual-centre heading turns and it tracks its circle slot (formation mode)."""
        g, ex = inp.gains, inp.gains.extra
        mode = str(ex.get("attitude_target", "robot"))
        if mode not in ("robot", "formation"):
            raise ValueError(f"attitude_target must be 'robot' or 'formation', not {mode!r}")
        formation = mode == "formation"
        codes = inp.codes[rows]
        lead = np.isin(codes, tuple(LEADERS))
        variant = np.array([VARIANT[int(c)] for c in codes], dtype=int)
        ref = inp.reference(rows[lead]) if lead.any() else None
        phi, own = _attitudes(inp, rows, lead, ref, formation)
        rate = np.zeros(len(rows))
        v1, v2, v3 = variant == 1, variant == 2, variant == 3
        if v1.any():
            rate[v1] = _simple_rate(inp, rows, ex, phi, own, lead, ref)[v1]
        est_new = np.full(len(rows), np.nan)
        if v2.any():
            est, rate_v2 = _estimator(inp, rows, ex, own, lead, ref)
            est_new[v2], rate[v2] = est[v2], rate_v2[v2]
            out.next.write("att_est_prev", rows[v2], inp.prev["att_est"][rows[v2]])
            out.next.write("att_est", rows[v2], est_new[v2])
        if v3.any():
            w_new = _second_order(inp, rows, ex, phi, own, lead, ref, formation)
            rate[v3] = w_new[v3]
            out.next.write("att_rate", rows[v3], w_new[v3])
        if not formation:
            out.v[rows] = 0.0
            out.omega[rows] = np.clip(rate, -g.max_rot_speed, g.max_rot_speed)
            return
        vc_new = np.full((len(rows), 3), np.nan)
        if lead.any():
            vc_new[lead, :2] = ref.vc[:2]
        if (~lead).any():
            vc_new[~lead, :2] = consensus_update(inp, rows[~lead], None)[:, :2]
        vc_new[:, 2] = own + g.T * rate
        vc_new[v2, 2] = est_new[v2]  # variant 2 turns the formation onto its estimate
        delta = circle_offsets(inp.codes != 0, g.formation_radius)[rows]
        track_slots(inp, out, rows, vc_new, delta)
        out.next.write("vc_prev", rows, inp.prev["vc"][rows])
        out.next.write("vc", rows, vc_new)


def _attitudes(
    inp: TickInput, rows: np.ndarray, lead: np.ndarray, ref: Reference | None, formation: bool
) -> tuple[np.ndarray, np.ndarray]:
    """φ_j as published (N,) and the rows' own φ_i (rad).

    Robot mode: the robots' headings (its own from this tick's odometry). Formation mode:
    the VC estimates' headings; a robot without one starts from its own heading, a leader
    from the planner's."""
    if not formation:
        return inp.delivered["pose"][:, 2], inp.pose[rows, 2]
    own = inp.prev["vc"][rows, 2].copy()
    unknown = ~np.isfinite(own)
    own[unknown] = inp.pose[rows, 2][unknown]
    if ref is not None:
        own[unknown & lead] = float(ref.vc[2])
    return inp.delivered["vc"][:, 2], own


def _full(inp: TickInput, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The rows' values as an (N,) array (0 elsewhere), for sums over the edges."""
    full = np.zeros(inp.n)
    full[rows] = values
    return full


def _angle_sums(
    links: Topology, theta: np.ndarray, own: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Σ_j a_ij wrap(θ_j − θ_i) and the number of neighbours j with a finite θ_j (N,)."""
    return links.angle_sum(theta, own), links.A @ np.isfinite(theta).astype(float)


def _simple_rate(inp, rows, ex, phi, own, lead, ref) -> np.ndarray:
    """Variant 1 (codes 5-7): φ̇_i = (γ_θ/η_i) Σ_j a_ij wrap(φ_j − φ_i); leaders (7) add
    θ̇_c + k_G wrap(θ_c − φ_i). Per row (rad/s)."""
    total, count = _angle_sums(inp.topology, phi, _full(inp, rows, own))
    total, count = total[rows], count[rows]
    gamma, k = float(ex.get("attitude_gamma", 1.0)), float(ex.get("attitude_k", 1.0))
    rate = np.where(count > 0, gamma * total / np.maximum(count, 1.0), 0.0)
    if ref is not None:
        rate[lead] += float(ref.vc_rate[2]) + k * wrap_angle(float(ref.vc[2]) - own[lead])
    return rate


def _estimator(inp, rows, ex, phi_own, lead, ref) -> tuple[np.ndarray, np.ndarray]:
    """Variant 2 (codes 8-9): the estimate θ̂_i of the leader's heading (leaders: θ_c;
    followers: the PD-like rule, β = 1) and the rate that tracks it,
    φ̇_i = wrap(θ̂_i[k+1] − θ̂_i[k])/T + k_G wrap(θ̂_i[k+1] − φ_i). Per row (rad, rad/s)."""
    g = inp.gains
    gamma, k = float(ex.get("attitude_gamma", 1.0)), float(ex.get("attitude_k", 1.0))
    est = inp.delivered["att_est"]
    own = inp.prev["att_est"][rows]
    known = np.isfinite(own)
    pull, count = _angle_sums(inp.topology, est, _full(inp, rows, np.where(known, own, 0.0)))
    change = wrap_angle(np.where(np.isfinite(est), est - inp.delivered["att_est_prev"], 0.0))
    change = inp.topology.sum(np.nan_to_num(change))
    pull, count, change = pull[rows], count[rows], change[rows]
    new = own.copy()
    heard = count > 0
    upd = heard & known & ~lead
    new[upd] = own[upd] + (change[upd] + g.T * gamma * pull[upd]) / count[upd]
    first = heard & ~known & ~lead  # a first estimate: the neighbours' mean
    new[first] = wrap_angle(pull[first] / count[first])
    if ref is not None:
        new[lead] = float(ref.vc[2])
    rate = np.zeros(len(rows))
    ok = np.isfinite(new)
    step = np.where(known, wrap_angle(np.where(known, new - own, 0.0)) / g.T, 0.0)
    rate[ok] = step[ok] + k * wrap_angle(new[ok] - phi_own[ok])
    return new, rate


def _second_order(inp, rows, ex, phi, own, lead, ref, formation) -> np.ndarray:
    """Variant 3 (codes 10-11): the rate state w_i += T τ_i, clipped to the turn limit, with
    τ_i = −Σ_j a_ij [k_θ wrap(φ_i − φ_j) + D (w_i − w_j)], leaders (11) adding
    −k_G wrap(φ_i − θ_c) − D_G (w_i − θ̇_c). Neighbours that publish no w are heard
    through their measured ω (robot mode) or as 0 (formation mode). Per row (rad/s)."""
    g = inp.gains
    kp, kd = float(ex.get("attitude_kp", 0.5)), float(ex.get("attitude_kd", 1.0))
    w = inp.delivered["att_rate"]
    if formation:
        w = np.nan_to_num(w)
    else:
        w = np.where(np.isfinite(w), w, inp.delivered["velocity"][:, 1])
    ok = np.isfinite(phi) & np.isfinite(w)
    pull, count = _angle_sums(inp.topology, np.where(ok, phi, np.nan), _full(inp, rows, own))
    w_sum = inp.topology.sum(np.where(ok, w, 0.0))
    w_own = np.nan_to_num(inp.prev["att_rate"][rows])
    tau = kp * pull[rows] - kd * (count[rows] * w_own - w_sum[rows])
    if ref is not None:
        tau[lead] += -kp * wrap_angle(own[lead] - float(ref.vc[2])) - kd * (
            w_own[lead] - float(ref.vc_rate[2])
        )
    return np.clip(w_own + g.T * tau, -g.max_rot_speed, g.max_rot_speed)
