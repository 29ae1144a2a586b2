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

from dataclasses import dataclass

import numpy as np

from controllers.base import (
    ControllerFamily,
    FieldSpec,
    Index,
    PlanCache,
    Reference,
    TickInput,
    TickOutput,
    all_finite,
    all_true,
    as_index,
    wrap_angle,
)
from controllers.consensus import Slots, consensus_update, track_slots
from controllers.formation import circle_offsets

VARIANT = {5: 1, 6: 1, 7: 1, 8: 2, 9: 2, 10: 3, 11: 3}
LEADERS = frozenset({7, 9, 11})


@dataclass(frozen=True)
class _Plan:
    """Where each variant's robots and leaders sit among the family's rows, while the rows,
    codes, mode and radius hold. Positions are among the rows (EVERY: all of them; None:
    none), robots are team indices."""

    index: Index
    """The rows."""
    lead: Index | None
    """Leaders (codes 7, 9, 11) ..."""
    follow: Index | None
    """... and the others."""
    leader_robots: Index | None
    follower_robots: Index | None
    v1: Index | None
    """Variant 1 (codes 5-7), its leaders l1; likewise variants 2 and 3, f2 the followers."""
    l1: Index | None
    v2: Index | None
    l2: Index | None
    f2: Index | None
    v2_robots: Index | None
    v3: Index | None
    l3: Index | None
    v3_robots: Index | None
    slots: Slots | None
    """Circle slots of the rows (formation mode only)."""


def _build_plan(rows: np.ndarray, inp: TickInput, formation: bool) -> _Plan:
    """The plan of `rows` (built once while the key of `AttitudeFamily.step` holds)."""
    n, codes = len(rows), inp.codes[rows]
    lead = np.isin(codes, tuple(LEADERS))
    variant = np.array([VARIANT[int(c)] for c in codes], dtype=int).reshape(-1)

    def at(mask: np.ndarray) -> Index | None:
        return as_index(np.flatnonzero(mask), n) if mask.any() else None

    def robots(mask: np.ndarray) -> Index | None:
        return as_index(rows[mask], inp.n) if mask.any() else None

    v1, v2, v3 = (variant == 1), (variant == 2), (variant == 3)
    slots = None
    if formation:
        slots = Slots.of(circle_offsets(inp.codes != 0, inp.gains.formation_radius)[rows])
    return _Plan(
        as_index(rows, inp.n),
        at(lead),
        at(~lead),
        robots(lead),
        robots(~lead),
        at(v1),
        at(v1 & lead),
        at(v2),
        at(v2 & lead),
        at(v2 & ~lead),
        robots(v2),
        at(v3),
        at(v3 & lead),
        robots(v3),
        slots,
    )


@dataclass(frozen=True)
class _Gains:
    """The family's gains from `Gains.extra` (module docstring)."""

    gamma: float
    k: float
    kp: float
    kd: float

    @classmethod
    def of(cls, extra: dict) -> _Gains:
        return cls(
            float(extra.get("attitude_gamma", 1.0)),
            float(extra.get("attitude_k", 1.0)),
            float(extra.get("attitude_kp", 0.5)),
            float(extra.get("attitude_kd", 1.0)),
        )


def _zero_nan(x: np.ndarray) -> np.ndarray:
    """`np.nan_to_num(x)`, but `x` itself when every value is finite (the usual case, and
    nan_to_num costs several numpy calls). Not to be written into."""
    return x if all_finite(x) else np.nan_to_num(x)


def _angle_sums(
    inp: TickInput, rows: Index, theta: np.ndarray, own: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Σ_j a_ij wrap(θ_j − θ_i) and the number of neighbours j with a finite θ_j, for
    `rows` (own: their θ_i), summed over the delivered messages."""
    if all_finite(theta):
        return inp.neighbour_angle_sum(rows, theta, own, True), inp.topology.degree[rows]
    count = inp.neighbour_sum_of(rows, np.isfinite(theta).astype(float))
    return inp.neighbour_angle_sum(rows, theta, own), count


class AttitudeFamily(ControllerFamily):
    codes = frozenset(VARIANT)
    fields = {
        "att_est": FieldSpec(()),
        "att_est_prev": FieldSpec(()),
        "att_rate": FieldSpec(()),
    }

    def __init__(self) -> None:
        self._plans: PlanCache[_Plan] = PlanCache()

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        """φ̇ of every row by its variant (each writes its rows of `rate`), then the robot
        turns in place or the formation turns. Neighbours' sums over the delivered messages
        (`TickInput`), row groups from the plan: nothing is sliced or gathered per tick that
        holds for the stage."""
        g = inp.gains
        mode = str(g.extra.get("attitude_target", "robot"))
        if mode not in ("robot", "formation"):
            raise ValueError(f"attitude_target must be 'robot' or 'formation', not {mode!r}")
        formation = mode == "formation"
        key = (rows.tobytes(), inp.codes.tobytes(), formation, g.formation_radius)
        plan = self._plans.get(key, lambda: _build_plan(rows, inp, formation))
        ref = inp.reference(plan.leader_robots) if plan.lead is not None else None
        gains = _Gains.of(g.extra)
        phi_all, phi_own = _attitudes(inp, plan, ref, formation)
        sums = None  # Σ_j a_ij wrap(φ_j − φ_i) and the count, for variants 1 and 3
        if plan.v1 is not None or plan.v3 is not None:
            sums = _angle_sums(inp, plan.index, phi_all, phi_own)

        rate = np.zeros(len(phi_own))
        if plan.v1 is not None:
            _simple_rate(plan, ref, gains, phi_own, sums, rate)
        est_new = None
        if plan.v2 is not None:
            est_new = _estimator_rate(inp, out, plan, ref, gains, phi_own, rate)
        if plan.v3 is not None:
            rates = _heard_rates(inp, formation)
            _second_order_rate(inp, out, plan, ref, gains, (phi_all, phi_own, rates), sums, rate)

        if not formation:
            out.v[plan.index] = 0.0
            out.omega[plan.index] = np.clip(rate, -g.max_rot_speed, g.max_rot_speed)
            return
        _turn_formation(inp, out, plan, ref, phi_own + g.T * rate, est_new)


def _attitudes(
    inp: TickInput, plan: _Plan, ref: Reference | None, formation: bool
) -> tuple[np.ndarray, np.ndarray]:
    """φ_j as the neighbours published it (N,) and the rows' own φ_i.

    Robot mode: the robot's heading (its own from this tick's odometry, its neighbours'
    as published). Formation mode: the VC estimate's heading; a robot without one starts
    from its own heading (a leader from the planner's)."""
    heard = inp.delivered
    r = plan.index
    if not formation:
        return heard["pose"][:, 2], inp.pose[r, 2]
    phi_all = heard["vc"][:, 2]
    phi_own = inp.prev["vc"][r, 2].copy()  # own memory: never delayed
    if not all_finite(phi_own):
        unknown = ~np.isfinite(phi_own)
        phi_own[unknown] = inp.pose[r, 2][unknown]
        if ref is not None:  # only the leaders may read the planner
            lead = np.zeros(len(phi_own), dtype=bool)
            lead[plan.lead] = True
            phi_own[unknown & lead] = float(ref.vc[2])
    return phi_all, phi_own


def _heard_rates(inp: TickInput, formation: bool) -> np.ndarray:
    """The rates w_j the neighbours published (N,) for variant 3: att_rate, or else (robot
    mode) the measured ω, (formation mode) 0."""
    rates = inp.delivered["att_rate"]
    if formation or all_finite(rates):
        return _zero_nan(rates)
    miss = ~np.isfinite(rates)
    rates = rates.copy()
    rates[miss] = inp.delivered["velocity"][miss, 1]
    return rates


def _simple_rate(
    plan: _Plan,
    ref: Reference | None,
    gains: _Gains,
    phi_own: np.ndarray,
    sums: tuple[np.ndarray, np.ndarray],
    rate: np.ndarray,
) -> None:
    """Variant 1 (codes 5-7): the P-like rate; leaders add the planner's rate and pull."""
    v1 = plan.v1
    angle_sum, count = sums
    if all_true(count[v1] > 0):
        rate[v1] = gains.gamma * angle_sum[v1] / count[v1]
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            consensus = np.where(count > 0, gains.gamma * angle_sum / count, 0.0)
        rate[v1] = consensus[v1]
    if plan.l1 is not None:
        th_c = float(ref.vc[2])
        rate[plan.l1] += float(ref.vc_rate[2]) + gains.k * wrap_angle(th_c - phi_own[plan.l1])


def _estimator_rate(
    inp: TickInput,
    out: TickOutput,
    plan: _Plan,
    ref: Reference | None,
    gains: _Gains,
    phi_own: np.ndarray,
    rate: np.ndarray,
) -> np.ndarray:
    """Variant 2 (codes 8-9): the PD-like estimate of the leader's heading, tracked. Returns
    the new estimates of the rows (NaN where none)."""
    g = inp.gains
    est_all = inp.delivered["att_est"]  # the neighbours' estimates
    est_own = inp.prev["att_est"][plan.index]  # own memory
    est_new = est_own.copy()
    if plan.l2 is not None:
        est_new[plan.l2] = float(ref.vc[2])
    if plan.f2 is not None:
        es, ec = _angle_sums(inp, plan.index, est_all, _zero_nan(est_own))
        change = wrap_angle(_zero_nan(est_all - inp.delivered["att_est_prev"]))
        if not all_finite(est_all):
            change = np.where(np.isfinite(est_all), change, 0.0)
        cs = inp.neighbour_sum_of(plan.index, change)
        f2 = plan.f2
        informed = ec[f2] > 0
        own = est_own[f2]
        if all_true(informed) and all_finite(own):
            est_new[f2] = own + (cs[f2] + g.T * gains.gamma * es[f2]) / ec[f2]
        else:
            is_f2 = np.zeros(len(est_own), dtype=bool)
            is_f2[f2] = True
            fresh = is_f2 & ~np.isfinite(est_own) & (ec > 0)
            upd = is_f2 & np.isfinite(est_own) & (ec > 0)
            # A first estimate: the neighbours' mean (es is relative to 0 there).
            est_new[fresh] = wrap_angle(es[fresh] / ec[fresh])
            est_new[upd] = est_own[upd] + (cs[upd] + g.T * gains.gamma * es[upd]) / ec[upd]
    v2 = plan.v2
    new, old = est_new[v2], est_own[v2]
    if all_finite(new) and all_finite(old):
        rate[v2] = wrap_angle(new - old) / g.T + gains.k * wrap_angle(new - phi_own[v2])
    else:
        step = np.where(
            np.isfinite(est_own), wrap_angle(np.nan_to_num(est_new - est_own)) / g.T, 0.0
        )
        known = np.zeros(len(est_own), dtype=bool)
        known[v2] = np.isfinite(new)
        rate[known] = step[known] + gains.k * wrap_angle(est_new[known] - phi_own[known])
    out.next.set_rows("att_est_prev", plan.v2_robots, old)
    out.next.set_rows("att_est", plan.v2_robots, new)
    return est_new


def _second_order_rate(
    inp: TickInput,
    out: TickOutput,
    plan: _Plan,
    ref: Reference | None,
    gains: _Gains,
    heard: tuple[np.ndarray, np.ndarray, np.ndarray],
    sums: tuple[np.ndarray, np.ndarray],
    rate: np.ndarray,
) -> None:
    """Variant 3 (codes 10-11): the rate state w driven by the heading and rate differences.

    `heard`: φ_j (N,), the rows' φ_i and the rates w_j (N,); a neighbour counts where both
    its φ_j and w_j are finite. `sums`: the angle sums and counts over the finite φ_j,
    which are those when every rate is finite (always, but for an inf measured rate)."""
    g = inp.gains
    phi_all, phi_own, rate_all = heard
    w_own = inp.prev["att_rate"][plan.index]
    if not all_finite(w_own):
        w_own = np.where(np.isfinite(w_own), w_own, 0.0)
    if not all_finite(rate_all):
        ok = np.isfinite(phi_all) & np.isfinite(rate_all)
        sums = _angle_sums(inp, plan.index, np.where(ok, phi_all, np.nan), phi_own)
        rate_all = np.where(ok, rate_all, 0.0)
    elif not all_finite(phi_all):
        rate_all = np.where(np.isfinite(phi_all), rate_all, 0.0)
    es, ec = sums
    ws = inp.neighbour_sum_of(plan.index, rate_all)
    tau = gains.kp * es - gains.kd * (ec * w_own - ws)
    if plan.l3 is not None:
        l3, th_c = plan.l3, float(ref.vc[2])
        tau[l3] += -gains.kp * wrap_angle(phi_own[l3] - th_c) - gains.kd * (
            w_own[l3] - float(ref.vc_rate[2])
        )
    w_new = np.clip(w_own + g.T * tau, -g.max_rot_speed, g.max_rot_speed)
    v3 = plan.v3
    rate[v3] = w_new[v3]
    out.next.set_rows("att_rate", plan.v3_robots, w_new[v3])


def _turn_formation(
    inp: TickInput,
    out: TickOutput,
    plan: _Plan,
    ref: Reference | None,
    heading: np.ndarray,
    est_new: np.ndarray | None,
) -> None:
    """Formation mode: the law turns the VC heading estimate (variant 2: the estimate
    itself); positions as codes 1 / 3; every robot tracks its circle slot."""
    vc_new = np.full((len(heading), 3), np.nan)
    if plan.lead is not None:
        vc_new[plan.lead, :2] = ref.vc[:2]
    if plan.follow is not None:
        vc_new[plan.follow, :2] = consensus_update(inp, plan.follower_robots, None)[:, :2]
    vc_new[:, 2] = heading
    if plan.v2 is not None:
        est = est_new[plan.v2]
        vc_new[plan.v2, 2] = np.where(np.isfinite(est), est, np.nan)
    track_slots(inp, out, plan.index, vc_new, plan.slots)
    out.next.set_rows("vc_prev", plan.index, inp.prev["vc"][plan.index], adopt=True)
    out.next.set_rows("vc", plan.index, vc_new, adopt=True)
