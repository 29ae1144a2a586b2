"""Exact equal-arc placement of formation slots on an ellipse (thesis §3.3.2, control-laws §6).

The formation of codes 12-14 is described by four numbers: the semi-axes a (along the virtual
centre's heading) and b, the number of positions on the ellipse poe, and shift, an arc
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
by chord. Arc length is exact: with x = a cos t, y = b sin t,

    a >= b:  s(t) = a [E(m) - E(pi/2 - t | m)],  m = 1 - b²/a²
    a <  b:  s(t) = b E(t | m'),                  m' = 1 - a²/b²

with scipy's `ellipeinc(phi, m)` / `ellipe(m)`, which take the PARAMETER m = k² (not the
modulus k). Perimeter P = 4 max(a, b) E(m).

Inverting s(t). A fresh placement runs every tick while a, b or shift ramp, and at 5-50 points
its cost is per-call overhead, not the elliptic integrals, so the inversion is built to need ONE
`ellipeinc` evaluation per target:

1. Symmetry (here). Every target is reduced to the first quarter and to the standard problem
   E(φ | m) = z E(m), φ in [0, π/2], z in [0, 1] (φ = π/2 − t for a >= b, φ = t for a < b),
   and mapped back by t, π − t, π + t, 2π − t. With shift = 0 the targets are the exact
   fractions (2k + o)/2m of the perimeter, reduced in integers, so mirror images share one
   solve (2 solves at m = 5, 12 at m = 50) and the vertices (z = 0, 1) need none; with a
   shift and even m the point t + π still shares the solve of t (m/2 solves).
2. The quarter problem (`controllers.ellipse_quarter`, compiled by Cython when installed): a
   start from closed-form Jacobi nodes, one exact evaluation and a fourth-order inverse-Taylor
   step accepted by an a-priori bound, and a bracketed finish for flat ellipses.

scipy's `ellipeinc` returns values off by 0.13-0.5 at single floats next to some Jacobi points
(scipy gh-19498): the quarter solver keeps clear of them; `arc_length` calls it directly and
inherits them.
"""

from __future__ import annotations

from functools import lru_cache
from math import isfinite, pi

import numpy as np
from scipy.special import cython_special, ellipe, ellipeinc

from controllers import ellipse_quarter

# The scalar form of scipy's cephes ellipe (identical values): a scalar ufunc call costs
# ~0.7 µs of dispatch, this ~0.1 µs.
_ellipe = cython_special.ellipe

TWO_PI = 2.0 * np.pi
HALF_PI = 0.5 * pi


def perimeter(a: float, b: float) -> float:
    """Exact perimeter of the ellipse with semi-axes a, b >= 0."""
    a, b = abs(float(a)), abs(float(b))
    big, small = max(a, b), min(a, b)
    if big == 0.0:
        return 0.0
    r = small / big
    return 4.0 * big * _ellipe(1.0 - r * r)


def arc_length(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Arc length from the +x vertex to parametric angle t (counter-clockwise), any real t."""
    t = np.asarray(t, dtype=float)
    a, b = abs(float(a)), abs(float(b))
    if max(a, b) == 0.0:
        return np.zeros_like(t)
    if a >= b:
        r = b / a
        m = 1.0 - r * r  # as `perimeter` and `ellipse_quarter.Quarter` round it
        return a * (ellipe(m) - ellipeinc(np.pi / 2 - t, m))
    r = a / b
    m = 1.0 - r * r
    return b * ellipeinc(t, m)


# --- arc targets <-> quarter problems ------------------------------------------------------
@lru_cache(maxsize=256)
def _symmetric_layout(
    m: int, a_major: bool
) -> tuple[tuple[float, ...], tuple[int, ...], tuple[int, ...]]:
    """`ellipse_quarter.symmetric_layout`, cached: it depends on m alone, not on a or b, so a
    placement for new a, b still solves every target."""
    return ellipse_quarter.symmetric_layout(m, a_major)


def angle_at_arc(s: np.ndarray, a: float, b: float, tol: float = 1e-14) -> np.ndarray:
    """Parametric angles t in [0, 2π) with arc_length(t) = s mod P, to |Δs| <= tol·P.

    Each s is reduced to the first quarter (see the module docstring), one reduced target
    per element (about 1 µs each compiled: meant for formation sizes, not for large arrays)."""
    a, b = abs(float(a)), abs(float(b))
    s = np.asarray(s, dtype=float)
    if not (isfinite(a) and isfinite(b)):
        return np.full_like(s, np.nan)
    if max(a, b) == 0.0:
        return np.zeros_like(s)
    quarter = ellipse_quarter.Quarter(a, b)
    p = 4.0 * quarter.big * quarter.eq  # the perimeter, from the quarter's E(m)
    with np.errstate(invalid="ignore"):  # s = ±inf: NaN, as before
        fractions = (np.mod(s, p).ravel() / p).tolist()
    reduced = [quarter.reduce(f) for f in fractions]
    phis = quarter.angles([z for _, z in reduced], tol)
    t_quarter = [HALF_PI - phi for phi in phis] if quarter.a_major else phis
    base = (0.0, pi, pi, TWO_PI)
    sign = (1.0, -1.0, 1.0, -1.0)
    t = np.array([base[q] + sign[q] * tq for (q, _), tq in zip(reduced, t_quarter, strict=True)])
    t[t >= TWO_PI] = 0.0  # 2π − t for t below half a float
    return t.reshape(s.shape)


def ellipse_points(a: float, b: float, m: int, shift: float = 0.0) -> np.ndarray:
    """The m positions on the ellipse (m, 2), following the thesis's start rules.

    Cached per (a, b, m, shift) (the parameters change rarely; a hit is a look-up and a copy);
    `ellipse_points_uncached` computes them afresh."""
    return _cached_points(float(a), float(b), int(m), float(shift)).copy()


@lru_cache(maxsize=4096)
def _cached_points(a: float, b: float, m: int, shift: float) -> np.ndarray:
    out = ellipse_points_uncached(a, b, m, shift)
    out.flags.writeable = False
    return out


def ellipse_points_uncached(a: float, b: float, m: int, shift: float = 0.0) -> np.ndarray:
    """`ellipse_points` without the cache (only the shift = 0 layout of m is cached).

    A non-finite a, b or shift gives NaN points (the previous code returned arbitrary finite
    ones; dynamic formation only calls with a finite shape)."""
    m = int(m)
    if m <= 0:
        return np.zeros((0, 2))
    a, b, shift = float(a), float(b), float(shift)
    if not (isfinite(a) and isfinite(b) and isfinite(shift)):
        return np.full((m, 2), np.nan)
    if a == 0.0 and b == 0.0:
        return np.zeros((m, 2))
    quarter = ellipse_quarter.Quarter(abs(a), abs(b))
    if shift == 0.0:
        return quarter.points(*_symmetric_layout(m, quarter.a_major), a, b)
    return quarter.shifted_points(a, b, m, shift)


def ellipse_slots(a: float, b: float, poe: int | float, n: int, shift: float = 0.0) -> np.ndarray:
    """Slot offsets (n, 2) in the virtual-centre frame (x along its heading), metres."""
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
