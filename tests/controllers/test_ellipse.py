"""Equal-arc placement on the ellipse (thesis §3.3.2, control-laws §6)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from controllers.ellipse import (
    angle_at_arc,
    arc_length,
    ellipse_points,
    ellipse_slots,
    perimeter,
)


def quad_arc(t0: float, t1: float, a: float, b: float) -> float:
    return quad(lambda t: np.hypot(a * np.sin(t), b * np.cos(t)), t0, t1, limit=200, epsabs=1e-14)[
        0
    ]


def test_perimeter_and_arc_match_quadrature():
    assert perimeter(2.0, 1.0) == pytest.approx(quad_arc(0, 2 * np.pi, 2.0, 1.0), rel=1e-13)
    for a, b in ((2.0, 1.0), (1.0, 3.0), (1.0, 1.0), (5.0, 0.5)):
        for t in (0.3, 1.7, 3.5, 5.9):
            assert arc_length(t, a, b) == pytest.approx(quad_arc(0, t, a, b), rel=1e-12, abs=1e-13)


def test_reference_newton_example():
    p = perimeter(2.0, 1.0)
    t = angle_at_arc(np.arange(5) * p / 5, 2.0, 1.0)
    np.testing.assert_allclose(t, [0, 1.32678, 2.35418, 3.92900, 4.95641], atol=1e-5)


@pytest.mark.parametrize(
    "a,b,m",
    [(1, 1, 4), (1, 1, 7), (2, 1, 5), (3, 1, 4), (10, 1, 9), (1, 10, 6), (2, 1e-6, 5), (2, 0.0, 7)],
)
def test_consecutive_points_equal_arc_to_1e9(a, b, m):
    pts = ellipse_points(a, b, m, shift=0.37)
    p = perimeter(a, b)
    # Independent check: the arc between consecutive parametric angles by quadrature.
    if b > 0:
        t = np.sort(np.mod(np.arctan2(pts[:, 1] / b, pts[:, 0] / a), 2 * np.pi))
        gaps = [
            quad_arc(t[i], t[(i + 1) % m] + (2 * np.pi if i == m - 1 else 0), a, b)
            for i in range(m)
        ]
        assert np.max(np.abs(np.array(gaps) - p / m)) <= 1e-9 * p
    s = arc_length(angle_at_arc(0.37 + np.arange(m) * p / m, a, b), a, b)
    assert np.max(np.abs(np.diff(s) - p / m)) <= 1e-9 * p


@settings(max_examples=60, deadline=None)
@given(
    a=st.floats(0.05, 10.0),
    ratio=st.floats(0.0, 1.0),
    m=st.integers(1, 50),
    shift=st.floats(-20.0, 20.0),
)
def test_property_equal_arc(a, ratio, m, shift):
    b = a * ratio
    p = perimeter(a, b)
    t = angle_at_arc(shift + np.arange(m) * p / m, a, b)
    s = np.unwrap(arc_length(t, a, b) * 2 * np.pi / p) * p / (2 * np.pi)
    gaps = np.mod(np.diff(s), p)
    assert np.max(np.abs(gaps - p / m), initial=0.0) <= 1e-9 * p


def test_circle_gives_equal_angles():
    for m in (3, 5):
        pts = ellipse_points(1.0, 1.0, m)
        np.testing.assert_allclose(
            np.arctan2(pts[:, 1], pts[:, 0]) % (2 * np.pi), 2 * np.pi * np.arange(m) / m, atol=1e-12
        )
    pts = ellipse_points(1.0, 1.0, 4)  # even: half a spacing first
    np.testing.assert_allclose(
        np.arctan2(pts[:, 1], pts[:, 0]), np.pi / 4 * np.array([1, 3, -3, -1]), atol=1e-12
    )


def test_poe_rules_triangle_with_chord_square_single_file():
    tri = ellipse_slots(1.0, 1.0, 3, 4)
    np.testing.assert_allclose(tri[0], [1.0, 0.0], atol=1e-12)  # odd poe starts at 0°
    np.testing.assert_allclose(tri[3], 0.5 * (tri[0] + tri[1]), atol=1e-12)  # chord midpoint
    sq = ellipse_slots(1.0, 1.0, 4, 4)
    np.testing.assert_allclose(np.hypot(*sq.T), 1.0)
    line = ellipse_slots(3.0, 1.0, 2, 4)
    np.testing.assert_allclose(line[:, 1], 0.0, atol=1e-12)  # poe = 2: single file
    np.testing.assert_allclose(np.sort(line[:, 0]), [-3, -1, 1, 3], atol=1e-12)


def test_extra_robots_divide_chords_evenly_fig_3_3():
    for n in range(5, 10):
        slots = ellipse_slots(1.0, 1.0, 4, n)
        assert len(slots) == n and len(np.unique(slots.round(9), axis=0)) == n
    nine = ellipse_slots(1.0, 1.0, 4, 9)
    on = nine[:4]
    np.testing.assert_allclose(nine[4], on[0] + (on[1] - on[0]) / 3, atol=1e-12)  # chord 1 holds 2
    np.testing.assert_allclose(nine[6], (on[1] + on[2]) / 2, atol=1e-12)


def test_poe_larger_than_team_spreads_the_team():
    slots = ellipse_slots(2.0, 1.0, 8, 3)
    p = perimeter(2.0, 1.0)
    t = angle_at_arc(np.arange(3) * p / 3, 2.0, 1.0)
    np.testing.assert_allclose(slots, np.column_stack((2 * np.cos(t), np.sin(t))), atol=1e-12)


def test_shift_moves_along_the_arc():
    a, b = 3.0, 1.0
    base = ellipse_points(a, b, 3)
    moved = ellipse_points(a, b, 3, shift=0.5)
    t0 = np.mod(np.arctan2(base[:, 1] / b, base[:, 0] / a), 2 * np.pi)
    t1 = np.mod(np.arctan2(moved[:, 1] / b, moved[:, 0] / a), 2 * np.pi)
    ds = np.mod(arc_length(t1, a, b) - arc_length(t0, a, b), perimeter(a, b))
    np.testing.assert_allclose(ds, 0.5, atol=1e-12)


def test_degenerate_inputs():
    assert ellipse_slots(0.0, 0.0, 3, 4).shape == (4, 2)
    assert np.allclose(ellipse_slots(0.0, 0.0, 3, 4), 0.0)
    assert ellipse_slots(1.0, 1.0, 3, 0).shape == (0, 2)
    one = ellipse_slots(1.0, 1.0, 1, 3)
    np.testing.assert_allclose(one, [[1, 0], [0, 0], [-1, 0]], atol=1e-12)


def spacing_error(points: np.ndarray, a: float, b: float) -> float:
    """Worst deviation over P of the quadrature arcs between consecutive points from P/m."""
    m, p = len(points), perimeter(a, b)
    t = np.sort(np.mod(np.arctan2(points[:, 1] / b, points[:, 0] / a), 2 * np.pi))
    ends = np.append(t[1:], t[0] + 2 * np.pi)
    gaps = np.array([quad_arc(t0, t1, a, b) for t0, t1 in zip(t, ends, strict=True)])
    return float(np.max(np.abs(gaps - p / m)) / p)


@pytest.mark.parametrize("m", [3, 4, 7, 50])
@pytest.mark.parametrize("a,b", [(2.0, 0.2), (2.0, 0.02), (2.0, 2e-4), (0.02, 2.0)])
def test_flat_ellipses_keep_equal_arcs(a, b, m):
    """b/a down to 1e-4, where ds/dt nearly vanishes at the vertices."""
    pts = ellipse_points(a, b, m, shift=0.11)
    assert spacing_error(pts, a, b) <= 1e-9
    np.testing.assert_allclose((pts[:, 0] / a) ** 2 + (pts[:, 1] / b) ** 2, 1.0, atol=1e-12)


def test_a_segment_places_points_on_the_major_axis():
    pts = ellipse_points(2.0, 0.0, 4)  # perimeter 8: points at arcs 1, 3, 5, 7
    np.testing.assert_allclose(pts, [[1, 0], [-1, 0], [-1, 0], [1, 0]], atol=1e-12)


@pytest.mark.parametrize("m", [3, 4, 5, 6, 7, 10, 13, 50])
@pytest.mark.parametrize("a,b", [(2.0, 0.4), (0.4, 2.0), (2.0, 2e-6)])
def test_shift_zero_points_are_mirror_images_about_the_x_axis(a, b, m):
    pts = ellipse_points(a, b, m)
    mirrored = pts * [1.0, -1.0]
    # Each point's mirror image is a point of the formation.
    gap = np.abs(mirrored[:, None, :] - pts[None, :, :]).max(axis=2).min(axis=1)
    assert gap.max() <= 1e-12 * max(a, b)


@pytest.mark.parametrize("a,b", [(2.0, 1.0), (1.0, 2.0), (2.0, 0.0), (1.0, 1.0)])
def test_angle_at_arc_inverts_arc_length_for_any_s(a, b):
    p = perimeter(a, b)
    s = np.linspace(-2.5 * p, 2.5 * p, 101)
    t = angle_at_arc(s, a, b)
    assert ((t >= 0) & (t < 2 * np.pi)).all()
    np.testing.assert_allclose(arc_length(t, a, b), np.mod(s, p), atol=1e-12 * p)


def test_non_finite_inputs_give_nan_not_an_error():
    assert np.isnan(ellipse_points(np.nan, 1.0, 3)).all()
    assert np.isnan(ellipse_points(1.0, 1.0, 3, shift=np.inf)).all()
    assert np.isnan(angle_at_arc([np.inf, 1.0], 1.0, np.nan)).all()


def test_arc_length_avoids_the_ellipeinc_defect():
    """scipy gh-19498: `ellipeinc` is off by up to 0.5 at some single arguments; the arc
    length is continuous and increasing across a fine grid of every quarter."""
    for a, b in ((2.0, 1.0), (1.0, 3.0), (5.0, 0.5)):
        t = np.linspace(0.0, 2 * np.pi, 20001)
        s = arc_length(t, a, b)
        steps = np.diff(s)
        assert (steps > 0).all()
        assert steps.max() <= 1.01 * max(a, b) * (t[1] - t[0])
