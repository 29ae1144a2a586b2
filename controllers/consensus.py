"""Codes 1-3: consensus on the virtual centre, then hand-point formation tracking.

Every robot keeps its own estimate ξ_i = (x, y, θ) of the virtual centre (the coordination
variable of Ren & Sorensen 2008). Leaders copy the planner; followers agree with their
neighbours (control-laws §2.1.2):

- code 1, simple follower (P-like):  ξ_i += (Tγ/η_i) Σ_j a_ij (ξ_j ⊖ ξ_i)
- code 2, intelligent follower (PD-like): also adds the neighbours' last change,
  ξ_i += (1/η_i) Σ_j a_ij [β (ξ_j ⊖ ξ_j⁻) + Tγ (ξ_j ⊖ ξ_i)]
- code 3, leader: ξ_i = ξ^r.

Each robot then drives its hand point to its slot r_i = ξ_xy + R(ξ_θ) δ_i with the estimate's
own rate as feed-forward (§2.1.5). A follower with no informed neighbour yet stays still.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from controllers.base import (
    EVERY,
    ControllerFamily,
    Index,
    TickInput,
    TickOutput,
    all_finite,
    all_true,
    as_index,
    finite_rows,
    where_all,
    wrap_angle,
)
from controllers.formation import circle_offsets
from controllers.handpoint import hand_command


def masked_neighbour_stats(inp: TickInput, rows: Index, name: str):
    """Sum and count of the neighbours' finite values of `name` (N, k) for each row."""
    heard = inp.heard(name)
    return heard.total[rows], heard.count[rows]


def _angle_sum(inp: TickInput) -> np.ndarray:
    """Σ_j a_ij wrap(θ̂_j − θ̂_i) of the VC estimates' headings for every robot (once a tick):
    θ̂_j as delivered, θ̂_i the robot's own."""
    theta = inp.delivered["vc"][:, 2]
    own = inp.prev["vc"][:, 2]
    every = inp.heard("vc").all_finite
    return inp.once(
        ("consensus", "angle"), lambda: inp.neighbour_angle_sum(EVERY, theta, own, every)
    )


def _angles_close(inp: TickInput) -> bool:
    """All VC headings, delivered and own, lie within less than π of each other (once a
    tick). Then no difference θ̂_j − θ̂_i needs wrapping, and the angle sum is the plain one
    that the product gives with x and y: the usual case (the estimates agree, and unwrapped
    headings stay continuous), which spares the per-link angle sum. False with a NaN."""

    def compute() -> bool:
        theta = inp.delivered["vc"][:, 2]
        if inp.delivered is not inp.prev:  # delayed: the own headings are others
            theta = np.concatenate((theta, inp.prev["vc"][:, 2]))
        theta = theta.copy()
        theta.sort()  # NaNs last; cheaper than a maximum and a minimum on a few robots
        return bool(theta[-1] - theta[0] < np.pi)

    return inp.once(("consensus", "close"), compute)


def _change_sum(inp: TickInput) -> np.ndarray:
    """Σ_j a_ij (ξ_j ⊖ ξ_j⁻), the neighbours' last change (PD-like term), once a tick."""

    def compute() -> np.ndarray:
        change = inp.delivered["vc"] - inp.delivered["vc_prev"]
        if not all_finite(change):
            change = np.nan_to_num(change)
        change[:, 2] = wrap_angle(change[:, 2])
        return inp.neighbour_sum_of(EVERY, change)

    return inp.once(("consensus", "change"), compute)


def _step_gains(
    inverse: np.ndarray, tg: float, beta: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(1 − Tγ as a 0-d array, Tγ/η_i and β/η_i as columns), from 1/η_i: the weights of a
    robot's own estimate and of the neighbours' sums."""
    return np.array(1.0 - tg), inverse * tg, (None if beta is None else inverse * beta)


def consensus_update(inp: TickInput, rows: Index, beta: float | None) -> np.ndarray:
    """One P-like (beta None) or PD-like consensus step of the VC estimate for `rows`.

    `rows`: robot indices, an index array or a slice (`as_index`). The neighbour sums are
    the whole team's, computed once a tick for every caller; with every estimate known and
    every robot hearing one, the weights are the stage's (kept with the topology).
    """
    g = inp.gains
    tg = g.T * g.gamma
    own = inp.prev["vc"][rows]
    heard = inp.heard("vc")
    own_every, own_ok = inp.own_known("vc")
    total, count = heard.total[rows], heard.count[rows]
    topology = inp.topology
    if own_every and heard.all_finite and topology.everyone_hears:
        update = EVERY  # every estimate known, every robot hears one: nothing to mask
        keep, gain, change_gain = topology.once(
            ("consensus", tg, beta),
            lambda: _step_gains(1.0 / topology.degree[:, None], tg, beta),
        )
        gain = gain[rows]
        change_gain = None if change_gain is None else change_gain[rows]
    else:
        informed = count > 0
        update = where_all(informed if own_every else informed & own_ok[rows])
        keep, gain, change_gain = _step_gains(1.0 / np.maximum(count, 1.0)[:, None], tg, beta)
    # Every row at once; rows with no update (uninformed, or no estimate yet) are replaced
    # below. ξ_i + (Tγ/η_i) Σ_j a_ij (ξ_j ⊖ ξ_i) = (1 − Tγ) ξ_i + (Tγ/η_i) Σ_j a_ij ξ_j, the
    # angle part wrapped per pair unless no pair needs it; uninformed neighbours (NaN
    # estimates) contribute nothing: they are not counted.
    new = own * keep
    new += total * gain
    if not _angles_close(inp):
        new[:, 2] = own[:, 2] + gain[:, 0] * _angle_sum(inp)[rows]
    if change_gain is not None:
        new += _change_sum(inp)[rows] * change_gain
    if update is EVERY:
        return new
    fresh = informed & ~own_ok[rows]
    new[~update] = own[~update]
    # A robot's first estimate is the mean of its informed neighbours' estimates.
    new[fresh] = total[fresh] / count[fresh, None]
    return new


def finite_index(*arrays: np.ndarray) -> Index:
    """Rows finite in every one of `arrays` (one row each), as an index: EVERY when all are."""
    for a in arrays:
        if not all_finite(a):
            return np.logical_and.reduce([finite_rows(a) for a in arrays])
    return EVERY


def ready_rows(n: int, rows: Index, *arrays: np.ndarray) -> tuple[Index, Index] | None:
    """(positions among `rows`, robot indices) of the rows finite in every one of `arrays`
    (one row per entry of `rows`), or None when none is."""
    return rows_at(n, rows, finite_index(*arrays))


def rows_at(n: int, rows: Index, ready: Index) -> tuple[Index, Index] | None:
    """(`ready`, the robot indices of those positions among `rows`), or None when `ready` (a
    mask or EVERY) selects none."""
    if ready is EVERY:
        return EVERY, rows
    if ready.any():
        return ready, np.arange(n)[rows][ready]
    return None


class Slots(NamedTuple):
    """Formation slots δ of a family's rows, prepared with its plan rather than every tick:
    the offsets as complex numbers, and which rows have a slot (a finite offset)."""

    delta: np.ndarray
    """δ = (δx, δy), one row each."""
    turn: np.ndarray
    """δx + i δy, one row each ((n, 1)): R(θ) δ = e^{iθ} δ is one product, and its float
    view is the (n, 2) array of the turned offsets."""
    ready: Index
    """EVERY when every row has a slot, else the mask of those that do."""

    @classmethod
    def of(cls, offsets: np.ndarray) -> Slots:
        """The slots of offsets (one row each, (x, y)), NaN rows for robots without one."""
        delta = np.array(offsets, dtype=float)
        turn = delta.view(complex)
        delta.flags.writeable = False
        return cls(delta, turn, finite_index(delta))


_I = np.array(1j)
"""i as a 0-d array (cheaper as an operand than a Python complex)."""
_QUARTER = np.array([0.0, np.pi / 2])
"""Phases whose cosines are cos θ and sin θ."""


def _ready(vc_new: np.ndarray, slots: Slots) -> Index:
    """Rows with both a finite new estimate and a slot (EVERY when all have)."""
    if all_true(np.isfinite(vc_new)):
        return slots.ready
    known = finite_rows(vc_new)
    return known if slots.ready is EVERY else known & slots.ready


def track_slots(
    inp: TickInput, out: TickOutput, rows: Index, vc_new: np.ndarray, slots: Slots
) -> None:
    """Drive the hand points of `rows` to their slots about their own VC estimate.

    `rows`: robot indices, an index array or a slice (`as_index`); `vc_new`: one row each.
    On a few robots the cost is the number of numpy calls: the slot's turn R(θ) δ and the
    feed-forward's quarter turn J R δ are complex products on (n, 1) complex views of the
    (n, 2) float arrays, one call each where the columns take four or more.
    """
    g = inp.gains
    found = rows_at(inp.n, rows, _ready(vc_new, slots))
    if found is None:
        return
    ready, r = found
    if ready is EVERY:
        new, turn = vc_new, slots.turn
    else:
        new, turn = vc_new[ready], slots.turn[ready]
    # Slot r = ξ_xy + R(ξ_θ) δ, with R(θ) δ = e^{iθ} δ (complex, (n, 1)): e^{iθ} as the
    # complex view of (cos θ, cos(θ − π/2)), one call where np.exp(iθ) takes two.
    turned = np.cos(new[:, 2:3] - _QUARTER).view(complex)
    turned *= turn
    target = turned.view(float) + new[:, :2]
    # Feed-forward ṙ = Δξ_xy/T + (Δξ_θ/T) J R δ, from the estimate's change over the last
    # tick (none on its first tick); J R δ = i R δ.
    rate = new - inp.prev["vc"][r]
    turn_rate = rate[:, 2]
    wrap_angle(turn_rate, out=turn_rate)
    rate /= g.T
    own_every, own_ok = inp.own_known("vc")
    if not own_every:
        rate[~own_ok[r]] = 0.0
    # u = ṙ − k_f (h − r)
    u = inp.hand[r] - target
    u *= -g.k_track
    u += rate[:, :2]
    spin = rate[:, 2:3] * _I
    spin *= turned
    complex_u = u.view(complex)  # u itself, (n, 1) complex
    complex_u += spin
    c, s = inp.heading
    command = hand_command(
        c[r], s[r], u[:, 0], u[:, 1], g.hand_distance, g.max_speed, g.max_rot_speed
    )
    out.drive(r, command, target)


@dataclass(frozen=True)
class _Plan:
    """What one tick of the family needs to know about its rows, kept while they hold."""

    index: Index
    """The family's rows (a slice when contiguous, EVERY when all robots)."""
    groups: tuple[tuple[int, Index, Index], ...]
    """(code, positions among the rows, robots) of each code present."""
    slots: Slots
    """Circle slot of each row."""
    complete: bool
    """Every row has a code of the family (always so when the runner calls)."""


class ConsensusFamily(ControllerFamily):
    """Codes 1 (simple follower), 2 (intelligent follower) and 3 (leader)."""

    codes = frozenset({1, 2, 3})

    def __init__(self) -> None:
        self._plan_key: tuple | None = None
        self._plan_value: _Plan | None = None

    def _plan(self, rows: np.ndarray, inp: TickInput) -> _Plan:
        """Row groups and slots, recomputed only when the rows, codes or radius change."""
        key = (rows.tobytes(), inp.codes.tobytes(), inp.gains.formation_radius)
        if key != self._plan_key or self._plan_value is None:
            codes = inp.codes[rows]
            groups = []
            for code in (3, 1, 2):
                pos = np.flatnonzero(codes == code)
                if pos.size:
                    groups.append((code, as_index(pos, len(rows)), as_index(rows[pos], inp.n)))
            offsets = circle_offsets(inp.codes != 0, inp.gains.formation_radius)[rows]
            complete = bool(np.isin(codes, (1, 2, 3)).all())
            self._plan_key = key
            index = as_index(rows, inp.n)
            self._plan_value = _Plan(index, tuple(groups), Slots.of(offsets), complete)
        return self._plan_value

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        plan = self._plan(rows, inp)
        vc_new = np.empty((len(rows), 3))
        if not plan.complete:
            vc_new.fill(np.nan)
        for code, pos, robots in plan.groups:
            if code == 3:
                vc_new[pos] = inp.reference(robots).vc
            else:
                beta = None if code == 1 else float(inp.gains.extra.get("beta", 1.0))
                vc_new[pos] = consensus_update(inp, robots, beta)
        track_slots(inp, out, plan.index, vc_new, plan.slots)
        out.next.set_rows("vc_prev", plan.index, inp.prev["vc"][plan.index], adopt=True)
        out.next.set_rows("vc", plan.index, vc_new, adopt=True)
