"""Exact equal-arc placement of formation slots on an ellipse (thesis §3.3.2, control-laws §6).

The formation of codes 12-14 is described by four numbers: the semi-axes a (along the virtual
centre's heading) and b (m), the number of positions on the ellipse poe, and shift, an arc
distance (m) that slides the positions along the ellipse. With n robots:

- m = min(poe, n) robots sit on the ellipse at equal arc-length spacing P/m, P the perimeter;
- odd m starts at 0° (the +x vertex), even m at half a spacing, except m = 2, which starts at
  0° so that the two points are the ends of the major axis (single file);
- shift adds an arc distance to every ellipse position (counter-clockwise positive);
- the n - m extra robots go on the chords between consecutive ellipse points, each chord
  divided evenly between the robots it holds; chord c (from point c to point c + 1) holds
  one more robot than the later chords while extras remain (fig. 3.3). With m = 2 the two
  chords are the same segment, so all extras share the major axis; with m = 1 the extras go
  on the major axis from the one point to the opposite vertex.

Slots are numbered ellipse points first, in arc order from the start, then chord points chord
by chord. The thesis approximated the perimeter (Ramanujan) and bisected a Simpson integral to
±1 cm; here arc length is exact. With x = a cos t, y = b sin t,

    a >= b:  s(t) = a [E(m) − E(π/2 − t | m)],  m = 1 − b²/a²
    a <  b:  s(t) = b E(t | m),                 m = 1 − a²/b²

E(φ | m) the incomplete elliptic integral of the second kind in the PARAMETER m = k², computed
from Carlson's symmetric forms (`scipy.special.elliprf`, `elliprd`) rather than `ellipeinc`,
which is off by up to 0.5 at some single arguments (scipy gh-19498). P = 4 max(a, b) E(m).
Positions solve s(t) = s* by Newton's method kept inside a bisection bracket, all targets at
once: a few iterations to 1e-13 P, and b → 0 (where ds/dt vanishes at the vertices) still
converges through the bisection.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ellipe, elliprd, elliprf

TWO_PI = 2.0 * np.pi

START_NODES = np.linspace(0.0, TWO_PI, 17)
"""t of the table of s(t) that starts the inversion (rad, every π/8)."""


def _ellipe_inc(phi: np.ndarray, m: np.ndarray, complete: np.ndarray) -> np.ndarray:
    """E(φ | m) for any real φ (rad), 0 <= m <= 1, `complete` = E(m): Carlson's form on
    φ reduced to [−π/2, π/2], plus 2E(m) per half turn (E(φ + π) = E(φ) + 2E(m)); for
    m = 1 (a segment) E(φ | 1) = sin φ on the reduced range."""
    turns = np.round(phi / np.pi)
    phi = phi - turns * np.pi
    s, c = np.sin(phi), np.cos(phi)
    x, y = c * c, 1.0 - m * s * s
    part = s * elliprf(x, y, 1.0) - (m / 3.0) * s**3 * elliprd(x, y, 1.0)
    if np.any(m == 1.0):
        part = np.where(m == 1.0, s, part)
    return 2.0 * turns * complete + part


class _Arc:
    """s(t) (m) of ellipses with semi-axes |a|, |b| > 0 (arrays that broadcast together),
    their constants computed once."""

    def __init__(self, a: np.ndarray, b: np.ndarray):
        a, b = np.abs(a), np.abs(b)
        self.big = np.maximum(a, b)
        r = np.minimum(a, b) / self.big
        self.m = 1.0 - r * r
        self.a_major = a >= b
        self.complete = ellipe(self.m)
        self.perimeter = 4.0 * self.big * self.complete

    def __call__(self, t: np.ndarray) -> np.ndarray:
        if np.all(self.a_major):  # the usual formation, wider than deep
            return self.big * (self.complete - _ellipe_inc(np.pi / 2 - t, self.m, self.complete))
        phi = np.where(self.a_major, np.pi / 2 - t, t)
        e = _ellipe_inc(phi, self.m, self.complete)
        return self.big * np.where(self.a_major, self.complete - e, e)


def perimeter(a: float, b: float) -> float:
    """Exact perimeter (m) of the ellipse with semi-axes a, b (m)."""
    return float(_Arc(a, b).perimeter) if max(abs(a), abs(b)) > 0.0 else 0.0


def arc_length(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Arc length (m) from the +x vertex to parametric angle t (rad), counter-clockwise,
    for any real t."""
    t = np.asarray(t, dtype=float)
    if max(abs(a), abs(b)) == 0.0:
        return np.zeros_like(t)
    with np.errstate(invalid="ignore"):
        return _Arc(a, b)(t)


def angle_at_arc(s: np.ndarray, a, b, tol: float = 1e-13) -> np.ndarray:
    """Parametric angles t in [0, 2π) (rad) with arc_length(t) = s mod P, to |Δs| <= tol·P.

    a and b may be arrays too (an ellipse per target, broadcast with s). Starts from a table
    of s(t) (linear interpolation between the two nodes around each target), then Newton's
    method inside that bracket, bisecting wherever a step leaves it: about four evaluations
    of s(t) for all targets at once. Non-finite a or b gives NaN, a = b = 0 gives 0.
    """
    s, a, b = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (s, a, b)))
    t = np.zeros(s.shape)
    ok = np.isfinite(a) & np.isfinite(b) & (np.maximum(np.abs(a), np.abs(b)) > 0.0)
    if ok.any():
        t[ok] = _invert(s[ok], a[ok], b[ok], tol)
    t[~(np.isfinite(a) & np.isfinite(b))] = np.nan
    return t


def _invert(s: np.ndarray, a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """`angle_at_arc` of 1-D targets, one non-degenerate ellipse each."""
    s, a, b = s[:, None], np.abs(a)[:, None], np.abs(b)[:, None]
    arc = _Arc(a, b)
    p = arc.perimeter
    with np.errstate(invalid="ignore", divide="ignore"):  # s = ±inf: NaN
        target = np.mod(s, p)
        table = arc(START_NODES[None, :])
        k = np.clip((table < target).sum(axis=1, keepdims=True), 1, len(START_NODES) - 1)
        lo, hi = START_NODES[k - 1], START_NODES[k]
        s0, s1 = np.take_along_axis(table, k - 1, 1), np.take_along_axis(table, k, 1)
        t = lo + (target - s0) / (s1 - s0) * (hi - lo)
        for _ in range(100):
            miss = arc(t) - target
            far = np.abs(miss) > tol * p  # NaN targets count as done
            if not far.any():
                break
            lo = np.where(miss < 0, t, lo)
            hi = np.where(miss > 0, t, hi)
            newton = t - miss / np.hypot(a * np.sin(t), b * np.cos(t))
            inside = (newton > lo) & (newton < hi)
            t = np.where(far, np.where(inside, newton, 0.5 * (lo + hi)), t)
    return np.where(t >= TWO_PI, 0.0, t)[:, 0]


def ellipse_points(a: float, b: float, m: int, shift: float = 0.0) -> np.ndarray:
    """The m positions (m, 2) in m on the ellipse, following the thesis's start rules.

    A non-finite a, b or shift gives NaN points; negative a or b mirror the formation."""
    m = int(m)
    if m <= 0:
        return np.zeros((0, 2))
    return slots(a, b, m, m, shift, np.arange(m))


def ellipse_slots(a: float, b: float, poe: int | float, n: int, shift: float = 0.0) -> np.ndarray:
    """Slot offsets (n, 2) in m in the virtual-centre frame (x along its heading)."""
    n = int(n)
    if n <= 0:
        return np.zeros((0, 2))
    return slots(a, b, poe, n, shift, np.arange(n))


def slots(a, b, poe, n, shift, rank) -> np.ndarray:
    """The slot (K, 2) in m of rank `rank` among n robots on the ellipse (a, b, poe, shift),
    every argument an array of K (one formation per robot) or a number: `ellipse_slots`
    for one slot per robot, all robots in one inversion.

    Ranks below m = min(poe, n) are the ellipse points; the others the chord points, rank
    m + e the e-th extra robot (see the module docstring).
    """
    a, b, poe, n, shift, rank = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(x, dtype=float)) for x in (a, b, poe, n, shift, rank))
    )
    n, rank = n.astype(int), rank.astype(int)
    m = np.minimum(np.maximum(np.round(poe), 1), n).astype(int)
    with np.errstate(invalid="ignore", divide="ignore"):  # a = b = 0: every slot at 0
        p = np.where(np.maximum(np.abs(a), np.abs(b)) > 0.0, _Arc(a, b).perimeter, 0.0)
    spacing = p / m
    start = np.where((m % 2 == 1) | (m == 2), 0.0, 0.5 * spacing)
    # Chords: chord c (point c to point c + 1) holds `base` + 1 extra robots while
    # `rem` remain, then `base`; m = 2 has one chord (the major axis).
    e = rank - m  # extra robot index (negative on the ellipse)
    extra = n - m
    chords = np.where(m == 2, 1, m)
    base, rem = extra // chords, extra % chords
    early = rem * (base + 1)
    late = np.maximum(base, 1)
    in_early = e < early
    c = np.where(in_early, e // (base + 1), rem + (e - early) // late)
    pos = np.where(in_early, e % (base + 1), (e - early) % late)
    q = np.where(in_early, base + 1, base)
    on = e < 0
    i0 = np.where(on, rank, c)
    i1 = np.where(on, rank, (c + 1) % m)
    f = np.where(on, 0.0, (pos + 1) / (q + 1))
    single = (m == 1) & ~on  # m = 1: the extras run to the opposite vertex
    f = np.where(single, (e + 1) / np.maximum(extra, 1), f)
    # Both ends of every robot's segment in one inversion (an ellipse point: both the same).
    aa, bb = np.concatenate((a, a)), np.concatenate((b, b))
    t = angle_at_arc(
        np.concatenate((start + shift + spacing * i0, start + shift + spacing * i1)), aa, bb
    )
    ends = np.column_stack((aa * np.cos(t), bb * np.sin(t)))
    p0, p1 = ends[: len(a)], ends[len(a) :]
    p1 = np.where(single[:, None], -p0, p1)
    return p0 + f[:, None] * (p1 - p0)
