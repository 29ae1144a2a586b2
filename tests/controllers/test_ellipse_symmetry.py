"""The quarter-reduced arc inversion of `controllers.ellipse` against the previous implementation.

The reference is the previous module's slow-but-sure path: Newton on s(t) kept inside a
bisection bracket over [0, 2π], from t = 2πs/P, to |Δs| <= 1e-15 P. The new path reduces the
targets to the first quarter (shift = 0: exact mirror images; even m: t + π), starts from the
closed-form Jacobi nodes and needs one `ellipeinc` call for b/a >= 1/30.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import ellipeinc, ellipj, ellipk

from controllers import ellipse_quarter
from controllers.ellipse import (
    angle_at_arc,
    arc_length,
    ellipse_points,
    ellipse_points_uncached,
    ellipse_slots,
    perimeter,
)


def reference_angles(s: np.ndarray, a: float, b: float) -> np.ndarray:
    """t in [0, 2π) with arc_length(t) = s mod P: bracketed Newton, as the previous module."""
    a, b = abs(a), abs(b)
    p = perimeter(a, b)
    target = np.mod(np.asarray(s, dtype=float), p)
    t = 2 * np.pi * target / p
    lo, hi = np.zeros_like(t), np.full_like(t, 2 * np.pi)
    for _ in range(200):
        f = arc_length(t, a, b) - target
        done = np.abs(f) <= 1e-15 * p
        if done.all():
            break
        lo = np.where(f < 0, t, lo)
        hi = np.where(f > 0, t, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = t - f / np.hypot(a * np.sin(t), b * np.cos(t))
        ok = np.isfinite(newton) & (newton > lo) & (newton < hi)
        t = np.where(done, t, np.where(ok, newton, 0.5 * (lo + hi)))
    return t


def arc_targets(a: float, b: float, m: int, shift: float) -> np.ndarray:
    p = perimeter(a, b)
    start = 0.0 if (m % 2 == 1 or m == 2) else 0.5 * p / m
    return start + shift + p / m * np.arange(m)


def reference_points(a: float, b: float, m: int, shift: float = 0.0) -> np.ndarray:
    t = reference_angles(arc_targets(a, b, m, shift), a, b)
    return np.column_stack((a * np.cos(t), b * np.sin(t)))


def spacing_error(points: np.ndarray, a: float, b: float) -> float:
    """Worst deviation of the exact arcs between consecutive points (the last back to the
    first) from P/m, over P."""
    t = np.arctan2(points[:, 1] / b, points[:, 0] / a)
    s = arc_length(np.mod(t, 2 * np.pi), a, b)
    p = perimeter(a, b)
    d = np.diff(np.append(s, s[0])) - p / len(points)
    return float(np.max(np.abs((d + p / 2) % p - p / 2)) / p)


SHAPES = [
    (2.0, 2.0),  # circle: no integral at all
    (2.0, 1.0),
    (2.0, 2 / 3),
    (2.0, 0.4),
    (2.0, 0.2),  # a/b = 10, the benchmark's flattest
    (2.0, 2 / 30),  # the flattest with one ellipeinc call
    (0.2, 2.0),  # a < b
    (1.0, 3.0),
    (-2.0, 1.0),  # negative semi-axes mirror the points, as before
    (2.0, -0.5),
]
FLAT = [(2.0, 2e-2), (2.0, 2e-4), (2.0, 2e-6), (2e-6, 2.0), (2.0, 2e-9), (2.0, 0.0), (0.0, 2.0)]
SIZES = [1, 2, 3, 4, 5, 6, 7, 8, 10, 13, 20, 50]
SHIFTS = [0.0, 0.37, -5.3, 1e-12]


@pytest.mark.parametrize("shift", SHIFTS)
@pytest.mark.parametrize("m", SIZES)
@pytest.mark.parametrize("a,b", SHAPES)
def test_points_equal_arc_and_match_reference(a, b, m, shift):
    pts = ellipse_points_uncached(a, b, m, shift)
    assert pts.shape == (m, 2)
    np.testing.assert_allclose(pts, reference_points(a, b, m, shift), rtol=0, atol=1e-12)
    p = perimeter(a, b)
    assert spacing_error(pts, a, b) <= 1e-9
    first = np.mod(arc_length(np.arctan2(pts[0, 1] / b, pts[0, 0] / a) % (2 * np.pi), a, b), p)
    d = (first - arc_targets(a, b, m, shift)[0] + p / 2) % p - p / 2
    assert abs(d) <= 1e-9 * p  # the start rule and the shift: not only equal spacing


@pytest.mark.parametrize("shift", [0.0, 0.37])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5, 8, 13, 50])
@pytest.mark.parametrize("a,b", FLAT)
def test_flat_ellipses_match_reference(a, b, m, shift):
    pts = ellipse_points_uncached(a, b, m, shift)
    np.testing.assert_allclose(pts, reference_points(a, b, m, shift), rtol=0, atol=1e-12)
    if a != 0.0 and b != 0.0:
        assert spacing_error(pts, a, b) <= 1e-9


@pytest.mark.parametrize("m", [3, 4, 5, 6, 7, 10, 13, 50])
@pytest.mark.parametrize("a,b", [(2.0, 0.4), (0.4, 2.0), (2.0, 2e-6)])
def test_shift_zero_points_are_exact_mirror_images(a, b, m):
    """The targets reduce in integers, so s and P − s share one solve: y -> −y exactly."""
    pts = ellipse_points_uncached(a, b, m)
    mirror = (-np.arange(m)) % m if m % 2 == 1 else m - 1 - np.arange(m)
    np.testing.assert_array_equal(pts[mirror], pts * [1.0, -1.0])
    if m % 2 == 0:  # and t + π: both axes flip
        np.testing.assert_array_equal(np.roll(pts, m // 2, axis=0), -pts)


@pytest.mark.parametrize("shift", [0.37, -5.3])
@pytest.mark.parametrize("m", [2, 4, 6, 10, 50])
def test_even_m_with_shift_solves_half_and_negates(m, shift):
    pts = ellipse_points_uncached(2.0, 0.4, m, shift)
    np.testing.assert_array_equal(pts[m // 2 :], -pts[: m // 2])


def test_one_and_two_points_sit_on_the_x_axis_exactly():
    """m = 1 and m = 2 start at 0°, so without a shift they need no solve and are exact: for
    a >= b the ends of the major axis (single file); for a < b the rule gives the ends of the
    minor axis, as before."""
    np.testing.assert_array_equal(ellipse_points_uncached(2.0, 0.4, 1), [[2.0, 0.0]])
    np.testing.assert_array_equal(ellipse_points_uncached(2.0, 0.4, 2), [[2.0, 0.0], [-2.0, 0.0]])
    np.testing.assert_array_equal(ellipse_points_uncached(0.4, 2.0, 2), [[0.4, 0.0], [-0.4, 0.0]])
    np.testing.assert_array_equal(ellipse_points_uncached(0.4, 2.0, 1), [[0.4, 0.0]])


def test_degenerate_sizes():
    assert ellipse_points_uncached(2.0, 1.0, 0).shape == (0, 2)
    np.testing.assert_array_equal(ellipse_points_uncached(0.0, 0.0, 3, 0.5), np.zeros((3, 2)))
    # a segment: E(φ | 1) = sin φ, the points go along the x axis there and back
    seg = ellipse_points_uncached(2.0, 0.0, 4)
    np.testing.assert_allclose(np.sort(seg[:, 0]), [-1.0, -1.0, 1.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("ratio", [1.0001, 1.5, 2, 3, 5, 10, 20, 30])
def test_one_ellipeinc_call_for_aspect_ratios_up_to_30(monkeypatch, uncompiled_quarter, ratio):
    """The a-priori bound accepts every target after its first evaluation (b/a >= 1/30):
    as many `ellipeinc` calls as targets that go to the solver."""
    calls, targets = [], []
    solve = uncompiled_quarter._solve

    def counting(phi, m):
        calls.append(phi)
        return ellipeinc(phi, m)

    def recording(quarter, e, *args):
        targets.append(e)
        return solve(quarter, e, *args)

    monkeypatch.setattr(uncompiled_quarter, "_ellipeinc", counting)
    monkeypatch.setattr(uncompiled_quarter, "_solve", recording)
    for m in range(1, 51):
        for a, b in ((2.0, 2.0 / ratio), (2.0 / ratio, 2.0)):
            for shift in (0.0, 0.37):
                calls.clear()
                targets.clear()
                ellipse_points_uncached(a, b, m, shift)
                assert len(calls) == len(targets), (a, b, m, shift, calls)


def test_circle_needs_no_integral(monkeypatch, uncompiled_quarter):
    monkeypatch.setattr(uncompiled_quarter, "_ellipeinc", None)  # would raise if called
    pts = ellipse_points_uncached(1.5, 1.5, 7, 0.2)
    np.testing.assert_allclose(np.hypot(*pts.T), 1.5, rtol=1e-15)


def ellipeinc_median(phi: float, m: float) -> float:
    """E(φ | m) as the median over φ and its two neighbouring floats (each moved back by
    Δ times the gap): scipy's ellipeinc is wrong, by up to 0.5, at single floats next to some
    Jacobi points (scipy gh-19498), so one of the three at most."""
    ys = (np.nextafter(phi, 0.0), phi, np.nextafter(phi, 4.0))
    delta = np.sqrt(1.0 - m * np.sin(phi) ** 2)
    return float(np.median([float(ellipeinc(y, m)) + delta * (phi - y) for y in ys]))


def nodes_for(ratio: float):
    q = ellipse_quarter.Quarter(1.0, ratio)
    return q.m, q.jacobi_nodes()


@pytest.mark.parametrize("ratio", [1.0, 0.9, 0.5, 0.2, 0.1, 1 / 30, 1e-3, 1e-4])
def test_jacobi_nodes_match_scipy(ratio):
    """sn, cn, dn, E at F = jK/8 in closed form (scipy's ellipj approximates for
    1 - m < 1e-9, hence b/a >= 1e-4 here; at 1e-4 it is the less accurate, 4e-15 against
    mpmath where the nodes are within 2e-16)."""
    m, (es, scd) = nodes_for(ratio)
    for j in range(9):
        sn, cn, dn, _ = ellipj(j * ellipk(m) / 8, m)
        np.testing.assert_allclose(
            scd[j], (sn, cn, dn), rtol=0, atol=5e-15 if ratio < 1e-3 else 1e-15
        )
        phi = math.atan2(scd[j][0], scd[j][1])
        assert es[j] == pytest.approx(ellipeinc_median(phi, m), rel=0, abs=1e-15)


@pytest.mark.parametrize("ratio", [1e-6, 1e-8])
def test_jacobi_nodes_stay_consistent_when_flat(ratio):
    m, (es, scd) = nodes_for(ratio)
    assert list(es) == sorted(es)
    for j, (sn, cn, dn) in enumerate(scd):
        assert sn * sn + cn * cn == pytest.approx(1.0, abs=1e-15)
        assert dn * dn == pytest.approx(1.0 - m * sn * sn, abs=1e-15)
        assert es[j] == pytest.approx(ellipeinc_median(math.atan2(sn, cn), m), rel=0, abs=1e-15)


RATIOS = np.logspace(-8, 0, 97)[:-1]


def test_wrong_ellipeinc_values_at_jacobi_points_do_no_harm(monkeypatch, uncompiled_quarter):
    """Every node's E as a target (the near-circle layouts hit them exactly) and targets one
    float beside it, with an ellipeinc that is 0.25 off at every node: still exact."""
    node_phis: set[float] = set()
    cases = []
    for ratio in RATIOS:
        m, (es, scd) = nodes_for(ratio)
        q = uncompiled_quarter.Quarter(1.0, ratio)
        for j in range(1, 8):
            node_phis.add(float(math.atan2(scd[j][0], scd[j][1])))
            for e in (es[j], np.nextafter(es[j], 0.0), np.nextafter(es[j], 2.0)):
                cases.append((q, e / q.eq))

    def wrong_at_nodes(phi, m):
        return float(ellipeinc(phi, m)) + (0.25 if phi in node_phis else 0.0)

    monkeypatch.setattr(uncompiled_quarter, "_ellipeinc", wrong_at_nodes)
    for q, z in cases:
        (phi,) = q.angles([z])
        assert ellipeinc_median(phi, q.m) == pytest.approx(z * q.eq, rel=0, abs=1e-14)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_wrong_value_at_the_start_is_detected_and_stepped_around(
    monkeypatch, uncompiled_quarter, sign
):
    """If ellipeinc is wrong exactly at a start (as scipy's is at single floats), the value
    falls outside the bracket's known E values: the solver moves one float and goes on."""
    rng = np.random.default_rng(4)
    cases = []
    for ratio in (0.9, 0.5, 0.2, 0.05, 1e-3):
        q = uncompiled_quarter.Quarter(1.0, ratio)
        cases += [(q, z, q.start(z * q.eq)) for z in rng.random(20)]
    starts = {start for *_, start in cases}

    def wrong_at_starts(phi, m):
        return float(ellipeinc(phi, m)) + (sign * 0.25 if phi in starts else 0.0)

    monkeypatch.setattr(uncompiled_quarter, "_ellipeinc", wrong_at_starts)
    for q, z, _ in cases:
        (phi,) = q.angles([z])
        assert ellipeinc_median(phi, q.m) == pytest.approx(z * q.eq, rel=0, abs=1e-14)


@pytest.mark.parametrize("a,b", [(2.0, 1.0), (1.0, 3.0), (2.0, 0.0), (2.0, 2e-6), (1.0, 1.0)])
def test_angle_at_arc_matches_reference_any_s_and_shape(a, b):
    s = np.linspace(-20.0, 35.0, 36).reshape(3, 4, 3)
    t = angle_at_arc(s, a, b)
    assert t.shape == s.shape and np.all((t >= 0) & (t < 2 * np.pi))
    ref = reference_angles(s, a, b)
    # compare the points, not t: at a pointed vertex of a segment t is ill-defined
    np.testing.assert_allclose(a * np.cos(t), a * np.cos(ref), atol=1e-12)
    np.testing.assert_allclose(b * np.sin(t), b * np.sin(ref), atol=1e-12)
    assert np.ndim(angle_at_arc(0.3, a, b)) == 0


@settings(max_examples=150, deadline=None)
@given(
    a=st.floats(0.05, 10.0),
    ratio=st.one_of(st.floats(0.0, 1.0), st.floats(0.0, 1e-5)),
    swap=st.booleans(),
    m=st.integers(1, 50),
    shift=st.one_of(st.just(0.0), st.floats(-30.0, 30.0)),
)
def test_property_matches_reference(a, ratio, swap, m, shift):
    b = a * ratio
    if swap:
        a, b = b, a
    pts = ellipse_points_uncached(a, b, m, shift)
    np.testing.assert_allclose(pts, reference_points(a, b, m, shift), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ellipse_points(a, b, m, shift), pts)


def test_non_finite_inputs_give_nan_not_an_error():
    for args in (
        (2.0, 1.0, 5, np.nan),
        (np.nan, 1.0, 5, 0.0),
        (2.0, np.inf, 3, 0.0),
        (2.0, 1.0, 4, np.inf),
    ):
        pts = ellipse_points_uncached(*args)
        assert pts.shape == (args[2], 2) and np.isnan(pts).all()
    t = angle_at_arc(np.array([1.0, np.nan, np.inf]), 2.0, 1.0)
    assert np.isfinite(t[0]) and np.isnan(t[1:]).all()
    assert np.isnan(angle_at_arc(1.0, np.nan, 1.0))


@pytest.mark.parametrize("a,b", [(2.0, 1.0), (1.0, 2.0), (2.0, 0.0), (1.0, 1.0)])
def test_angle_at_arc_stays_below_two_pi(a, b):
    p = perimeter(a, b)
    s = np.array([p, p * (1 - 1e-17), -1e-300, np.nextafter(p, 0.0), -1e-17])
    t = angle_at_arc(s, a, b)
    assert np.all((t >= 0) & (t < 2 * np.pi))
    np.testing.assert_allclose(np.cos(t), 1.0, atol=1e-7)


@pytest.mark.parametrize("a,b", [(2.0, 0.4), (0.4, 2.0), (2.0, 0.0)])
@pytest.mark.parametrize("poe,n", [(8, 3), (12, 5), (50, 4), (5, 5)])
def test_poe_larger_than_team_matches_reference(a, b, poe, n):
    np.testing.assert_allclose(
        ellipse_slots(a, b, poe, n, 0.25), reference_points(a, b, min(poe, n), 0.25), atol=1e-12
    )
