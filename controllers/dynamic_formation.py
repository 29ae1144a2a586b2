"""Codes 12-14: the dynamic formation of thesis chapter 3.

Each tick, for every robot running a code in 12-14:

1. **Existence** (`controllers.existence`): update the confidence array from the neighbours'
   arrays, the membership with hysteresis, and from it the team count (published as `team`)
   and the robot's rank by robot ID among the robots it believes present.
2. **Coordination variable**: the virtual centre ξ = (x, y, θ) and the shape
   σ = (a, b, poe, shift). Leaders (14) copy the planner (whose rate limiter already bounds
   da/dt, db/dt, dshift/dt). Simple followers (12) run the P-like rule and intelligent
   followers (13) the PD-like rule of codes 1/2 on both (control-laws §2.1.2, β below):

       σ_i += (Tγ/η_i) Σ_j a_ij (σ_j − σ_i)                                (12)
       σ_i += (1/η_i) Σ_j a_ij [β (σ_j − σ_j⁻) + Tγ (σ_j − σ_i)]          (13)

   Thesis eq. 3.6 (σ_i += mean of the neighbours' last change) is the β-term alone: it
   follows changes but never removes a difference in the starting values, so the Tγ term
   is added. poe is estimated as a real number and rounded when used.
3. **Placement**: the slot of rank r among n believed present, from
   `ellipse_slots(a, b, round(poe), n, shift)` (exact equal arc length), rotated by θ and
   translated to (x, y).
4. **Tracking** of the slot by the hand point, with the slot's own change as feed-forward
   (it includes the shape's rate of change):  u = (r[k] − r[k−1])/T − k_f (h − r[k]); the
   feed-forward is dropped on the tick a slot jumps (a new rank, poe or team size).

Gains: `gamma` (13), `extra["df_gamma_simple"]` (γ of 12, default 0.8/T = 8 s⁻¹: the P-like
lag of a ramp at rate v is (hop-dependent factor)·v/γ, 4v/γ two hops round the fig. 3.7 ring;
I − Tγ D⁻¹L has its eigenvalues in [1 − 2Tγ, 1] on undirected graphs and inside the unit
disc for Tγ < 1 on any graph, so Tγ = 0.8 is stable everywhere, alternating modes decaying
by 0.6 per tick), `k_track`, `extra["df_beta"]` (PD weight β, default 1 − Tγ: the faithful
β = 1 diverges on the undirected graphs that existence needs, control-laws §2.1.4) and
`extra["existence_epsilon"/"existence_upper"/"existence_lower"]`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from controllers.base import (
    EVERY,
    ControllerFamily,
    FieldSpec,
    Index,
    PlanCache,
    TickInput,
    TickOutput,
    all_finite,
    all_true,
    as_index,
    finite_rows,
)
from controllers.consensus import consensus_update, ready_rows
from controllers.ellipse import ellipse_slots
from controllers.existence import EPSILON, LOWER, UPPER, existence_step, rank_and_count
from controllers.handpoint import hand_command, rotate

SIMPLE_TGAMMA = 0.8
"""Default Tγ of the simple follower (code 12): `extra["df_gamma_simple"]` = γ overrides."""


@lru_cache(maxsize=4096)
def _slot_table(
    a: float, b: float, poe: int, n: int, shift: float
) -> tuple[tuple[float, ...], ...]:
    """`ellipse_slots` as Python floats: the family picks one slot per robot in a Python
    loop, where a tuple is cheaper to index than an array."""
    return tuple(map(tuple, ellipse_slots(a, b, poe, n, shift).tolist()))


def _change_sum(inp: TickInput, name: str, prev_name: str) -> np.ndarray:
    """Σ_j a_ij (x_j − x_j⁻) of field `name` over the neighbours whose change is known (the
    PD-like term), for every robot, once a tick."""

    def compute() -> np.ndarray:
        change = inp.delivered[name] - inp.delivered[prev_name]
        if not all_finite(change):
            change = np.where(finite_rows(change)[:, None], change, 0.0)
        return inp.neighbour_sum_of(EVERY, change)

    return inp.once(("dynamic_formation", "change", name), compute)


def vector_consensus(
    inp: TickInput, rows: Index, name: str, prev_name: str, beta: float | None
) -> np.ndarray:
    """P-like (beta None) or PD-like consensus on a plain vector field, for `rows` (robot
    indices, an index array or a slice). A robot's first value is the mean of its informed
    neighbours'; a robot that hears nobody informed keeps its own."""
    g = inp.gains
    own = inp.prev[name][rows]
    heard = inp.heard(name)
    total, count = heard.total[rows], heard.count[rows]
    informed = count > 0
    if all_true(informed) and all_finite(own):  # the usual case: every row updates
        step = (total - count[:, None] * own) * (g.T * g.gamma)
        if beta is not None:
            step += beta * _change_sum(inp, name, prev_name)[rows]
        return own + step / count[:, None]
    new = own.copy()
    fresh = informed & ~np.isfinite(own).all(axis=1)
    new[fresh] = total[fresh] / count[fresh, None]
    upd = informed & ~fresh
    if upd.any():
        step = (total[upd] - count[upd, None] * own[upd]) * (g.T * g.gamma)
        if beta is not None:
            step += beta * _change_sum(inp, name, prev_name)[rows][upd]
        new[upd] = own[upd] + step / count[upd, None]
    return new


@dataclass(frozen=True)
class _Plan:
    """What the family knows of its rows while they and the codes hold."""

    index: Index
    """The family's rows (EVERY when all robots, a slice when contiguous)."""
    leaders: tuple[Index, Index] | None
    """(positions among the rows, robots) of the leaders (code 14); None: no leader."""
    followers: tuple[tuple[int, Index, Index], ...]
    """(code, positions, robots) of the simple (12) and intelligent (13) followers."""
    complete: bool
    """Every row has a code of the family (always so when the runner calls)."""


def _build_plan(rows: np.ndarray, inp: TickInput) -> _Plan:
    """The plan of `rows` (built once while they and the codes hold)."""
    codes = inp.codes[rows]
    groups = {}
    for code in (14, 12, 13):
        pos = np.flatnonzero(codes == code)
        if pos.size:
            groups[code] = (as_index(pos, len(rows)), as_index(rows[pos], inp.n))
    followers = tuple((code, *groups[code]) for code in (12, 13) if code in groups)
    complete = bool(np.isin(codes, (12, 13, 14)).all())
    return _Plan(as_index(rows, inp.n), groups.get(14), followers, complete)


class DynamicFormationFamily(ControllerFamily):
    """Codes 12 (simple follower), 13 (intelligent follower), 14 (leader)."""

    codes = frozenset({12, 13, 14})
    fields = {
        "conf": FieldSpec(("N",), np.nan),
        "member": FieldSpec(("N",), 0.0),
        "shape": FieldSpec((4,)),
        "shape_prev": FieldSpec((4,)),
        "slot": FieldSpec((2,)),
    }

    def __init__(self) -> None:
        self._plans: PlanCache[_Plan] = PlanCache()

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        key = (rows.tobytes(), inp.codes.tobytes())
        plan = self._plans.get(key, lambda: _build_plan(rows, inp))
        rank, count = _existence(inp, out, rows, plan.index)
        vc_new, shape_new = _coordination(inp, plan, len(rows))
        # Last tick's (published) and this tick's (made here, only read below): no copies.
        out.next.set_rows("vc_prev", plan.index, inp.prev["vc"][plan.index], adopt=True)
        out.next.set_rows("vc", plan.index, vc_new, adopt=True)
        out.next.set_rows("shape_prev", plan.index, inp.prev["shape"][plan.index], adopt=True)
        out.next.set_rows("shape", plan.index, shape_new, adopt=True)
        _track(inp, out, plan.index, vc_new, _slot_offsets(shape_new, rank, count))


def _existence(
    inp: TickInput, out: TickOutput, rows: np.ndarray, index: Index
) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: confidences and membership of the rows, published with the team count; each
    row's rank and count."""
    ex = inp.gains.extra
    conf, member = existence_step(
        inp.topology,
        rows,
        inp.delivered["conf"],  # only the neighbours' rows are read
        inp.prev["member"],  # the robot's own rows
        float(ex.get("existence_epsilon", EPSILON)),
        float(ex.get("existence_upper", UPPER)),
        float(ex.get("existence_lower", LOWER)),
    )
    rank, count = rank_and_count(member, rows)
    out.next.set_rows("conf", index, conf)
    out.next.set_rows("member", index, member)
    out.next.set_rows("team", index, count)
    return rank, count


def _coordination(inp: TickInput, plan: _Plan, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: the new virtual centre (n, 3) and shape (n, 4) estimates of the n rows."""
    g = inp.gains
    ex = g.extra
    vc_new, shape_new = np.empty((n, 3)), np.empty((n, 4))
    if not plan.complete:
        vc_new.fill(np.nan)
        shape_new.fill(np.nan)
    if plan.leaders is not None:
        pos, robots = plan.leaders
        ref = inp.reference(robots)
        vc_new[pos] = ref.vc
        shape_new[pos] = ref.shape
    # Existence needs undirected links, and the faithful PD-like rule (β = 1) is unstable
    # on undirected graphs (control-laws §2.1.4): the damped β = 1 − Tγ is the default.
    beta = float(ex.get("df_beta", max(0.0, 1.0 - g.T * g.gamma)))
    for code, pos, robots in plan.followers:
        if code == 12:
            # The P-like rule lags a ramp by ∝ 1/γ; it is a strictly convex combination,
            # stable on every graph, for Tγ < 1 (worst mode 1 − 2Tγ, bipartite), so it runs
            # at Tγ = 0.8: this tick with code 12's γ, sharing its per-tick sums.
            gamma12 = float(ex.get("df_gamma_simple", SIMPLE_TGAMMA / g.T))
            cin, b = inp.with_gains(replace(g, gamma=gamma12)), None
        else:
            cin, b = inp, beta
        vc_new[pos] = consensus_update(cin, robots, b)
        shape_new[pos] = vector_consensus(cin, robots, "shape", "shape_prev", b)
    return vc_new, shape_new


def _slot_offsets(shape: np.ndarray, rank: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Step 3: each row's slot about its estimate, rank r of count n on the ellipse of its
    own shape estimate (NaN while it has none). One Python loop over floats: the estimates
    differ robot by robot, so every robot looks up its own ellipse (cached)."""
    nan = (np.nan, np.nan)
    slots = [
        _slot_table(abs(a), abs(b), round(poe), n, shift)[r] if ok else nan
        for (a, b, poe, shift), r, n, ok in zip(
            shape.tolist(), rank.tolist(), count.tolist(), finite_rows(shape).tolist(), strict=True
        )
    ]
    return np.array(slots, dtype=float).reshape(-1, 2)


def _track(
    inp: TickInput, out: TickOutput, index: Index, vc_new: np.ndarray, offsets: np.ndarray
) -> None:
    """Step 4: drive each hand point to its slot, the slot's change as feed-forward (none
    on the tick it jumps)."""
    g = inp.gains
    found = ready_rows(inp.n, index, vc_new, offsets)
    if found is None:
        return
    ready, rr = found
    vc, offsets = vc_new[ready], offsets[ready]
    target = vc[:, :2] + rotate(offsets, vc[:, 2])
    ff = (target - inp.prev["slot"][rr]) / g.T
    jump = ~np.isfinite(ff).all(axis=1) | (np.hypot(ff[:, 0], ff[:, 1]) > 2.0 * g.max_speed)
    if jump.any():
        ff[jump] = 0.0
    u = ff - g.k_track * (inp.hand[rr] - target)
    c, s = inp.heading
    command = hand_command(
        c[rr], s[rr], u[:, 0], u[:, 1], g.hand_distance, g.max_speed, g.max_rot_speed
    )
    out.drive(rr, command, target)
    out.next.set_rows("slot", rr, target)
