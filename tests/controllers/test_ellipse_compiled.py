"""The compiled quarter solver is the one installed, built from the current source, and gives
the uncompiled source's values bit for bit (the tests that inject scipy's wrong values or count
integrals run on the uncompiled form: see `uncompiled_quarter`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.special import ellipe

from controllers import ellipse_quarter
from tests.controllers.conftest import load_uncompiled_quarter

SOURCE = Path(ellipse_quarter.__file__).with_name("ellipse_quarter.py")

# b/a from a circle down to below the quintic start's reach and the flat limit
RATIOS = [1.0, 1 - 1e-12, 0.9, 0.5, 1 / 3, 0.1, 1 / 12, 1 / 30, 1e-2, 1e-3, 1e-5, 1e-8, 1e-9, 0.0]


@pytest.fixture(scope="module")
def uncompiled():
    return load_uncompiled_quarter()


def test_the_installed_quarter_solver_is_compiled_from_the_current_source():
    assert ellipse_quarter.COMPILED, (
        "controllers/ellipse_quarter.py runs uncompiled: `pip install -e .` builds it "
        "(needs a C compiler); placement then costs about 3x more"
    )
    built = Path(ellipse_quarter.__file__)
    assert built.stat().st_mtime >= SOURCE.stat().st_mtime, (
        f"{built.name} is older than {SOURCE.name}: rebuild with `pip install -e .`"
    )


def quarter_args(ratio: float) -> tuple[float, float, float, float]:
    m = 1.0 - ratio**2
    kp = np.sqrt(1.0 - m)
    eq = float(ellipe(m))
    return kp, m, eq, 4e-14 * eq


@pytest.mark.parametrize("ratio", RATIOS)
def test_compiled_angles_equal_the_uncompiled_ones(uncompiled, ratio):
    rng = np.random.default_rng(int(ratio * 1e9))
    kp, m, eq, tol_e = quarter_args(ratio)
    zs = [0.0, 1.0, 0.5, float(np.nextafter(1.0, 0.0)), 5e-324, float("nan")]
    zs += rng.random(300).tolist()
    if m not in (0.0, 1.0):  # every node's E and its neighbours (scipy gh-19498 territory)
        es, _ = ellipse_quarter.jacobi_nodes(kp, m, eq)
        for e in es[1:8]:
            zs += [x / eq for x in (e, np.nextafter(e, 0.0), np.nextafter(e, 2.0))]
        assert ellipse_quarter.jacobi_nodes(kp, m, eq) == uncompiled.jacobi_nodes(kp, m, eq)
    got = ellipse_quarter.quarter_angles(zs, kp, m, eq, tol_e)
    want = uncompiled.quarter_angles(zs, kp, m, eq, tol_e)
    np.testing.assert_array_equal(got, want)


def test_compiled_reduction_and_points_equal_the_uncompiled_ones(uncompiled):
    fractions = [0.0, 0.25, 0.5, 0.75, float(np.nextafter(1.0, 0.0)), 1.0, float("nan")]
    fractions += np.random.default_rng(5).random(200).tolist()
    for a_major in (True, False):
        got = [ellipse_quarter.reduce_fraction(f, a_major) for f in fractions]
        want = [uncompiled.reduce_fraction(f, a_major) for f in fractions]
        np.testing.assert_array_equal(got, want)
    phis = [0.0, 0.3, 1.2, np.pi / 2]
    which = [0, 1, 2, 3, 1, 2, 3, 0]
    quadrants = [0, 1, 2, 3, 3, 2, 1, 0]
    for a, b in ((2.0, 0.5), (-0.5, 2.0)):
        got = ellipse_quarter.points(phis, which, quadrants, a, b, abs(a) >= abs(b))
        want = uncompiled.points(phis, which, quadrants, a, b, abs(a) >= abs(b))
        np.testing.assert_array_equal(got, want)
        assert got.shape == (8, 2)


def test_compiled_flat_ellipses_equal_the_uncompiled_ones(uncompiled):
    """Below b/a ~ 1/30 a solve takes several steps (series, Newton, bisection), each a chance
    for the compiled arithmetic to part from Python's (as `s ** 2` did: C's s * s against
    libm's pow, an ulp apart at times)."""
    rng = np.random.default_rng(11)
    for ratio in np.logspace(-9, -1.5, 400):
        kp, m, eq, tol_e = quarter_args(float(ratio))
        zs = rng.random(40).tolist()
        got = ellipse_quarter.quarter_angles(zs, kp, m, eq, tol_e)
        assert got == uncompiled.quarter_angles(zs, kp, m, eq, tol_e), ratio
