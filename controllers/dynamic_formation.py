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

from dataclasses import replace

import numpy as np

from controllers.base import ControllerFamily, FieldSpec, TickInput, TickOutput, finite_rows
from controllers.consensus import consensus_update
from controllers.ellipse import slots
from controllers.existence import EPSILON, LOWER, UPPER, existence_step, rank_and_count
from controllers.handpoint import hand_command, rotate

SIMPLE_TGAMMA = 0.8
"""Default Tγ of the simple follower (code 12): `extra["df_gamma_simple"]` = γ overrides."""


def vector_consensus(
    inp: TickInput, rows: np.ndarray, name: str, prev_name: str, beta: float | None
) -> np.ndarray:
    """P-like (beta None) or PD-like consensus on a plain vector field for `rows`:
    σ_i += (1/η_i) Σ_j a_ij [β (σ_j − σ_j⁻) + Tγ (σ_j − σ_i)], η_i the neighbours with a
    value. A robot's first value is the mean of its neighbours'; a robot that hears nobody
    with a value keeps its own."""
    g = inp.gains
    own = inp.prev[name][rows]
    total, count = inp.topology.heard(inp.delivered[name])
    total, count = total[rows], count[rows][:, None]
    step = g.T * g.gamma * (total - count * own)
    if beta is not None:
        change = inp.delivered[name] - inp.delivered[prev_name]
        change[~finite_rows(change)] = 0.0
        step += beta * inp.topology.sum(change)[rows]
    new = own + step / np.maximum(count, 1.0)
    first = ~finite_rows(own) & (count[:, 0] > 0)
    new[first] = total[first] / count[first]
    alone = count[:, 0] == 0
    new[alone] = own[alone]
    return new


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
        self._placed: tuple[bytes, np.ndarray] | None = None
        """The last placement: the slots of the last shapes, ranks and counts (they hold
        while no parameter ramps; a placement is the costliest step of the family)."""

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        rank, count = _existence(inp, out, rows)
        vc_new, shape_new = _coordination(inp, rows)
        out.next.write("vc_prev", rows, inp.prev["vc"][rows])
        out.next.write("vc", rows, vc_new)
        out.next.write("shape_prev", rows, inp.prev["shape"][rows])
        out.next.write("shape", rows, shape_new)
        key = shape_new.tobytes() + rank.tobytes() + count.tobytes()
        if self._placed is None or self._placed[0] != key:
            self._placed = (key, _slot_offsets(shape_new, rank, count))
        _track(inp, out, rows, vc_new, self._placed[1])


def _existence(inp: TickInput, out: TickOutput, rows: np.ndarray):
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
    out.next.write("conf", rows, conf)
    out.next.write("member", rows, member)
    out.next.write("team", rows, count)
    return rank, count


def _coordination(inp: TickInput, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: the new virtual centre (n, 3) and shape (n, 4) estimates of the rows."""
    g = inp.gains
    ex = g.extra
    codes = inp.codes[rows]
    vc_new, shape_new = np.full((len(rows), 3), np.nan), np.full((len(rows), 4), np.nan)
    lead = codes == 14
    if lead.any():
        ref = inp.reference(rows[lead])
        vc_new[lead], shape_new[lead] = ref.vc, ref.shape
    # Existence needs undirected links, and the faithful PD-like rule (β = 1) is unstable
    # on undirected graphs (control-laws §2.1.4): the damped β = 1 − Tγ is the default.
    beta = float(ex.get("df_beta", max(0.0, 1.0 - g.T * g.gamma)))
    # The P-like rule lags a ramp by ∝ 1/γ; it is a strictly convex combination, stable
    # on every graph, for Tγ < 1 (worst mode 1 − 2Tγ, bipartite), so code 12 runs at
    # Tγ = 0.8.
    gamma12 = float(ex.get("df_gamma_simple", SIMPLE_TGAMMA / g.T))
    for code, b in ((12, None), (13, beta)):
        mine = codes == code
        if mine.any():
            cin = replace(inp, gains=replace(g, gamma=gamma12)) if code == 12 else inp
            vc_new[mine] = consensus_update(cin, rows[mine], b)
            shape_new[mine] = vector_consensus(cin, rows[mine], "shape", "shape_prev", b)
    return vc_new, shape_new


def _slot_offsets(shape: np.ndarray, rank: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Step 3: each row's slot (m) about its estimate, rank r of count n on the ellipse of
    its own shape estimate (NaN while it has none): all rows in one placement."""
    offsets = np.full((len(shape), 2), np.nan)
    ok = finite_rows(shape)
    if ok.any():
        a, b, poe, shift = shape[ok].T
        offsets[ok] = slots(np.abs(a), np.abs(b), np.round(poe), count[ok], shift, rank[ok])
    return offsets


def _track(inp: TickInput, out: TickOutput, rows, vc_new, offsets) -> None:
    """Step 4: drive each hand point to its slot r, the slot's change as feed-forward
    (dropped on the tick it jumps: a new rank, poe or team size):
    u = (r[k] − r[k−1])/T − k_f (h − r[k]) (m/s)."""
    g = inp.gains
    ready = finite_rows(vc_new) & finite_rows(offsets)
    r, vc, offsets = rows[ready], vc_new[ready], offsets[ready]
    target = vc[:, :2] + rotate(offsets, vc[:, 2])
    ff = (target - inp.prev["slot"][r]) / g.T
    jump = ~finite_rows(ff) | (np.hypot(ff[:, 0], ff[:, 1]) > 2.0 * g.max_speed)
    ff[jump] = 0.0
    u = ff - g.k_track * (inp.hand[r] - target)
    theta = inp.pose[r, 2]
    command = hand_command(
        np.cos(theta), np.sin(theta), u[:, 0], u[:, 1], g.hand_distance, g.max_speed,
        g.max_rot_speed,
    )  # fmt: skip
    out.drive(r, command, target)
    out.next.write("slot", r, target)
