"""Codes 15-16: coupled harmonic oscillators with a leader (thesis chapter 4, Ren 2008).

Each robot i runs one oscillator per axis (x and y, each with its own α) and drives its hand
point onto the oscillator's position. Continuous law (eqs. 4.10-4.11, with β on the leader
term as well, see below):

    ξ̇_i = ζ_i
    ζ̇_i = −α ξ_i − β Σ_j a_ij (ζ_i − ζ_j) − β_0 b_i (ζ_i − ζ_0)

b_i = 1 for the leader (16), which reads the reference oscillator (ξ_0, ζ_0) that the planner
computes exactly, ξ_0(t) = cos(√α t) ξ_0(0) + sin(√α t) ζ_0(0)/√α. (The thesis prints 1/α
before the sine, eqs. 4.8-4.9; only 1/√α satisfies ξ̇_0 = ζ_0 at t = 0: with the thesis's
numbers 1/α would give a 22.7 m semi-axis instead of 1.5 m.)

Gains: β defaults to 10α per axis (thesis §4.3.1); `extra["oscillator_beta"]` overrides it.
β_0 (the leader term) defaults to β — the thesis prints the leader term with gain 1, and
with α = 0.0044 that leaves the leader's own oscillator converging with a time constant of
1/α ≈ 227 s (still ≈ 20 cm off at 360 s); `extra["oscillator_leader_gain"]` overrides it.

Discretisation (`extra["oscillator_method"]`):

- ``"exact"`` (default): over one period the robot treats the weighted mean of what it hears,
  (ξ̄, ζ̄) = (β Σ_j a_ij (ξ_j, ζ_j) + β_0 b_i (ξ_0, ζ_0)) / c_i with c_i = β η_i + β_0 b_i, as a
  free oscillator, and integrates the linear 4-state system
      d/dt [ξ_i, ζ_i, ξ̄, ζ̄] = [[0, 1, 0, 0], [−α, −c_i, 0, c_i], [0, 0, 0, 1], [0, 0, −α, 0]]
  exactly with the matrix exponential. An uncoupled oscillator then keeps its amplitude
  exactly, and a synchronised team stays on the reference exactly.
- ``"zoh"``: the thesis's eqs. 4.14-4.15, u held over the period:
  ξ += Tζ + T²u/2, ζ += Tu. Its amplitude grows (|z| = sqrt(1 + αT²/2) per step).

Hand-point feedback (eqs. 4.12-4.13, gain k_f = `k_track`, the thesis uses 1):
u_i = (ξ_i[k+1] − ξ_i[k])/T − k_f (h_i − ξ_i[k]), so that the hand-point error shrinks by
(1 − T k_f) per tick; the thesis's feed-forward ζ_i[k] is the continuous-time equivalent.

Offsets: with `extra["oscillator_spacing"]` = r > 0 (m) robot i oscillates the point h_i − δ_i,
δ_i its slot on a circle of radius r (robot-number order, world frame): the team moves as a
rigid formation on congruent circles instead of on one point (real robots cannot overlap;
the pymunk simulator makes them collide). Default 0: every hand point on the reference, as
the thesis's equations say.

Followers learn α from their neighbours (the `osc_alpha` field, which leaders copy from the
planner): only leaders may read the planner. An oscillator starts at the robot's own hand
point with zero velocity. The oscillation is centred on the arena's origin.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from controllers.base import (
    ControllerFamily,
    FieldSpec,
    Heard,
    Index,
    PlanCache,
    Reference,
    TickInput,
    TickOutput,
    all_finite,
    all_true,
    as_index,
    finite_rows,
)
from controllers.formation import circle_offsets
from controllers.handpoint import hand_command


@lru_cache(maxsize=1024)
def exact_step_matrix(alpha: float, c: float, T: float) -> np.ndarray:
    """2x4 map [ξ_i, ζ_i, ξ̄, ζ̄][k] -> [ξ_i, ζ_i][k+1] of the exact discretisation."""
    m = np.array(
        [[0.0, 1.0, 0.0, 0.0], [-alpha, -c, 0.0, c], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -alpha, 0.0]]
    )
    f = expm(m * T)[:2].copy()
    f.flags.writeable = False
    return f


@lru_cache(maxsize=64)
def _step_matrices(alpha: bytes, c: bytes, shape: tuple[int, ...], T: float) -> np.ndarray:
    """`exact_step_matrix` of every element of α and c (the bytes of arrays of `shape`),
    stacked (*shape, 2, 4): α and c hold for a stage, so a tick looks up one key, not 2n."""
    pairs = zip(np.frombuffer(alpha).tolist(), np.frombuffer(c).tolist(), strict=True)
    f = np.stack([exact_step_matrix(a, cc, T) for a, cc in pairs]).reshape(*shape, 2, 4)
    f.flags.writeable = False
    return f


def oscillator_step(
    xi: np.ndarray,
    zeta: np.ndarray,
    xi_bar: np.ndarray,
    zeta_bar: np.ndarray,
    c: np.ndarray,
    alpha: np.ndarray,
    T: float,
    method: str = "exact",
) -> tuple[np.ndarray, np.ndarray]:
    """One step for (n, 2) states: own (ξ, ζ), heard mean (ξ̄, ζ̄), coupling c and α (n, 2)."""
    xi, zeta = np.asarray(xi, dtype=float), np.asarray(zeta, dtype=float)
    c, alpha = np.asarray(c, dtype=float), np.asarray(alpha, dtype=float)
    if c.shape != xi.shape or alpha.shape != xi.shape:
        c, alpha = np.broadcast_to(c, xi.shape), np.broadcast_to(alpha, xi.shape)
    if method == "zoh":
        u = -alpha * xi + c * (np.nan_to_num(zeta_bar) - zeta)
        return xi + T * zeta + 0.5 * T * T * u, zeta + T * u
    if method != "exact":
        raise ValueError(f"unknown oscillator method {method!r} (expected 'exact' or 'zoh')")
    # One matrix-vector product per (robot, axis), all in one stacked matmul (the same BLAS
    # product per pair as f @ s, so the same numbers); the mean counts only where c > 0.
    s = np.empty((*xi.shape, 4, 1))
    s[..., 0, 0] = xi
    s[..., 1, 0] = zeta
    coupled = c > 0
    if all_true(coupled):
        s[..., 2, 0] = xi_bar
        s[..., 3, 0] = zeta_bar
    else:
        s[..., 2, 0] = np.where(coupled, xi_bar, 0.0)
        s[..., 3, 0] = np.where(coupled, zeta_bar, 0.0)
    f = _step_matrices(alpha.tobytes(), c.tobytes(), xi.shape, T)
    new = np.matmul(f, s)
    return new[..., 0, 0], new[..., 1, 0]


def reference_oscillator(state0: np.ndarray, alpha: np.ndarray, t: float) -> np.ndarray:
    """Exact reference (ξ_x0, ξ_y0, ζ_x0, ζ_y0) at time t from its state at 0 (eqs. 4.8-4.9)."""
    s0 = np.asarray(state0, dtype=float)
    w = np.sqrt(np.asarray(alpha, dtype=float))
    c, s = np.cos(w * t), np.sin(w * t)
    xi = c * s0[:2] + s * s0[2:] / w
    zeta = -w * s * s0[:2] + c * s0[2:]
    return np.concatenate((xi, zeta))


def default_beta(alpha: np.ndarray, extra: dict) -> np.ndarray:
    """β per axis: `extra["oscillator_beta"]` or the thesis's 10α."""
    if "oscillator_beta" in extra:
        return np.full_like(alpha, float(extra["oscillator_beta"]))
    return 10.0 * alpha


@dataclass(frozen=True)
class _Plan:
    """What the family knows of its rows while they, the codes and the spacing hold."""

    index: Index
    """The family's rows (EVERY when all robots, a slice when contiguous)."""
    lead: np.ndarray
    """Leader (code 16) or not, per row."""
    leaders: Index | None
    """Positions of the leaders among the rows (None: no leader)."""
    leader_robots: Index | None
    """The leaders' robot indices (they read the planner)."""
    delta: np.ndarray | None
    """Offset δ_i of each row (world frame), None without spacing."""


class OscillatorFamily(ControllerFamily):
    """Codes 15 (follower) and 16 (leader)."""

    codes = frozenset({15, 16})
    fields = {
        "xi": FieldSpec((2,)),
        "zeta": FieldSpec((2,)),
        "osc_alpha": FieldSpec((2,)),
    }

    def __init__(self) -> None:
        self._plans: PlanCache[_Plan] = PlanCache()

    def _plan(self, rows: np.ndarray, inp: TickInput, spacing: float) -> _Plan:
        def build() -> _Plan:
            lead = inp.codes[rows] == 16
            leaders = robots = None
            if lead.any():
                leaders, robots = as_index(np.flatnonzero(lead)), as_index(rows[lead], inp.n)
            delta = None
            if spacing > 0:
                delta = np.nan_to_num(circle_offsets(inp.codes != 0, spacing))[rows]
                delta.flags.writeable = False
            return _Plan(as_index(rows, inp.n), lead, leaders, robots, delta)

        return self._plans.get((rows.tobytes(), inp.codes.tobytes(), spacing), build)

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        ex = inp.gains.extra
        plan = self._plan(rows, inp, float(ex.get("oscillator_spacing", 0.0)))
        ref = inp.reference(plan.leader_robots) if plan.leaders is not None else None
        alpha = _alpha(inp, plan, ref)
        out.next.set_rows("osc_alpha", plan.index, alpha)
        if all_finite(alpha):
            r, lead, delta = plan.index, plan.leaders, plan.delta
        else:  # robots that know no α yet (nobody they hear has one) stand still
            active = finite_rows(alpha)
            if not active.any():
                return
            r, alpha = np.arange(inp.n)[plan.index][active], alpha[active]
            sub = plan.lead[active]
            lead = sub if sub.any() else None
            delta = None if plan.delta is None else plan.delta[active]
        _oscillate(inp, out, r, alpha, lead, delta, ref)


def _alpha(inp: TickInput, plan: _Plan, ref: Reference | None) -> np.ndarray:
    """α of each row: leaders' from the planner, followers' the mean of what they hear (or,
    hearing none, their own last one); NaN where none is known yet."""
    heard = inp.heard("osc_alpha")
    count = heard.count[plan.index]
    informed = count > 0
    if all_true(informed):
        alpha = heard.total[plan.index] / count[:, None]
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            alpha = heard.total[plan.index] / count[:, None]
        lonely = ~informed & ~plan.lead
        own = inp.prev["osc_alpha"][plan.index][lonely]
        alpha[lonely] = np.where(np.isfinite(own).all(axis=1)[:, None], own, np.nan)
    if plan.leaders is not None:
        alpha[plan.leaders] = ref.alpha
    return alpha


def _oscillate(
    inp: TickInput,
    out: TickOutput,
    r: Index,
    alpha: np.ndarray,
    lead: Index | None,
    delta: np.ndarray | None,
    ref: Reference | None,
) -> None:
    """Step the oscillators of robots `r` (α one row each; `lead`: positions of the leaders
    among them; `delta`: their offsets) and drive their hand points onto them."""
    g = inp.gains
    ex = g.extra
    # Columns ξ_x, ξ_y, ζ_x, ζ_y side by side (the leader reads them so from the planner):
    # one operation per step for both states and both axes.
    beta = np.tile(default_beta(alpha, ex), 2)
    beta0 = beta
    if "oscillator_leader_gain" in ex:
        beta0 = np.full_like(beta, float(ex["oscillator_leader_gain"]))
    # What each robot hears: the neighbours that have an oscillator (ξ and ζ go together).
    heard = _heard_states(inp)
    # Oscillator coordinates: hand point minus the robot's offset δ_i (world frame).
    hand = inp.hand[r]
    if delta is not None:
        hand = hand - delta
    xi, zeta = inp.prev["xi"][r], inp.prev["zeta"][r]
    if inp.delivered is inp.prev:  # the own rows of what was heard are the robots' own
        known = None if heard.all_finite else heard.finite[r]
    else:  # own memory is not delayed: its own finiteness
        known = finite_rows(np.concatenate((xi, zeta), axis=1))
        known = None if all_true(known) else known
    if known is not None:  # a new oscillator starts at the hand point, at rest
        fresh = ~known
        xi, zeta = xi.copy(), zeta.copy()
        xi[fresh] = hand[fresh]
        zeta[fresh] = 0.0

    # Weighted sums β Σ_j (·)_j + β_0 b_i (·)_0 and coupling c = β deg + β_0 b_i, per column.
    w = beta * heard.total[r]
    c = beta * heard.count[r][:, None]
    if lead is not None:
        w[lead] += beta0[lead] * ref.oscillator
        c[lead] += beta0[lead]
    coupled = c > 0
    if all_true(coupled):
        bar = w / c
    else:
        with np.errstate(invalid="ignore", divide="ignore"):
            bar = np.where(coupled, w / c, 0.0)

    method = str(ex.get("oscillator_method", "exact"))
    xi_new, zeta_new = oscillator_step(
        xi, zeta, bar[:, :2], bar[:, 2:], c[:, :2], alpha, g.T, method
    )

    u = (xi_new - xi) / g.T - g.k_track * (hand - xi)
    cos, sin = inp.heading
    command = hand_command(
        cos[r], sin[r], u[:, 0], u[:, 1], g.hand_distance, g.max_speed, g.max_rot_speed
    )
    out.drive(r, command, xi_new if delta is None else xi_new + delta)
    out.next.set_rows("xi", r, xi_new)
    out.next.set_rows("zeta", r, zeta_new)


def _heard_states(inp: TickInput) -> Heard:
    """The delivered (ξ, ζ) side by side (N, 4) as the neighbours heard them."""
    return inp.heard_of(np.concatenate((inp.delivered["xi"], inp.delivered["zeta"]), axis=1))
