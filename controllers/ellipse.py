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
its cost is per-call overhead (~0.2 µs per scalar `ellipeinc`, ~15 ns per Python float
operation), not the elliptic integrals, so the inversion is built to need ONE `ellipeinc`
evaluation per target:

1. Symmetry. Every target is reduced to the first quarter and to the standard problem
   E(φ | m) = z E(m), φ in [0, π/2], z in [0, 1] (φ = π/2 − t for a >= b, φ = t for a < b),
   and mapped back by t, π − t, π + t, 2π − t. With shift = 0 the targets are the exact
   fractions (2k + o)/2m of the perimeter, reduced in integers, so mirror images share one
   solve (2 solves at m = 5, 12 at m = 50) and the vertices (z = 0, 1) need none; with a
   shift and even m the point t + π still shares the solve of t (m/2 solves).
2. A start without integrals. sn, cn, dn and E at the Jacobi points F(φ | m) = jK/8 are
   closed-form in k' = min/max (half-argument and reflection formulas, the addition theorem of
   E). The points crowd toward the pointed vertex φ = π/2 (spacing ~k' there), where the
   inverse has its nearest complex singularity, so a cubic Hermite inverse interpolant on them
   (quintic for b/a < 1/12) is close enough for one evaluation down to b/a = 1/30 (measured).
3. One exact evaluation per target (scipy's scalar `cython_special.ellipeinc`: the same cephes
   code and values as the ufunc, without its ~0.7 µs dispatch); a fourth-order
   inverse-Taylor step (Δ = dE/dφ = sqrt(1 − m sin²φ) and its derivatives are closed-form trig)
   leaves an error ~|x| (x/ρ)⁴, x the Newton step and ρ the distance to the zeros of Δ at
   π/2 ± i y0; the result is accepted without another integral when a bound on that is within
   the tolerance.
4. A safe finish. What is not accepted (b/a below ~1/30) goes on with the same step, or Newton,
   or bisection, inside a bracket each evaluation narrows, so b -> 0 still converges.
   b = 0 (E(φ | 1) = sin φ) and a = b (E(φ | 0) = φ) are closed-form.

scipy's `ellipeinc` returns values off by 0.13-0.5 at single floats next to some Jacobi points
(scipy gh-19498; about 9 % of the nodes here): see `_start` and `_refine` for how the inversion
keeps clear of them. `arc_length` calls it directly and inherits them.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Sequence
from functools import lru_cache
from math import asin, atan2, cos, isfinite, log, nextafter, pi, sin, sqrt

import numpy as np
from scipy.special import cython_special, ellipe, ellipeinc

# Scalar forms of the same cephes routines (identical values): a scalar ufunc call costs
# ~0.7 µs of dispatch, these ~0.03-0.2 µs.
_ellipe = cython_special.ellipe
_ellipeinc = cython_special.ellipeinc

TWO_PI = 2.0 * np.pi
HALF_PI = 0.5 * pi

# E at the Jacobi points F = jK/8, j = 0..8, and (sn, cn, dn) there.
_Nodes = tuple[tuple[float, ...], tuple[tuple[float, float, float], ...]]


def perimeter(a: float, b: float) -> float:
    """Exact perimeter of the ellipse with semi-axes a, b >= 0."""
    a, b = abs(float(a)), abs(float(b))
    big, small = max(a, b), min(a, b)
    if big == 0.0:
        return 0.0
    return 4.0 * big * _ellipe(1.0 - (small / big) ** 2)


def arc_length(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Arc length from the +x vertex to parametric angle t (counter-clockwise), any real t."""
    t = np.asarray(t, dtype=float)
    a, b = abs(float(a)), abs(float(b))
    if max(a, b) == 0.0:
        return np.zeros_like(t)
    if a >= b:
        m = 1.0 - (b / a) ** 2
        return a * (ellipe(m) - ellipeinc(np.pi / 2 - t, m))
    m = 1.0 - (a / b) ** 2
    return b * ellipeinc(t, m)


# --- the quarter problem E(φ | m) = z E(m) ---------------------------------------------------
def _jacobi_nodes(kp: float, m: float, eq: float) -> _Nodes:
    """E and (sn, cn, dn) at F(φ | m) = jK/8, j = 0..8, in closed form from k' = kp.

    K/2 is classical (sn² = 1/(1 + k'), dn² = k', E = (E(m) + 1 − k')/2); K/4, K/8 and 3K/8
    follow by the half-argument formulas, the rest by the reflection F -> K − F
    (sn -> cd, cn -> k' sd, dn -> k' nd, E -> E(m) − E + m sn cd). About 1 µs, no integrals.
    """
    kp2 = kp * kp
    r = sqrt(1.0 + kp)
    s4, d4 = 1.0 / r, sqrt(kp)
    c4, e4 = d4 / r, 0.5 * (eq + 1.0 - kp)
    t = 1.0 + d4  # half of K/2 -> K/4
    s2, c2, d2 = sqrt((1.0 - c4) / t), sqrt((d4 + c4) / t), sqrt((kp2 + d4 + m * c4) / t)
    e2 = 0.5 * (e4 + m * s2 * s2 * s4)
    s6, c6, d6 = c2 / d2, kp * s2 / d2, kp / d2  # reflect K/4 -> 3K/4
    e6 = eq - e2 + m * s2 * s6
    t = 1.0 + d2  # half of K/4 -> K/8
    s1, c1, d1 = sqrt((1.0 - c2) / t), sqrt((d2 + c2) / t), sqrt((kp2 + d2 + m * c2) / t)
    e1 = 0.5 * (e2 + m * s1 * s1 * s2)
    t = 1.0 + d6  # half of 3K/4 -> 3K/8
    s3, c3, d3 = sqrt((1.0 - c6) / t), sqrt((d6 + c6) / t), sqrt((kp2 + d6 + m * c6) / t)
    e3 = 0.5 * (e6 + m * s3 * s3 * s6)
    s5, c5, d5 = c3 / d3, kp * s3 / d3, kp / d3  # reflect 3K/8 -> 5K/8
    s7, c7, d7 = c1 / d1, kp * s1 / d1, kp / d1  # reflect K/8 -> 7K/8
    es = (0.0, e1, e2, e3, e4, eq - e3 + m * s3 * s5, e6, eq - e1 + m * s1 * s7, eq)
    scd = (
        (0.0, 1.0, 1.0),
        (s1, c1, d1),
        (s2, c2, d2),
        (s3, c3, d3),
        (s4, c4, d4),
        (s5, c5, d5),
        (s6, c6, d6),
        (s7, c7, d7),
        (1.0, 0.0, kp),
    )
    return es, scd


# k' below which the start interpolates with second derivatives too: the cubic Hermite start
# is good enough for one evaluation down to b/a = 1/14, the quintic down to 1/30 (measured).
_QUINTIC_BELOW = 1.0 / 12.0


def _start(e: float, nodes: _Nodes, m: float, quintic: bool) -> tuple[float, float, float]:
    """A start φ for E(φ | m) = e and the Jacobi interval [lo, hi] that holds the root.

    φ is the cubic (or quintic) Hermite interpolant of the inverse φ(E) on the Jacobi interval
    holding e, from φ and dφ/dE = 1/Δ (and d²φ/dE² = m sn cn/Δ⁴) at both ends, kept strictly
    inside it: scipy's `ellipeinc` is off by up to 0.5 AT some Jacobi points (scipy gh-19498:
    its Landen iteration lands on an odd multiple of π/2), one float to either side it is
    right. If e is a node's E, the node is the answer (lo == hi) and needs no evaluation."""
    es, scd = nodes
    j = bisect_right(es, e) - 1
    if j > 7:  # e == E(m) after rounding
        j = 7
    e0 = es[j]
    s0, c0, d0 = scd[j]
    s1, c1, d1 = scd[j + 1]
    y0, y1 = atan2(s0, c0), atan2(s1, c1)
    h = es[j + 1] - e0
    if e == e0:
        return y0, y0, y0
    if h <= 0.0:  # the nodes coincide in floating point (b/a ~ 1e-8 and flatter)
        return 0.5 * (y0 + y1), 0.0, HALF_PI
    t = (e - e0) / h
    if quintic:
        q0, q1 = m * s0 * c0 / (d0 * d0) ** 2, m * s1 * c1 / (d1 * d1) ** 2
        y = _quintic_hermite(t, h, y0, y1, 1.0 / d0, 1.0 / d1, q0, q1)
    else:  # cubic Hermite basis: values u²(1 + 2t), t²(3 − 2t); slopes t u², −t² u
        u = 1.0 - t
        y = y0 + t * t * (3.0 - 2.0 * t) * (y1 - y0) + h * t * u * (u / d0 - t / d1)
    if not y0 < y < y1:  # the root lies in (y0, y1): interpolate linearly instead
        y = min(max(y0 + t * (y1 - y0), nextafter(y0, y1)), nextafter(y1, y0))
    return y, y0, y1


def _quintic_hermite(
    t: float, h: float, y0: float, y1: float, p0: float, p1: float, q0: float, q1: float
) -> float:
    """The quintic Hermite interpolant at t in [0, 1] of an interval of length h, from values
    y, slopes p and second derivatives q at both ends. The basis, factored: values
    1 − t³(10 − 15t + 6t²) and t³(10 − 15t + 6t²), slopes t u²(1 + 2t − 3t²) and
    −t³u(4 − 3t), second derivatives t²u³/2 and t³u²/2 (u = 1 − t)."""
    u = 1.0 - t
    right = (y1 - y0) * t * (10.0 - 15.0 * t + 6.0 * t * t) - h * p1 * t * u * (4.0 - 3.0 * t)
    curve = 0.5 * h * h * u * u * (q0 * u + q1 * t)
    return y0 + h * p0 * t * u * u * (1.0 + 2.0 * t - 3.0 * t * t) + t * t * (right + curve)


def _series_step(phi: float, g: float, m: float, y0sq: float) -> tuple[float, float, float]:
    """Fourth-order inverse-Taylor step for E(φ + δ) = E(φ) + g.

    With x = g/Δ and u, v, w the first three derivatives of Δ over Δ (closed-form trig;
    w = −u(4 + 3v)), δ = x − u x²/2 + (3u² − v) x³/6 − (15u³ − 10uv + w) x⁴/24. Returns φ + δ,
    a bound 8 |g| (x/ρ)⁴ on the error left in E (the next term is ~Δ |x| (x/ρ)⁴ = |g| (x/ρ)⁴;
    8 is a margin: without it the bound held in 20000 sampled cases but one, by 7 %) and
    r² = (x/ρ)², where ρ² = (π/2 − φ)² + y0sq is the squared distance to the zeros of Δ at
    π/2 ± i y0, the series' radius.
    """
    s = sin(phi)
    c = cos(phi)
    ms = m * s
    dd = 1.0 - ms * s  # Δ²
    u = -ms * c / dd
    v = m * (s * s - c * c) / dd - u * u
    x = g / sqrt(dd)
    x3 = (3.0 * u * u - v) / 6.0 - x * u * (15.0 * u * u - 13.0 * v - 4.0) / 24.0
    delta = x * (1.0 + x * (-0.5 * u + x * x3))
    hp = HALF_PI - phi
    r2 = x * x / (hp * hp + y0sq)
    return phi + delta, 8.0 * abs(g) * r2 * r2, r2


def _refine(
    phis: list[float],
    todo: list[tuple[int, float, float, float, float, bool]],
    m: float,
    tol_e: float,
    y0sq: float,
) -> None:
    """Solve each (index, φ, lo, hi, e, retry) of todo into phis[index].

    Per round one `ellipeinc` evaluation per target, then per target: the series step if
    its bound is met (done), else the step if trusted, else Newton, else bisection, inside
    [lo, hi], which each evaluation narrows. From the Jacobi start one round does for
    b/a >= 1/30; flat ellipses take a few more. A wrong value from scipy (see `_start`) is
    never accepted (its step is not trusted) but may close the bracket on the wrong side; a
    bracket that closes with the residual still above the tolerance is therefore opened
    again, once."""
    for _ in range(200):
        vals = [_ellipeinc(item[1], m) for item in todo]
        left = []
        for (i, phi, lo, hi, e, retry), val in zip(todo, vals, strict=True):
            g = e - val
            if g > 0.0:
                lo = phi
            elif g < 0.0:
                hi = phi
            new, bound, r2 = _series_step(phi, g, m, y0sq)
            trusted = r2 < 0.0625 and lo <= new <= hi
            if trusted and (bound <= tol_e or abs(g) <= tol_e):
                phis[i] = new
            elif abs(g) <= tol_e:
                phis[i] = phi
            elif hi - lo <= 4e-16:
                if retry:  # 1e-9 beside: scipy's wrong values are single floats
                    left.append(
                        (i, phi - 1e-9 if phi > 1.0 else phi + 1e-9, 0.0, HALF_PI, e, False)
                    )
                else:
                    phis[i] = phi
            else:
                if not trusted:
                    new = phi + g / sqrt(1.0 - m * sin(phi) ** 2)
                    if not lo < new < hi:
                        new = 0.5 * (lo + hi)
                left.append((i, new, lo, hi, e, retry))
        if not left:
            return
        todo = left
    for i, phi, *_ in todo:  # 200 rounds: bisection alone closes a bracket in 60
        phis[i] = phi


def _quarter_angles(
    zs: Sequence[float], kp: float, m: float, eq: float, tol_e: float
) -> list[float]:
    """φ in [0, π/2] with E(φ | m) = z E(m) for each z in [0, 1], to |ΔE| <= tol_e."""
    if m == 0.0:  # a circle: E(φ | 0) = φ
        return [HALF_PI * z for z in zs]
    if m == 1.0:  # a segment (b = 0, or b/a below 1e-8): E(φ | 1) = sin φ, E(1) = 1
        return [asin(z) for z in zs]
    phis = []
    todo = []
    nodes = None
    for i, z in enumerate(zs):
        if 0.0 < z < 1.0:
            if nodes is None:
                nodes = _jacobi_nodes(kp, m, eq)
            e = z * eq
            phi, lo, hi = _start(e, nodes, m, kp < _QUINTIC_BELOW)
            if lo != hi:  # else e is a node's E and phi the answer
                todo.append((i, phi, lo, hi, e, True))
        else:  # the vertices need no solve (NaN stays NaN)
            phi = 0.0 if z <= 0.0 else HALF_PI if z >= 1.0 else z
        phis.append(phi)
    if todo:
        y0 = log((1.0 + kp) / sqrt(m))  # Δ(π/2 ± i y0) = 0
        _refine(phis, todo, m, tol_e, y0 * y0)
    return phis


# --- arc targets <-> quarter problems ------------------------------------------------------
class _Quarter:
    """The ellipse as its first quarter: |a| >= |b| or not, the larger semi-axis, k', m, E(m).

    A target's reduced z is the fraction of the quarter arc E(m) measured in φ: from the +y
    vertex for a >= b (φ = π/2 − t), from the +x vertex for a < b (φ = t)."""

    __slots__ = ("a_major", "big", "kp", "m", "eq")

    def __init__(self, a: float, b: float) -> None:
        self.a_major = a >= b
        self.big, small = (a, b) if self.a_major else (b, a)
        self.m = 1.0 - (small / self.big) ** 2  # as `perimeter` and `arc_length` round it
        self.kp = sqrt(1.0 - self.m)  # k' of that m: the nodes then match ellipeinc(., m)
        self.eq = _ellipe(self.m)

    def reduce(self, f: float) -> tuple[int, float]:
        """(quadrant, z) of the target at fraction f in [0, 1] of the perimeter."""
        f4 = 4.0 * f
        if not f4 < 4.0:  # f == 1 after rounding (the start point), or NaN
            return 0, f if f != f else 1.0 if self.a_major else 0.0
        q = int(f4)
        r = f4 - q  # fraction of the quadrant's arc, counter-clockwise
        x = 1.0 - r if q % 2 else r  # ... from the x axis
        return q, 1.0 - x if self.a_major else x

    def angles(self, zs: Sequence[float], tol: float = 1e-14) -> list[float]:
        """φ for each reduced target, to |Δs| <= tol·P."""
        return _quarter_angles(zs, self.kp, self.m, self.eq, 4.0 * tol * self.eq)

    def units(self, phis: list[float], a: float, b: float) -> list[float]:
        """[X, −X, Y, −Y] per φ, (X, Y) = (a cos t, b sin t) at the quarter's angle t."""
        out: list[float] = []
        for phi in phis:
            sp, cp = (1.0, 0.0) if phi == HALF_PI else (sin(phi), cos(phi))
            x, y = (a * sp, b * cp) if self.a_major else (a * cp, b * sp)
            out += (x, -x, y, -y)
        return out


# Per quadrant q, the offsets of (±X, ±Y) in the four `_Quarter.units` of a reduced target.
_UNIT_OFFSETS = ((0, 2), (1, 2), (1, 3), (0, 3))


@lru_cache(maxsize=256)
def _symmetric_layout(m: int, a_major: bool) -> tuple[tuple[float, ...], np.ndarray]:
    """shift = 0: the distinct reduced targets z and, for the flat (2m,) output, the index of
    each coordinate into `_Quarter.units`.

    The targets are the exact fractions (2k + o)/2m of the perimeter (o = 1 for even m > 2),
    reduced in integers, so mirror images coincide exactly. The layout depends on m alone,
    not on a or b, hence the cache: a placement for new a, b still solves every target."""
    o = 0 if (m % 2 == 1 or m == 2) else 1
    den = 2 * m
    index: dict[int, int] = {}
    take: list[int] = []
    for k in range(m):
        q, r = divmod(4 * (2 * k + o), den)
        num = den - r if q % 2 else r  # x = num/den from the x axis
        if a_major:
            num = den - num  # z = 1 − x
        i = 4 * index.setdefault(num, len(index))
        dx, dy = _UNIT_OFFSETS[q]
        take += (i + dx, i + dy)
    zs = tuple(num / den for num in index)
    return zs, np.array(take, dtype=np.intp)


def angle_at_arc(s: np.ndarray, a: float, b: float, tol: float = 1e-14) -> np.ndarray:
    """Parametric angles t in [0, 2π) with arc_length(t) = s mod P, to |Δs| <= tol·P.

    Each s is reduced to the first quarter (see the module docstring), one reduced target
    per element (about 2 µs each: meant for formation sizes, not for large arrays)."""
    a, b = abs(float(a)), abs(float(b))
    s = np.asarray(s, dtype=float)
    if not (isfinite(a) and isfinite(b)):
        return np.full_like(s, np.nan)
    p = perimeter(a, b)
    if p == 0.0:
        return np.zeros_like(s)
    quarter = _Quarter(a, b)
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

    Cached per (a, b, m, shift) (the parameters change rarely; a hit costs about 0.4 µs);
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
    quarter = _Quarter(abs(a), abs(b))
    if shift == 0.0:
        zs, take = _symmetric_layout(m, quarter.a_major)
        units = quarter.units(quarter.angles(zs), a, b)
        return np.array(units).take(take).reshape(m, 2)
    return _shifted_points(quarter, a, b, m, shift)


def _shifted_points(quarter: _Quarter, a: float, b: float, m: int, shift: float) -> np.ndarray:
    """Points for shift != 0: no mirror symmetry left, but for even m the point half the
    perimeter on (t + π) is minus the point at t, so only the first half is solved."""
    p = 4.0 * quarter.big * quarter.eq
    spacing = p / m
    s0 = shift + (0.0 if (m % 2 == 1 or m == 2) else 0.5 * spacing)
    solved = m // 2 if m % 2 == 0 else m
    reduced = [quarter.reduce(((s0 + spacing * k) % p) / p) for k in range(solved)]
    units = quarter.units(quarter.angles([z for _, z in reduced]), a, b)
    out: list[float] = []
    for k, (q, _) in enumerate(reduced):
        dx, dy = _UNIT_OFFSETS[q]
        out += (units[4 * k + dx], units[4 * k + dy])
    points = np.array(out).reshape(solved, 2)
    return np.concatenate((points, -points)) if solved < m else points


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
