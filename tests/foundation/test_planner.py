"""The path planner: paths, the 10-s stage schedule and the rate limiter of thesis §3.3.2."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gcs.experiment.edf import example_path, read_edf
from gcs.experiment.paths import PATH_NAMES, vc_pose
from gcs.experiment.planner import Planner, PlannerConfig, RateLimiter, stage_number


@pytest.mark.parametrize("path", PATH_NAMES)
def test_paths_stay_in_the_lab_and_rates_match_the_poses(path):
    ts = np.arange(0.0, 300.0, 0.1)
    poses = np.array([vc_pose(path, t)[0] for t in ts])
    rates = np.array([vc_pose(path, t)[1] for t in ts])
    # Virtual centre within 1 m of the formation radius from the 4 m lab's walls.
    assert np.all(np.abs(poses[:, :2]) <= 1.5 + 1e-9)
    dx = np.diff(poses[:, :2], axis=0) / 0.1
    mid = (rates[1:, :2] + rates[:-1, :2]) / 2
    smooth = np.all(np.abs(rates[1:, :2] - rates[:-1, :2]) < 0.01, axis=1)  # not the line's stop
    assert smooth.sum() > len(ts) - 3
    assert np.max(np.abs(dx - mid)[smooth]) < 2e-3


def test_stage_schedule_is_ten_seconds_and_holds_the_last():
    assert [stage_number(t) for t in (0, 9.9, 10.0, 85.0, 89.9, 90.0, 500.0)] == [
        1,
        1,
        2,
        9,
        9,
        9,
        9,
    ]


def test_rate_limiter_equal_steps_rounded_up_to_whole_samples():
    lim = RateLimiter(1.0, max_rate=0.1, period=0.1)
    lim.set_target(2.05)  # 1.05 m at 0.1 m/s: 10.5 s → 105 samples
    values = [lim.step() for _ in range(110)]
    steps = np.diff([1.0, *values])
    assert values[104] == 2.05 and values[103] < 2.05
    assert np.allclose(steps[:105], 1.05 / 105) and np.all(steps[105:] == 0)
    assert np.max(steps) <= 0.1 * 0.1 + 1e-12


def test_planner_limits_the_shape_and_unwraps_the_heading():
    planner = Planner(read_edf(example_path("dynamic_formation")), PlannerConfig(path="figure8"))
    samples = [planner.sample() for _ in range(900)]
    a = np.array([s.reference.shape[0] for s in samples])
    assert a[0] == 1.0 and a[-1] == 3.0
    assert np.max(np.diff(a)) <= 0.1 * 0.1 + 1e-12  # never above the maximum rate
    theta = np.array([s.reference.vc[2] for s in samples])
    assert np.max(np.abs(np.diff(theta))) < 0.1


def test_published_shape_is_the_limiters_value_every_tick():
    """The planner reuses its shape array while no limiter moves: every tick must still
    carry the value of limiters stepped tick by tick, the arrival included, and the shared
    array must be read-only."""
    exp = read_edf(example_path("dynamic_formation"))
    planner = Planner(exp)
    limiters = [RateLimiter(v, 0.1, 0.1) for v in np.array(exp.stage(1).shape_m)[[0, 1, 3]]]
    for k in range(900):
        sample = planner.sample()
        a, b, poe, shift = sample.stage.shape_m
        for limiter, target in zip(limiters, (a, b, shift), strict=True):
            limiter.set_target(target)
        want = [limiters[0].value, limiters[1].value, poe, limiters[2].value]
        assert sample.reference.shape.tolist() == want, k
        for limiter in limiters:
            limiter.step()
    with pytest.raises(ValueError):
        sample.reference.shape[0] = 0.0


def test_oscillator_reference_is_exact_with_one_over_root_alpha():
    planner = Planner(read_edf(example_path("oscillator")))
    samples = [planner.sample() for _ in range(3600)]
    osc = np.array([s.reference.oscillator for s in samples])
    w = math.sqrt(0.0044)
    t = np.array([s.t for s in samples])
    assert np.allclose(osc[:, 0], 1.5 * np.cos(w * t))
    assert np.allclose(osc[:, 1], 0.1 / w * np.sin(w * t))
    radius = np.hypot(osc[:, 0], osc[:, 1])
    assert radius.min() > 1.499 and radius.max() < 1.508


def test_a_still_reference_oscillator_is_published_as_it_starts():
    """CO with no speed and no gain (what stages without oscillators carry): every tick
    publishes the start values, shared read-only."""
    exp = read_edf(example_path("chapter2"))
    exp.stages = [replace(s, co=(0.4, -0.2, 0.0, 0.0, 0.0, 0.0)) for s in exp.stages]
    planner = Planner(exp)
    samples = [planner.sample() for _ in range(120)]
    assert all(s.reference.oscillator.tolist() == [0.4, -0.2, 0.0, 0.0] for s in samples)
    with pytest.raises(ValueError):
        samples[-1].reference.oscillator[0] = 1.0
