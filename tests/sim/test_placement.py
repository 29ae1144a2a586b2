"""Thesis algorithm 2.4 (circle placement via SIM_SET_POSE)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.placement import circle_placement


def _algorithm_2_4(n: int, radius: float) -> list[tuple[float, float, float]]:
    out = []
    for i in range(n):
        ang = (0 if n % 2 == 1 else math.pi / n) - (2 * math.pi * i / n)
        out.append((math.cos(ang) * radius, math.sin(ang) * radius, 0.0))
    return out


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 9])
def test_matches_algorithm(n):
    np.testing.assert_allclose(circle_placement(n, 1.5), _algorithm_2_4(n, 1.5), atol=1e-15)


def test_four_robots():
    h = math.sqrt(0.5)
    expected = [(h, h, 0), (h, -h, 0), (-h, -h, 0), (-h, h, 0)]
    np.testing.assert_allclose(circle_placement(4), expected, atol=1e-12)


def test_five_robots():
    p = circle_placement(5, 2.0)
    assert p.shape == (5, 3)
    np.testing.assert_allclose(p[0], (2.0, 0.0, 0.0), atol=1e-12)  # odd n starts on +x
    ang = np.arctan2(p[:, 1], p[:, 0])
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 2.0)
    # clockwise steps of 72°
    np.testing.assert_allclose(np.diff(np.unwrap(ang)), -2 * math.pi / 5, atol=1e-12)
    np.testing.assert_array_equal(p[:, 2], 0.0)


def test_empty_and_invalid():
    assert circle_placement(0).shape == (0, 3)
    with pytest.raises(ValueError):
        circle_placement(-1)


def _no_overlap(poses: np.ndarray) -> None:
    """No robot body of the world at these poses touches another (pymunk's own query)."""
    from sim.world import World, WorldConfig

    world = World(WorldConfig(arena=None))
    for pose in poses:
        world.add_robot(pose)
    for shape in world.space.shapes:
        assert not [hit for hit in world.space.shape_query(shape) if hit.shape is not shape]


@pytest.mark.parametrize("n", [4, 20, 24, 100, 1000])
def test_team_placement_never_overlaps_bodies(n):
    from sim.placement import ROBOT_SPACING, team_placement

    poses = team_placement(n)
    gaps = np.hypot(*(poses[:, :2] - np.roll(poses[:, :2], 1, axis=0)).T)
    assert gaps.min() >= ROBOT_SPACING - 1e-9
    if n <= 100:
        _no_overlap(poses)
    if n == 4:  # the thesis's circle where it fits
        np.testing.assert_array_equal(poses, circle_placement(4))


def test_a_run_of_24_robots_starts_with_no_bodies_overlapping(tmp_path):
    from gcs.experiment.edf import parse_edf
    from gcs.experiment.topology import sparse_text
    from gcs.logbook import read_log
    from gcs.runner import RunConfig, run_experiment

    exp = parse_edf(sparse_text(24, "ring"), "ring24.edf")
    result = run_experiment(RunConfig(exp, duration=0.1, logs_dir=tmp_path, log_format="text"))
    logs = [read_log(result.run_dir / f"robot{i}.txt") for i in range(1, 25)]
    _no_overlap(np.array([[log[c][0] for c in ("true_x", "true_y", "true_theta")] for log in logs]))
