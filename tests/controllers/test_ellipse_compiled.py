"""The compiled quarter solver is the one installed, built from the current source, and gives
the uncompiled source's values bit for bit (the tests that inject scipy's wrong values or count
integrals run on the uncompiled form: see `uncompiled_quarter`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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
        "(needs a C compiler); placement then costs 6-10x more"
    )
    built = Path(ellipse_quarter.__file__)
    assert built.stat().st_mtime >= SOURCE.stat().st_mtime, (
        f"{built.name} is older than {SOURCE.name}: rebuild with `pip install -e .`"
    )


@pytest.mark.parametrize("ratio", RATIOS)
def test_compiled_angles_equal_the_uncompiled_ones(uncompiled, ratio):
    rng = np.random.default_rng(int(ratio * 1e9))
    compiled, source = ellipse_quarter.Quarter(1.0, ratio), uncompiled.Quarter(1.0, ratio)
    assert (compiled.m, compiled.kp, compiled.eq) == (source.m, source.kp, source.eq)
    zs = [0.0, 1.0, 0.5, float(np.nextafter(1.0, 0.0)), 5e-324, float("nan")]
    zs += rng.random(300).tolist()
    if compiled.m not in (0.0, 1.0):  # every node's E and its neighbours (scipy gh-19498)
        nodes = compiled.jacobi_nodes()
        assert nodes == source.jacobi_nodes()
        es = nodes[0]
        for e in es[1:8]:
            zs += [x / compiled.eq for x in (e, np.nextafter(e, 0.0), np.nextafter(e, 2.0))]
    np.testing.assert_array_equal(compiled.angles(zs), source.angles(zs))


def test_compiled_reduction_layout_and_points_equal_the_uncompiled_ones(uncompiled):
    fractions = [0.0, 0.25, 0.5, 0.75, float(np.nextafter(1.0, 0.0)), 1.0, float("nan")]
    fractions += np.random.default_rng(5).random(200).tolist()
    zs = [0.0, 0.3, 0.7, 1.0]
    which = [0, 1, 2, 3, 1, 2, 3, 0]
    quadrants = [0, 1, 2, 3, 3, 2, 1, 0]
    for a, b in ((2.0, 0.5), (-0.5, 2.0)):
        compiled = ellipse_quarter.Quarter(abs(a), abs(b))
        source = uncompiled.Quarter(abs(a), abs(b))
        got = [compiled.reduce(f) for f in fractions]
        np.testing.assert_array_equal(got, [source.reduce(f) for f in fractions])
        got = compiled.points(zs, which, quadrants, a, b)
        assert got.shape == (8, 2)
        np.testing.assert_array_equal(got, source.points(zs, which, quadrants, a, b))
        for count in (1, 2, 5, 6, 13):
            got = compiled.shifted_points(a, b, count, 0.37)
            np.testing.assert_array_equal(got, source.shifted_points(a, b, count, 0.37))
    for count in range(1, 51):
        for a_major in (True, False):
            got = ellipse_quarter.symmetric_layout(count, a_major)
            assert got == uncompiled.symmetric_layout(count, a_major)


def test_compiled_flat_ellipses_equal_the_uncompiled_ones(uncompiled):
    """Below b/a ~ 1/30 a solve takes several steps (series, Newton, bisection), each a chance
    for the compiled arithmetic to part from Python's (as `s ** 2` did: C's s * s against
    libm's pow, an ulp apart at times)."""
    rng = np.random.default_rng(11)
    for ratio in np.logspace(-9, -1.5, 400):
        zs = rng.random(40).tolist()
        got = ellipse_quarter.Quarter(1.0, ratio).angles(zs)
        assert got == uncompiled.Quarter(1.0, ratio).angles(zs), ratio
