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


def _axes(a: float, b: float) -> tuple[float, float, bool]:
    """(the larger semi-axis, the parameter m = 1 − (min/max)², whether a >= b)."""
    a, b = abs(float(a)), abs(float(b))
    big, small = max(a, b), min(a, b)
    r = small / big
    return big, 1.0 - r * r, a >= b


def _ellipe_inc(phi: np.ndarray, m: float, complete: float) -> np.ndarray:
    """E(φ | m) for any real φ (rad), 0 <= m <= 1, `complete` = E(m): Carlson's form on
    φ reduced to [−π/2, π/2], plus 2E(m) per half turn (E(φ + π) = E(φ) + 2E(m))."""
    turns = np.round(phi / np.pi)
    phi = phi - turns * np.pi
    s, c = np.sin(phi), np.cos(phi)
    if m == 1.0:  # a segment: E(φ | 1) = sin φ on the reduced range
        part = s
    else:
        x, y = c * c, 1.0 - m * s * s
        part = s * elliprf(x, y, 1.0) - (m / 3.0) * s**3 * elliprd(x, y, 1.0)
    return 2.0 * turns * complete + part


def perimeter(a: float, b: float) -> float:
    """Exact perimeter (m) of the ellipse with semi-axes a, b (m)."""
    if max(abs(a), abs(b)) == 0.0:
        return 0.0
    big, m, _ = _axes(a, b)
    return 4.0 * big * float(ellipe(m))


def arc_length(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Arc length (m) from the +x vertex to parametric angle t (rad), counter-clockwise,
    for any real t."""
    t = np.asarray(t, dtype=float)
    if max(abs(a), abs(b)) == 0.0:
        return np.zeros_like(t)
    big, m, a_major = _axes(a, b)
    complete = float(ellipe(m))
    if a_major:
        return big * (complete - _ellipe_inc(np.pi / 2 - t, m, complete))
    return big * _ellipe_inc(t, m, complete)


def angle_at_arc(s: np.ndarray, a: float, b: float, tol: float = 1e-13) -> np.ndarray:
    """Parametric angles t in [0, 2π) (rad) with arc_length(t) = s mod P, to |Δs| <= tol·P."""
    s = np.asarray(s, dtype=float)
    if not (np.isfinite(a) and np.isfinite(b)):
        return np.full_like(s, np.nan)
    if max(abs(a), abs(b)) == 0.0:
        return np.zeros_like(s)
    a, b = abs(float(a)), abs(float(b))
    p = perimeter(a, b)
    with np.errstate(invalid="ignore"):  # s = ±inf: NaN
        target = np.mod(s, p)
    t = TWO_PI * target / p  # exact for a circle, close otherwise
    lo, hi = np.zeros_like(t), np.full_like(t, TWO_PI)
    for _ in range(100):
        miss = arc_length(t, a, b) - target
        done = ~(np.abs(miss) > tol * p)  # NaN targets are done too
        if done.all():
            break
        lo = np.where(miss < 0, t, lo)
        hi = np.where(miss > 0, t, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = t - miss / np.hypot(a * np.sin(t), b * np.cos(t))
        inside = (newton > lo) & (newton < hi)
        t = np.where(done, t, np.where(inside, newton, 0.5 * (lo + hi)))
    return np.where(t >= TWO_PI, 0.0, t)


def ellipse_points(a: float, b: float, m: int, shift: float = 0.0) -> np.ndarray:
    """The m positions (m, 2) in m on the ellipse, following the thesis's start rules.

    A non-finite a, b or shift gives NaN points; negative a or b mirror the formation."""
    m = int(m)
    if m <= 0:
        return np.zeros((0, 2))
    a, b, shift = float(a), float(b), float(shift)
    if not (np.isfinite(a) and np.isfinite(b) and np.isfinite(shift)):
        return np.full((m, 2), np.nan)
    p = perimeter(a, b)
    start = 0.0 if (m % 2 == 1 or m == 2) else 0.5 * p / m
    t = angle_at_arc(start + shift + p / m * np.arange(m), a, b)
    return np.column_stack((a * np.cos(t), b * np.sin(t)))


def ellipse_slots(a: float, b: float, poe: int | float, n: int, shift: float = 0.0) -> np.ndarray:
    """Slot offsets (n, 2) in m in the virtual-centre frame (x along its heading)."""
    n = int(n)
    if n <= 0:
        return np.zeros((0, 2))
    poe = max(1, int(round(float(poe))))
    m = min(poe, n)
    on = ellipse_points(a, b, m, shift)
    extra = n - m
    if extra == 0:
        return on
    slots = [on]
    if m == 1:
        far = -on[0]
        f = (np.arange(1, extra + 1) / extra)[:, None]
        slots.append(on[0] + f * (far - on[0]))
        return np.vstack(slots)
    chords = 1 if m == 2 else m
    per = np.full(chords, extra // chords)
    per[: extra % chords] += 1
    for c in range(chords):
        q = int(per[c])
        if q == 0:
            continue
        p0, p1 = on[c], on[(c + 1) % m]
        f = (np.arange(1, q + 1) / (q + 1))[:, None]
        slots.append(p0 + f * (p1 - p0))
    return np.vstack(slots)
