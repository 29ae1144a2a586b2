"""Leader-follower waypoint law for waypoint-only autopilots (thesis 5.4.4, reference §3.2).

Once a second, from the leader's latest telemetry (and the follower's), compute the follower's
next waypoint. Angles are courses (rad, clockwise from north), positions local north/east
metres, u(chi) = [cos chi, sin chi] (along the course), r(chi) = [-sin chi, cos chi] (right).

1. The leader is predicted on its **arc**: with course rate w (from its course history,
   clipped to +/- max_turn_rate), ground speed V, over a time t the course turns by
   dchi = clip(w t, +/- max_turn) and the position moves by
   V/w [sin(chi + dchi) - sin chi, cos chi - cos(chi + dchi)] (plus a straight leg at V for
   the time beyond max_turn); w = 0 gives the straight-line prediction p + V t u(chi).
   **Corner**: given the leader's target waypoint (248 desired lat/lon), the next waypoint of
   its plan and the target's radius R_sw, the leader is predicted to switch at
   t_sw = max(d_target - R_sw, 0) / V and then to turn at g tan(leader_bank) / V_air onto
   the next leg's course, then fly straight (_LeaderPath); this path is used for the slot,
   the errors and the separation guard, so the follower acts on a corner before it shows in
   the leader's course.
2. The slot is the offset in the predicted leader frame: slot(t) = p_L(t) - behind u(chi(t))
   + right r(chi(t)); the command uses t = age + latency (when the waypoint takes effect).
3. The waypoint is the command slot pushed `lookahead` metres along u(chi(t)), so the follower
   never reaches it (and never starts to loiter), plus k_cross e_cross r.
4. Errors compare slot and follower at the **same instant**, the follower's telemetry time:
   e = slot(age - follower_age) - p_F, e_along = e . u, e_cross = e . r.
   Airspeed = clip(V_air,L + k_v e_along, v_min, v_max).
5. Separation guard (see _guard): over the next `horizon` seconds the leader is predicted on
   its arc (its turn taken from its commanded course when it gives one) and the follower
   flying the command; when the smallest predicted horizontal distance is below
   `min_separation`, the command is replaced by the cheapest candidate (bearing all round,
   airspeed nominal / v_min / v_max) that keeps `escape_separation`, the cost counting the
   predicted slot error too.

All inputs are numpy arrays over any number of leader/follower pairs. Pure numpy: no I/O, no
clocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.angles import wrap_angle


@dataclass(frozen=True)
class FollowerParams:
    behind: float = 30.0
    right: float = 20.0
    above: float = 10.0
    lookahead: float = 80.0
    latency: float = 0.5
    k_v: float = 0.4
    k_cross: float = 0.0
    v_min: float = 10.0
    v_max: float = 18.0
    radius: float = 10.0
    stale: float = 3.0
    max_distance: float = 400.0
    min_separation: float = 20.0
    """Predicted horizontal separation below this pushes the waypoint out and holds back."""
    escape_separation: float = 30.0
    """When the guard acts, the predicted separation a candidate command must keep."""
    horizon: float = 6.0
    """Seconds ahead over which the separation guard predicts both aircraft."""
    max_turn_rate: float = 0.6
    """Clip of the leader's course rate (rad/s; g tan 35 deg / 13 m/s = 0.53)."""
    max_turn: float = np.pi / 2
    """Largest course change the prediction extrapolates (rad); straight beyond it."""
    turn_threshold: float = np.radians(5)
    """A commanded course this far from the course is a turn the leader is starting."""
    leader_bank: float = np.radians(35)
    """Bank angle of the leader's predicted corner turns (its autopilot's roll limit)."""
    corner_delay: float = 0.0
    """Seconds from the leader's waypoint switch to the start of its predicted corner turn."""
    guard_slot_cost: float = 0.03
    """Guard cost per metre of RMS predicted slot error over the horizon (rad/m)."""


def _arc(p, chi, v, w, t, max_turn):
    """Positions and courses after time(s) t on the arc of course rate w (broadcast shapes)."""
    w = np.where(np.abs(w) < 1e-4, 0.0, w)
    t = np.asarray(t, dtype=float)
    t_turn = np.where(w != 0, np.minimum(np.abs(t), max_turn / np.maximum(np.abs(w), 1e-4)), t)
    t_turn = np.copysign(t_turn, t)
    dchi = w * t_turn
    ws = np.where(w != 0, w, 1.0)
    turning = w != 0
    dn = np.where(turning, (np.sin(chi + dchi) - np.sin(chi)) / ws, np.cos(chi) * t_turn)
    de = np.where(turning, (np.cos(chi) - np.cos(chi + dchi)) / ws, np.sin(chi) * t_turn)
    rest = t - t_turn
    chi_t = chi + dchi
    n = p[..., 0] + v * (dn + rest * np.cos(chi_t))
    e = p[..., 1] + v * (de + rest * np.sin(chi_t))
    return np.stack([n, e], axis=-1), chi_t


def _frame(chi):
    return (
        np.stack([np.cos(chi), np.sin(chi)], axis=-1),
        np.stack([-np.sin(chi), np.cos(chi)], axis=-1),
    )


class _LeaderPath:
    """The leader's predicted path: its current arc (course rate w, turn limited to max_turn)
    until t_sw, the time it switches to its next waypoint, then a turn at w_corner onto the
    next leg's course `leg` (NaN: no corner), then straight. Call with times (N,) or (N, S)."""

    def __init__(self, pl, chi, v, w, max_turn, t_sw, leg, w_corner):
        self.a = (pl, chi, v, w, max_turn, t_sw, leg, w_corner)

    def __call__(self, t):
        pl, chi, v, w, max_turn, t_sw, leg, w_corner = self.a
        t = np.asarray(t, dtype=float)
        if t.ndim == 2:
            pl = pl[:, None, :]
            chi, v, w, max_turn, t_sw, leg, w_corner = (
                x[:, None] for x in (chi, v, w, max_turn, t_sw, leg, w_corner)
            )
        p1, c1 = _arc(pl, chi, v, w, np.minimum(t, t_sw), max_turn)
        turn = np.nan_to_num(wrap_angle(leg - c1))
        t2 = np.where(np.isfinite(t_sw), np.maximum(t - t_sw, 0.0), 0.0)
        return _arc(p1, c1, v, np.sign(turn) * w_corner, t2, np.abs(turn))


def follower_waypoint(
    leader_ne,
    leader_alt,
    leader_course,
    leader_speed,
    leader_airspeed,
    age,
    follower_ne,
    p: FollowerParams = FollowerParams(),  # noqa: B008
    *,
    leader_course_rate=0.0,
    leader_desired_course=None,
    leader_target_ne=None,
    leader_next_ne=None,
    leader_switch_radius=0.0,
    follower_age=None,
    follower_course=None,
    follower_speed=None,
    follower_airspeed=None,
) -> dict[str, np.ndarray]:
    """Next waypoint(s): keys n, e, alt, airspeed, radius, slot_n, slot_e, e_along, e_cross,
    distance (follower to leader, horizontal, as measured), predicted_separation (smallest over
    the horizon), guard (separation guard active), valid (fresh and within max_distance).

    `age` and `follower_age` are the ages (s) of the leader's and follower's telemetry
    (follower_age None: taken at the same instant as the leader's)."""
    pl = np.atleast_2d(np.asarray(leader_ne, dtype=float))
    pf = np.atleast_2d(np.asarray(follower_ne, dtype=float))
    chi = np.atleast_1d(np.asarray(leader_course, dtype=float))
    vg = np.atleast_1d(np.asarray(leader_speed, dtype=float))
    va = np.atleast_1d(np.asarray(leader_airspeed, dtype=float))
    va = np.where(np.isfinite(va), va, vg)
    age = np.atleast_1d(np.asarray(age, dtype=float))
    w = np.clip(
        np.nan_to_num(np.atleast_1d(np.asarray(leader_course_rate, dtype=float))),
        -p.max_turn_rate,
        p.max_turn_rate,
    )
    w = np.broadcast_to(w, chi.shape)
    max_turn = np.full(chi.shape, p.max_turn)
    if leader_desired_course is not None:
        # the autopilot's commanded course: the turn it is starting, before it shows in the
        # course history (roll command 1.2 x course error, at most 35 deg)
        dc = np.atleast_1d(np.asarray(leader_desired_course, dtype=float))
        dchi = wrap_angle(dc - chi)
        turning = np.isfinite(dchi) & (np.abs(dchi) > p.turn_threshold)
        dchi = np.nan_to_num(dchi)
        phi = np.minimum(1.2 * np.abs(dchi), np.radians(35))
        w_cmd = np.sign(dchi) * 9.80665 * np.tan(phi) / np.maximum(va, 5.0)
        w = np.where(turning, w_cmd, w)
        max_turn = np.where(turning, np.abs(dchi), max_turn)
    # the corner: the leader's target waypoint (248 desired lat/lon) and the next one of its
    # plan; it switches at switch_radius from the target and turns onto the next leg
    t_sw = np.full(chi.shape, np.inf)
    leg = np.full(chi.shape, np.nan)
    if leader_target_ne is not None and leader_next_ne is not None:
        tgt = np.broadcast_to(np.atleast_2d(np.asarray(leader_target_ne, dtype=float)), pl.shape)
        nxt = np.broadcast_to(np.atleast_2d(np.asarray(leader_next_ne, dtype=float)), pl.shape)
        d_tgt = np.linalg.norm(tgt - pl, axis=-1)
        rad = np.broadcast_to(np.asarray(leader_switch_radius, dtype=float), chi.shape)
        ok = np.all(np.isfinite(tgt), -1) & np.all(np.isfinite(nxt), -1)
        ok &= np.linalg.norm(nxt - tgt, axis=-1) > 1.0
        t_sw = np.where(
            ok,
            np.maximum(d_tgt - np.nan_to_num(rad), 0.0) / np.maximum(vg, 1.0) + p.corner_delay,
            np.inf,
        )
        leg = np.where(ok, np.arctan2(nxt[:, 1] - tgt[:, 1], nxt[:, 0] - tgt[:, 0]), np.nan)
    w_corner = 9.80665 * np.tan(p.leader_bank) / np.maximum(va, 5.0)
    path = _LeaderPath(pl, chi, vg, w, max_turn, t_sw, leg, w_corner)
    f_age = age if follower_age is None else np.atleast_1d(np.asarray(follower_age, dtype=float))
    # 1-3: the slot when the command takes effect, and the waypoint ahead of it
    p_hat, chi_hat = path(age + p.latency)
    u, r = _frame(chi_hat)
    slot = p_hat - p.behind * u + p.right * r
    # 4: errors at the follower's telemetry instant
    p_now, chi_now = path(age - f_age)
    u0, r0 = _frame(chi_now)
    err = p_now - p.behind * u0 + p.right * r0 - pf
    e_along = np.sum(err * u0, axis=-1)
    e_cross = np.sum(err * r0, axis=-1)
    wp = slot + p.lookahead * u + p.k_cross * e_cross[:, None] * r
    airspeed = np.clip(va + p.k_v * e_along, p.v_min, p.v_max)
    dist = np.linalg.norm(pl - pf, axis=-1)
    # 5: separation guard: predict both over the horizon for each candidate command
    d_pred = dist.copy()
    guard = np.zeros(len(chi), dtype=bool)
    if follower_course is not None and follower_speed is not None:
        fchi = np.atleast_1d(np.asarray(follower_course, dtype=float))
        fv = np.atleast_1d(np.asarray(follower_speed, dtype=float))
        fva = fv if follower_airspeed is None else np.atleast_1d(np.asarray(follower_airspeed))
        fva = np.where(np.isfinite(fva), fva, fv)
        wp, airspeed, d_pred, guard = _guard(
            p,
            path,
            age - f_age,
            pf,
            fchi,
            fv,
            fva,
            f_age + p.latency,
            wp,
            airspeed,
        )
        d_pred = np.minimum(d_pred, dist)
    valid = (age <= p.stale) & (dist <= p.max_distance) & np.all(np.isfinite(pl), axis=-1)
    return {
        "n": wp[:, 0],
        "e": wp[:, 1],
        "alt": np.atleast_1d(np.asarray(leader_alt, dtype=float)) + p.above,
        "airspeed": airspeed,
        "radius": np.full(len(chi), p.radius),
        "slot_n": slot[:, 0],
        "slot_e": slot[:, 1],
        "e_along": e_along,
        "e_cross": e_cross,
        "distance": dist,
        "predicted_separation": d_pred,
        "guard": guard,
        "valid": valid,
    }


_OFFSETS = np.radians(np.arange(-165, 166, 15))


def _guard(p, path, dt_l, pf, fchi, fv, fva, t_d, wp, airspeed):
    """Separation guard (a one-step model-predictive search over candidate commands).

    Candidates: the nominal waypoint's bearing and bearings all round the follower's course
    (every 15 deg to +/- 165 deg), each at the nominal airspeed, v_min and v_max. For each,
    the follower is predicted straight for t_d (its telemetry age + latency), then turning
    towards the candidate bearing at g tan(30 deg) / V, airspeed changing with a 1 s time
    constant; the leader on its arc. The nominal command is kept when its smallest predicted
    separation is at least min_separation; otherwise the cheapest candidate keeping
    escape_separation (cost: |bearing change| rad + 0.1 s/m |airspeed change| +
    guard_slot_cost x the RMS distance from the predicted slot over the horizon, so an escape
    does not throw the follower far ahead of its slot), or, if none does, the one with the
    largest predicted separation."""
    n = len(fchi)
    s = np.linspace(0.0, p.horizon, int(round(p.horizon / 0.25)) + 1)  # (S,)
    ds = s[1] - s[0]
    lp, lchi = path(dt_l[:, None] + s)  # (N, S, 2)
    lu, lr = _frame(lchi)
    slot = lp - p.behind * lu + p.right * lr  # (N, S, 2)
    rel = wp - pf
    dist_wp = np.maximum(np.linalg.norm(rel, axis=-1), p.lookahead)
    b0 = np.arctan2(rel[:, 1], rel[:, 0])
    speeds = np.stack([airspeed, np.full(n, p.v_min), np.full(n, p.v_max)], -1)  # (N, V)
    b0_rel = wrap_angle(b0 - fchi)
    # the nominal bearing first, then bearings all round relative to the follower's course
    delta = np.concatenate([b0_rel[:, None], b0_rel[:, None] * 0 + _OFFSETS], -1)  # (N, B)
    bear = fchi[:, None] + delta
    off = np.abs(wrap_angle(delta - b0_rel[:, None]))  # from nominal
    after = np.clip(s - t_d[:, None], 0.0, None)  # (N, S)
    omega = 9.80665 * np.tan(np.radians(30)) / np.maximum(fv, 5.0)  # (N,)
    turn = np.clip(
        delta[:, :, None],
        -(omega[:, None] * after)[:, None, :],
        (omega[:, None] * after)[:, None, :],
    )  # (N, B, S)
    psi = fchi[:, None, None] + turn
    gs = fv[:, None, None] + (speeds - fva[:, None])[:, :, None] * (
        1 - np.exp(-after)[:, None, :]
    )  # (N, V, S)
    step_n = gs[:, None, :, :] * np.cos(psi)[:, :, None, :] * ds  # (N, B, V, S)
    step_e = gs[:, None, :, :] * np.sin(psi)[:, :, None, :] * ds
    fn = pf[:, 0, None, None, None] + np.cumsum(step_n, -1) - step_n[..., :1]
    fe = pf[:, 1, None, None, None] + np.cumsum(step_e, -1) - step_e[..., :1]
    d = np.hypot(fn - lp[:, None, None, :, 0], fe - lp[:, None, None, :, 1]).min(-1)  # (N,B,V)
    cost = off[:, :, None] + 0.1 * np.abs(speeds - airspeed[:, None])[:, None]
    if p.guard_slot_cost:
        e_slot = np.sqrt(
            np.mean(
                (fn - slot[:, None, None, :, 0]) ** 2 + (fe - slot[:, None, None, :, 1]) ** 2, -1
            )
        )
        cost = cost + p.guard_slot_cost * e_slot
    safe = d >= p.escape_separation
    score = np.where(safe, -cost, -1e3 - cost + (d - p.escape_separation))
    flat = score.reshape(n, -1).argmax(-1)
    bi, vi = np.unravel_index(flat, d.shape[1:])
    ix = np.arange(n)
    d_nom = d[:, 0, 0]
    guard = d_nom < p.min_separation
    b = bear[ix, bi]
    new_wp = pf + dist_wp[:, None] * np.stack([np.cos(b), np.sin(b)], -1)
    wp = np.where(guard[:, None], new_wp, wp)
    airspeed = np.where(guard, speeds[ix, vi], airspeed)
    return wp, airspeed, np.where(guard, d[ix, bi, vi], d_nom), guard


def course_rate(t, course) -> float:
    """Course rate (rad/s) from a short course history: the least-squares slope of the
    unwrapped courses against time (0 with fewer than two samples)."""
    t = np.asarray(t, dtype=float)
    c = np.unwrap(np.asarray(course, dtype=float))
    if t.size < 2 or np.ptp(t) <= 0:
        return 0.0
    return float(np.polyfit(t - t[-1], c, 1)[0])


def slot_position(leader_ne, leader_course, p: FollowerParams = FollowerParams()):  # noqa: B008
    """The offset point (no prediction) for measuring station-keeping error."""
    pl = np.atleast_2d(np.asarray(leader_ne, dtype=float))
    chi = np.atleast_1d(np.asarray(leader_course, dtype=float))
    u, r = _frame(chi)
    return pl - p.behind * u + p.right * r
