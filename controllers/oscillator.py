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

from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from controllers.base import ControllerFamily, FieldSpec, TickInput, TickOutput, at, finite_rows
from controllers.formation import circle_offsets
from controllers.handpoint import hand_command


@lru_cache(maxsize=1024)
def exact_step_matrix(alpha: float, c: float, T: float) -> np.ndarray:
    """2x4 map [ξ_i, ζ_i, ξ̄, ζ̄][k] -> [ξ_i, ζ_i][k+1] of the exact discretisation (α in
    s⁻², c in s⁻¹, T in s). Cached: α and c hold for a stage, and expm costs more than the
    rest of a tick."""
    m = np.array(
        [[0.0, 1.0, 0.0, 0.0], [-alpha, -c, 0.0, c], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -alpha, 0.0]]
    )
    f = expm(m * T)[:2].copy()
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
    """One step for (n, 2) states: own (ξ, ζ) (m, m/s), heard mean (ξ̄, ζ̄), coupling c (s⁻¹)
    and α (s⁻²), (n, 2) each; the mean counts only where c > 0."""
    xi, zeta = np.asarray(xi, dtype=float), np.asarray(zeta, dtype=float)
    c, alpha = np.asarray(c, dtype=float), np.asarray(alpha, dtype=float)
    if c.shape != xi.shape or alpha.shape != xi.shape:
        c, alpha = np.broadcast_to(c, xi.shape), np.broadcast_to(alpha, xi.shape)
    coupled = c > 0
    xi_bar, zeta_bar = np.where(coupled, xi_bar, 0.0), np.where(coupled, zeta_bar, 0.0)
    if method == "zoh":  # eqs. 4.14-4.15
        u = -alpha * xi + c * (zeta_bar - zeta)
        return xi + T * zeta + 0.5 * T * T * u, zeta + T * u
    if method != "exact":
        raise ValueError(f"unknown oscillator method {method!r} (expected 'exact' or 'zoh')")
    f = np.array(
        [
            exact_step_matrix(a, cc, T)
            for a, cc in zip(alpha.ravel().tolist(), c.ravel().tolist(), strict=True)
        ]
    ).reshape(*xi.shape, 2, 4)
    s = np.stack((xi, zeta, xi_bar, zeta_bar), axis=-1)[..., None]
    new = np.matmul(f, s)
    return new[..., 0, 0], new[..., 1, 0]


def reference_oscillator(state0: np.ndarray, alpha: np.ndarray, t: float) -> np.ndarray:
    """Exact reference (ξ_x0, ξ_y0, ζ_x0, ζ_y0) at time t (s) from its state at 0
    (eqs. 4.8-4.9 with 1/√α)."""
    s0 = np.asarray(state0, dtype=float)
    w = np.sqrt(np.asarray(alpha, dtype=float))
    c, s = np.cos(w * t), np.sin(w * t)
    xi = c * s0[:2] + s * s0[2:] / w
    zeta = -w * s * s0[:2] + c * s0[2:]
    return np.concatenate((xi, zeta))


def default_beta(alpha: np.ndarray, extra: dict) -> np.ndarray:
    """β per axis (s⁻¹): `extra["oscillator_beta"]` or the thesis's 10α."""
    if "oscillator_beta" in extra:
        return np.full_like(alpha, float(extra["oscillator_beta"]))
    return 10.0 * alpha


class OscillatorFamily(ControllerFamily):
    """Codes 15 (follower) and 16 (leader)."""

    codes = frozenset({15, 16})
    fields = {
        "xi": FieldSpec((2,)),
        "zeta": FieldSpec((2,)),
        "osc_alpha": FieldSpec((2,)),
    }

    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        g, ex = inp.gains, inp.gains.extra
        lead = at(inp.codes, rows) == 16
        ref = inp.reference(rows[lead]) if lead.any() else None
        # α: leaders' from the planner, followers' the mean of what they hear (or, hearing
        # none, their own last one). Robots that know no α yet stand still.
        total, count = inp.topology.heard(inp.delivered["osc_alpha"])
        count = at(count, rows)[:, None]
        alpha = np.where(count > 0, at(total, rows) / np.maximum(count, 1.0), np.nan)
        alone = (count[:, 0] == 0) & ~lead
        if alone.any():
            alpha[alone] = inp.prev["osc_alpha"][rows][alone]
        if ref is not None:
            alpha[lead] = ref.alpha
        out.next.write("osc_alpha", rows, alpha)
        active = finite_rows(alpha)
        r = rows
        if not active.all():
            r, alpha, lead = rows[active], alpha[active], lead[active]
        # Oscillator coordinates: hand point minus the robot's offset δ_i (world frame).
        spacing = float(ex.get("oscillator_spacing", 0.0))
        delta = np.zeros((len(r), 2))
        if spacing > 0:
            delta = np.nan_to_num(circle_offsets(inp.codes != 0, spacing))[r]
        hand = at(inp.hand, r) - delta
        # Own state; a new oscillator starts at the hand point, at rest.
        xi, zeta = at(inp.prev["xi"], r), at(inp.prev["zeta"], r)
        fresh = ~(finite_rows(xi) & finite_rows(zeta))
        if fresh.any():
            xi = np.where(fresh[:, None], hand, xi)
            zeta = np.where(fresh[:, None], 0.0, zeta)
        # What each robot hears (ξ_j, ζ_j side by side: x, y, x, y) from the neighbours
        # that have an oscillator, weighted by β, plus β_0 b_i (ξ_0, ζ_0) for the leader.
        beta = default_beta(alpha, ex)
        beta = np.hstack((beta, beta))
        beta0 = beta
        if "oscillator_leader_gain" in ex:
            beta0 = np.full_like(beta, float(ex["oscillator_leader_gain"]))
        total, count = inp.topology.heard(np.hstack((inp.delivered["xi"], inp.delivered["zeta"])))
        w = beta * at(total, r)
        c = beta * at(count, r)[:, None]
        if ref is not None:
            w[lead] += beta0[lead] * ref.oscillator
            c[lead] += beta0[lead]
        bar = np.where(c > 0, w / np.where(c > 0, c, 1.0), 0.0)
        method = str(ex.get("oscillator_method", "exact"))
        xi_new, zeta_new = oscillator_step(
            xi, zeta, bar[:, :2], bar[:, 2:], c[:, :2], alpha, g.T, method
        )
        # Hand-point feedback (eqs. 4.12-4.13): u = Δξ/T − k_f (h − ξ).
        u = (xi_new - xi) / g.T - g.k_track * (hand - xi)
        theta = at(inp.pose, r)[:, 2]
        command = hand_command(
            np.cos(theta), np.sin(theta), u[:, 0], u[:, 1], g.hand_distance, g.max_speed,
            g.max_rot_speed,
        )  # fmt: skip
        out.drive(r, command, xi_new + delta)
        out.next.write("xi", r, xi_new)
        out.next.write("zeta", r, zeta_new)
