"""The ellipse as its first quarter, for `controllers.ellipse`: targets reduced to the quarter,
the quarter problem (φ in [0, π/2] with E(φ | m) = z E(m)) solved, and the points assembled.

Plain Python that Cython compiles when the package is installed (`setup.py`; Cython's "pure
Python mode": the `cython.*` annotations are C types when compiled, no-ops otherwise). It is
the one place where per-call overhead dominates a placement: interpreted, a solve is ~40 float
operations around one `ellipeinc` at ~15-25 ns each; compiled, the cephes integral itself
(~0.4 µs) is most of it. Both forms give the same values, bit for bit
(tests/controllers/test_ellipse_compiled.py): the same IEEE operations and the same libm and
cephes routines. Hence squares are written s * s: compiled, `s ** 2` becomes s * s, while
Python calls libm's pow, which is an ulp off at times.

The method (see `controllers.ellipse` for where the targets come from):

1. A start without integrals. sn, cn, dn and E at the Jacobi points F(φ | m) = jK/8 are
   closed-form in k' = min/max (half-argument and reflection formulas, the addition theorem of
   E). The points crowd toward the pointed vertex φ = π/2 (spacing ~k' there), where the
   inverse has its nearest complex singularity, so a cubic Hermite inverse interpolant on them
   (quintic for b/a < 1/12) is close enough for one evaluation down to b/a = 1/30 (measured).
2. One exact evaluation per target (scipy's scalar `cython_special.ellipeinc`, the same cephes
   code as the ufunc); a fourth-order inverse-Taylor step (Δ = dE/dφ = sqrt(1 − m sin²φ) and
   its derivatives are closed-form trig) leaves an error ~|x| (x/ρ)⁴, x the Newton step and ρ
   the distance to the zeros of Δ at π/2 ± i y0; the result is accepted without another
   integral when a bound on that is within the tolerance.
3. A safe finish. What is not accepted (b/a below ~1/30) goes on with the same step, or Newton,
   or bisection, inside a bracket each evaluation narrows, so b -> 0 still converges.
   b = 0 (E(φ | 1) = sin φ) and a = b (E(φ | 0) = φ) are closed-form.

scipy's `ellipeinc` returns values off by 0.13-0.5 at single floats next to some Jacobi points
(scipy gh-19498; about 9 % of the nodes here): see `_start` and `_solve` for how the inversion
keeps clear of them.
"""

from __future__ import annotations

from collections.abc import Sequence

import cython
import numpy as np
from cython.cimports.libc.math import asin, atan2, cos, fabs, log, nextafter, sin, sqrt

if cython.compiled:
    from cython.cimports.scipy.special.cython_special import ellipe as _ellipe
    from cython.cimports.scipy.special.cython_special import ellipeinc as _ellipeinc
else:
    from scipy.special.cython_special import ellipe as _ellipe
    from scipy.special.cython_special import ellipeinc as _ellipeinc

COMPILED: bool = cython.compiled
"""Whether this module runs compiled (False: the install could not build it, or a test loaded
the source on purpose)."""

_HALF_PI: cython.double = 1.5707963267948966

# k' below which the start interpolates with second derivatives too: the cubic Hermite start
# is good enough for one evaluation down to b/a = 1/14, the quintic down to 1/30 (measured).
QUINTIC_BELOW: cython.double = 1.0 / 12.0


@cython.cclass
class Quarter:
    """The ellipse with semi-axes a, b >= 0 as its first quarter: whether a >= b, the larger
    semi-axis `big`, the parameter m = 1 − (min/max)², k' = sqrt(1 − m) and E(m).

    A target at fraction f of the perimeter (counter-clockwise from the +x vertex) becomes a
    quadrant and z, the fraction of the quarter arc E(m) measured in φ: from the +y vertex for
    a >= b (φ = π/2 − t), from the +x vertex for a < b (φ = t)."""

    a_major = cython.declare(cython.bint, visibility="readonly")
    big = cython.declare(cython.double, visibility="readonly")
    m = cython.declare(cython.double, visibility="readonly")
    kp = cython.declare(cython.double, visibility="readonly")
    eq = cython.declare(cython.double, visibility="readonly")
    # E, sn, cn, dn at the Jacobi points F = jK/8, j = 0..8, once a target needs them
    _es = cython.declare(cython.double[9])
    _sn = cython.declare(cython.double[9])
    _cn = cython.declare(cython.double[9])
    _dn = cython.declare(cython.double[9])
    _have_nodes = cython.declare(cython.bint)

    def __init__(self, a: cython.double, b: cython.double) -> None:
        small: cython.double
        self.a_major = a >= b
        self.big, small = (a, b) if self.a_major else (b, a)
        self.m = 1.0 - (small / self.big) * (small / self.big)  # as `ellipse.perimeter` has it
        self.kp = sqrt(1.0 - self.m)  # k' of that m: the nodes then match ellipeinc(., m)
        self.eq = _ellipe(self.m)
        self._have_nodes = False

    @cython.cfunc
    def _nodes(self) -> cython.void:
        if not self._have_nodes:
            if not cython.compiled:  # lists: Cython's stand-in for C arrays is ~50x slower
                self._es, self._sn, self._cn, self._dn = [0.0] * 9, [0.0] * 9, [0.0] * 9, [0.0] * 9
            _fill_nodes(self.kp, self.m, self.eq, self._es, self._sn, self._cn, self._dn)
            self._have_nodes = True

    @cython.ccall
    def reduce(self, f: cython.double) -> tuple[cython.int, cython.double]:
        """(quadrant, z) of the target at fraction f in [0, 1] of the perimeter."""
        f4: cython.double = 4.0 * f
        if not f4 < 4.0:  # f == 1 after rounding (the start point), or NaN
            return 0, f if f != f else 1.0 if self.a_major else 0.0
        q: cython.int = int(f4)
        r: cython.double = f4 - q  # fraction of the quadrant's arc, counter-clockwise
        x: cython.double = 1.0 - r if q % 2 else r  # ... from the x axis
        return q, 1.0 - x if self.a_major else x

    def angles(self, zs: Sequence[float], tol: float = 1e-14) -> list[float]:
        """φ in [0, π/2] with E(φ | m) = z E(m) for each z in [0, 1], to |Δs| <= tol·P."""
        if self.m == 0.0:  # a circle: E(φ | 0) = φ
            return [_HALF_PI * z for z in zs]
        if self.m == 1.0:  # a segment (b = 0, or b/a below 1e-8): E(φ | 1) = sin φ, E(1) = 1
            return [asin(z) for z in zs]
        tol_e: cython.double = 4.0 * tol * self.eq
        y0: cython.double = log((1.0 + self.kp) / sqrt(self.m))  # Δ(π/2 ± i y0) = 0
        z: cython.double
        phis = []
        for z in zs:
            if 0.0 < z < 1.0:
                self._nodes()
                phis.append(_solve(self, z * self.eq, tol_e, y0 * y0))
            else:  # the vertices need no solve (NaN stays NaN)
                phis.append(0.0 if z <= 0.0 else _HALF_PI if z >= 1.0 else z)
        return phis

    def points(
        self,
        zs: Sequence[float],
        which: Sequence[int],
        quadrants: Sequence[int],
        a: float,
        b: float,
    ) -> np.ndarray:
        """The points (len(which), 2): point k solves zs[which[k]] in quadrants[k] (0-3,
        counter-clockwise from +x), (±X, ±Y) with (X, Y) = (a cos t, b sin t) at the quarter's
        t. a and b keep their signs (a mirrored formation)."""
        phis = self.angles(zs)
        n: cython.Py_ssize_t = len(which)
        out = np.empty((n, 2))
        view: cython.double[:, ::1] = out
        k: cython.Py_ssize_t
        q: cython.int
        phi: cython.double
        sp: cython.double
        cp: cython.double
        x: cython.double
        y: cython.double
        for k in range(n):
            phi = phis[which[k]]
            sp, cp = (1.0, 0.0) if phi == _HALF_PI else (sin(phi), cos(phi))
            x, y = (a * sp, b * cp) if self.a_major else (a * cp, b * sp)
            q = quadrants[k]
            view[k, 0] = -x if q == 1 or q == 2 else x
            view[k, 1] = -y if q >= 2 else y
        return out

    def shifted_points(self, a: float, b: float, count: cython.int, shift: float) -> np.ndarray:
        """The count positions on the ellipse for shift != 0 (see `ellipse.ellipse_points`):
        no mirror symmetry is left, but for even count the point half the perimeter on
        (t + π) is minus the point at t, so only the first half is solved."""
        p: cython.double = 4.0 * self.big * self.eq
        spacing: cython.double = p / count
        s0: cython.double = shift + (0.0 if (count % 2 == 1 or count == 2) else 0.5 * spacing)
        solved: cython.int = count // 2 if count % 2 == 0 else count
        k: cython.int
        q: cython.int
        z: cython.double
        zs = []
        quadrants = []
        for k in range(solved):
            q, z = self.reduce(((s0 + spacing * k) % p) / p)
            zs.append(z)
            quadrants.append(q)
        which = list(range(solved))
        if solved < count:  # the second half: the same targets, two quadrants on
            which += which
            quadrants += [(q + 2) % 4 for q in quadrants]
        return self.points(zs, which, quadrants, a, b)

    def jacobi_nodes(self) -> tuple[tuple[float, ...], tuple[tuple[float, float, float], ...]]:
        """E and (sn, cn, dn) at F(φ | m) = jK/8, j = 0..8 (see `_fill_nodes`; for tests)."""
        self._nodes()
        es, sn, cn, dn = self._es, self._sn, self._cn, self._dn
        return tuple([es[j] for j in range(9)]), tuple([(sn[j], cn[j], dn[j]) for j in range(9)])

    def start(self, e: float) -> float:
        """The φ that `_solve` evaluates first for E(φ | m) = e (for tests)."""
        self._nodes()
        return _start(self, e)[0]


def symmetric_layout(
    count: cython.int, a_major: cython.bint
) -> tuple[tuple[float, ...], tuple[int, ...], tuple[int, ...]]:
    """shift = 0: the distinct reduced targets z, and per point the index of its z and its
    quadrant (see `Quarter.points`).

    The targets are the exact fractions (2k + o)/2m of the perimeter (m = count, o = 1 for
    even m > 2), reduced in integers, so mirror images coincide exactly and share one solve."""
    o: cython.int = 0 if (count % 2 == 1 or count == 2) else 1
    den: cython.int = 2 * count
    k: cython.int
    q: cython.int
    r: cython.int
    num: cython.int
    index: dict = {}
    which = []
    quadrants = []
    for k in range(count):
        q, r = divmod(4 * (2 * k + o), den)
        num = den - r if q % 2 else r  # x = num/den from the x axis
        if a_major:
            num = den - num  # z = 1 − x
        which.append(index.setdefault(num, len(index)))
        quadrants.append(q)
    zs = tuple([n / den for n in index])
    return zs, tuple(which), tuple(quadrants)


@cython.cfunc
def _fill_nodes(
    kp: cython.double,
    m: cython.double,
    eq: cython.double,
    es: cython.p_double,
    sn: cython.p_double,
    cn: cython.p_double,
    dn: cython.p_double,
) -> cython.void:
    """E and (sn, cn, dn) at F(φ | m) = jK/8, j = 0..8, in closed form from k' = kp.

    K/2 is classical (sn² = 1/(1 + k'), dn² = k', E = (E(m) + 1 − k')/2); K/4, K/8 and 3K/8
    follow by the half-argument formulas, the rest by the reflection F -> K − F
    (sn -> cd, cn -> k' sd, dn -> k' nd, E -> E(m) − E + m sn cd). No integrals."""
    kp2: cython.double = kp * kp
    r: cython.double = sqrt(1.0 + kp)
    t: cython.double
    es[0], sn[0], cn[0], dn[0] = 0.0, 0.0, 1.0, 1.0
    es[8], sn[8], cn[8], dn[8] = eq, 1.0, 0.0, kp
    sn[4], dn[4] = 1.0 / r, sqrt(kp)
    cn[4], es[4] = dn[4] / r, 0.5 * (eq + 1.0 - kp)
    t = 1.0 + dn[4]  # half of K/2 -> K/4
    sn[2] = sqrt((1.0 - cn[4]) / t)
    cn[2] = sqrt((dn[4] + cn[4]) / t)
    dn[2] = sqrt((kp2 + dn[4] + m * cn[4]) / t)
    es[2] = 0.5 * (es[4] + m * sn[2] * sn[2] * sn[4])
    sn[6], cn[6], dn[6] = cn[2] / dn[2], kp * sn[2] / dn[2], kp / dn[2]  # reflect K/4 -> 3K/4
    es[6] = eq - es[2] + m * sn[2] * sn[6]
    t = 1.0 + dn[2]  # half of K/4 -> K/8
    sn[1] = sqrt((1.0 - cn[2]) / t)
    cn[1] = sqrt((dn[2] + cn[2]) / t)
    dn[1] = sqrt((kp2 + dn[2] + m * cn[2]) / t)
    es[1] = 0.5 * (es[2] + m * sn[1] * sn[1] * sn[2])
    t = 1.0 + dn[6]  # half of 3K/4 -> 3K/8
    sn[3] = sqrt((1.0 - cn[6]) / t)
    cn[3] = sqrt((dn[6] + cn[6]) / t)
    dn[3] = sqrt((kp2 + dn[6] + m * cn[6]) / t)
    es[3] = 0.5 * (es[6] + m * sn[3] * sn[3] * sn[6])
    sn[5], cn[5], dn[5] = cn[3] / dn[3], kp * sn[3] / dn[3], kp / dn[3]  # reflect 3K/8 -> 5K/8
    es[5] = eq - es[3] + m * sn[3] * sn[5]
    sn[7], cn[7], dn[7] = cn[1] / dn[1], kp * sn[1] / dn[1], kp / dn[1]  # reflect K/8 -> 7K/8
    es[7] = eq - es[1] + m * sn[1] * sn[7]


@cython.cfunc
def _start(q: Quarter, e: cython.double) -> tuple[cython.double, cython.double, cython.double]:
    """A start φ for E(φ | m) = e and the Jacobi interval [lo, hi] that holds the root.

    φ is the cubic (or quintic) Hermite interpolant of the inverse φ(E) on the Jacobi interval
    holding e, from φ and dφ/dE = 1/Δ (and d²φ/dE² = m sn cn/Δ⁴) at both ends, kept strictly
    inside it: scipy's `ellipeinc` is off by up to 0.5 AT some Jacobi points (scipy gh-19498:
    its Landen iteration lands on an odd multiple of π/2), one float to either side it is
    right. If e is a node's E, the node is the answer (lo == hi) and needs no evaluation."""
    es: cython.p_double = q._es
    sn: cython.p_double = q._sn
    cn: cython.p_double = q._cn
    dn: cython.p_double = q._dn
    m: cython.double = q.m
    j: cython.int = 7
    while j > 0 and es[j] > e:  # the last node at or below e (e == E(m) -> interval 7)
        j -= 1
    y0: cython.double = atan2(sn[j], cn[j])
    y1: cython.double = atan2(sn[j + 1], cn[j + 1])
    h: cython.double = es[j + 1] - es[j]
    t: cython.double
    u: cython.double
    y: cython.double
    d0sq: cython.double
    d1sq: cython.double
    if e == es[j]:
        return y0, y0, y0
    if h <= 0.0:  # the nodes coincide in floating point (b/a ~ 1e-8 and flatter)
        return 0.5 * (y0 + y1), 0.0, _HALF_PI
    t = (e - es[j]) / h
    if q.kp < QUINTIC_BELOW:
        d0sq = dn[j] * dn[j]
        d1sq = dn[j + 1] * dn[j + 1]
        y = _quintic_hermite(
            t,
            h,
            y0,
            y1,
            1.0 / dn[j],
            1.0 / dn[j + 1],
            m * sn[j] * cn[j] / (d0sq * d0sq),
            m * sn[j + 1] * cn[j + 1] / (d1sq * d1sq),
        )
    else:  # cubic Hermite basis: values u²(1 + 2t), t²(3 − 2t); slopes t u², −t² u
        u = 1.0 - t
        y = y0 + t * t * (3.0 - 2.0 * t) * (y1 - y0) + h * t * u * (u / dn[j] - t / dn[j + 1])
    if not y0 < y < y1:  # the root lies in (y0, y1): interpolate linearly instead
        y = min(max(y0 + t * (y1 - y0), nextafter(y0, y1)), nextafter(y1, y0))
    return y, y0, y1


@cython.cfunc
def _quintic_hermite(
    t: cython.double,
    h: cython.double,
    y0: cython.double,
    y1: cython.double,
    p0: cython.double,
    p1: cython.double,
    q0: cython.double,
    q1: cython.double,
) -> cython.double:
    """The quintic Hermite interpolant at t in [0, 1] of an interval of length h, from values
    y, slopes p and second derivatives q at both ends. The basis, factored: values
    1 − t³(10 − 15t + 6t²) and t³(10 − 15t + 6t²), slopes t u²(1 + 2t − 3t²) and
    −t³u(4 − 3t), second derivatives t²u³/2 and t³u²/2 (u = 1 − t)."""
    u: cython.double = 1.0 - t
    right: cython.double = (y1 - y0) * t * (10.0 - 15.0 * t + 6.0 * t * t) - h * p1 * t * u * (
        4.0 - 3.0 * t
    )
    curve: cython.double = 0.5 * h * h * u * u * (q0 * u + q1 * t)
    return y0 + h * p0 * t * u * u * (1.0 + 2.0 * t - 3.0 * t * t) + t * t * (right + curve)


@cython.cfunc
def _series_step(
    phi: cython.double, g: cython.double, m: cython.double, y0sq: cython.double
) -> tuple[cython.double, cython.double, cython.double]:
    """Fourth-order inverse-Taylor step for E(φ + δ) = E(φ) + g.

    With x = g/Δ and u, v, w the first three derivatives of Δ over Δ (closed-form trig;
    w = −u(4 + 3v)), δ = x − u x²/2 + (3u² − v) x³/6 − (15u³ − 10uv + w) x⁴/24. Returns φ + δ,
    a bound 8 |g| (x/ρ)⁴ on the error left in E (the next term is ~Δ |x| (x/ρ)⁴ = |g| (x/ρ)⁴;
    8 is a margin: without it the bound held in 20000 sampled cases but one, by 7 %) and
    r² = (x/ρ)², where ρ² = (π/2 − φ)² + y0sq is the squared distance to the zeros of Δ at
    π/2 ± i y0, the series' radius.
    """
    s: cython.double = sin(phi)
    c: cython.double = cos(phi)
    ms: cython.double = m * s
    dd: cython.double = 1.0 - ms * s  # Δ²
    u: cython.double = -ms * c / dd
    v: cython.double = m * (s * s - c * c) / dd - u * u
    x: cython.double = g / sqrt(dd)
    x3: cython.double = (3.0 * u * u - v) / 6.0 - x * u * (15.0 * u * u - 13.0 * v - 4.0) / 24.0
    delta: cython.double = x * (1.0 + x * (-0.5 * u + x * x3))
    hp: cython.double = _HALF_PI - phi
    r2: cython.double = x * x / (hp * hp + y0sq)
    return phi + delta, 8.0 * fabs(g) * r2 * r2, r2


@cython.cfunc
def _solve(
    q: Quarter, e: cython.double, tol_e: cython.double, y0sq: cython.double
) -> cython.double:
    """φ with E(φ | m) = e, to |ΔE| <= tol_e, from the Jacobi start.

    Per evaluation: the series step if its bound is met (done), else the step if trusted,
    else Newton, else bisection, inside [lo, hi], which each evaluation narrows. From the
    Jacobi start one evaluation does for b/a >= 1/30; flat ellipses take a few more. A wrong
    value from scipy (see `_start`) is never accepted (its step is not trusted) but may close
    the bracket on the wrong side; a bracket that closes with the residual still above the
    tolerance is therefore opened again, once, 1e-9 beside (scipy's wrong values are single
    floats). 200 evaluations at most: bisection alone closes a bracket in 60."""
    phi: cython.double
    lo: cython.double
    hi: cython.double
    m: cython.double = q.m
    phi, lo, hi = _start(q, e)
    if lo == hi:  # e is a node's E and phi the answer
        return phi
    retry: cython.bint = True
    g: cython.double
    new: cython.double
    bound: cython.double
    r2: cython.double
    trusted: cython.bint
    s: cython.double
    for _ in range(200):
        g = e - _ellipeinc(phi, m)
        if g > 0.0:
            lo = phi
        elif g < 0.0:
            hi = phi
        new, bound, r2 = _series_step(phi, g, m, y0sq)
        trusted = r2 < 0.0625 and lo <= new <= hi
        if trusted and (bound <= tol_e or fabs(g) <= tol_e):
            return new
        if fabs(g) <= tol_e:
            return phi
        if hi - lo <= 4e-16:
            if not retry:
                return phi
            retry = False
            phi, lo, hi = (phi - 1e-9 if phi > 1.0 else phi + 1e-9), 0.0, _HALF_PI
            continue
        if not trusted:
            s = sin(phi)
            new = phi + g / sqrt(1.0 - m * (s * s))
            if not lo < new < hi:
                new = 0.5 * (lo + hi)
        phi = new
    return phi
