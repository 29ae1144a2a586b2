"""Free flight: ticks where nothing can touch are summed in closed form, not stepped in pymunk.

They must move the robots exactly as pymunk would (to rounding), leave every contact to
pymunk, and keep the shapes where the sonar looks for them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.amigobot import AMIGO_SH
from sim.world import World, WorldConfig


def _fleet(free: bool, config: WorldConfig, poses) -> World:
    w = World(config)
    for pose in poses:
        w.add_robot(pose)
    w.free_flight = free
    return w


def _drive(w: World, ticks: int, seed: int = 1) -> np.ndarray:
    """Random (v, ω) setpoints held 2 s each, including reversals; the state after each tick."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        if k % 20 == 0:
            v, om = rng.uniform(-0.6, 0.6, w.n), rng.uniform(-1.2, 1.2, w.n)
        w.command_all(v, om)
        w.step(0.1)
        out.append(np.hstack([w.true_poses(), w.odometry(), w.velocities(), w.drive()]))
    return np.array(out)


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_free_flight_moves_robots_as_pymunk_does(noise):
    cfg = WorldConfig(arena=None, odometry_noise=noise, seed=4)
    poses = [(30 * math.cos(a), 30 * math.sin(a), a) for a in np.arange(4) * math.pi / 2]
    fast, slow = _fleet(True, cfg, poses), _fleet(False, cfg, poses)
    a, b = _drive(fast, 600), _drive(slow, 600)
    assert fast.free_ticks == 600 and slow.free_ticks == 0
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert fast.time == pytest.approx(slow.time)


def test_contacts_are_left_to_pymunk():
    """Two robots driven head-on: free flight while apart, pymunk once they can touch; they
    stop touching without overlapping, as with pymunk alone."""
    cfg = WorldConfig(arena=(6.0, 3.0))
    poses = [(-1.5, 0.0, 0.0), (1.5, 0.0, math.pi)]
    ends = []
    for free in (True, False):
        w = _fleet(free, cfg, poses)
        w.command_all(np.array([0.5, 0.5]), np.zeros(2))
        gaps = []
        for _ in range(100):
            w.step(0.1)
            p = w.true_poses()
            gaps.append(p[1, 0] - p[0, 0])
        ends.append((min(gaps), gaps[-1], w.free_ticks, w.stalled().all()))
    (fast_min, fast_end, fast_free, fast_stall), (slow_min, slow_end, _, slow_stall) = ends
    assert 10 < fast_free < 100  # the approach flew free, the contact did not
    touching = 2 * AMIGO_SH.front
    assert fast_min >= touching - 0.001 and fast_stall and slow_stall
    assert fast_end == pytest.approx(slow_end, abs=1e-6)
    assert fast_min == pytest.approx(slow_min, abs=1e-6)


def test_walls_and_obstacles_end_free_flight():
    cfg = WorldConfig(arena=(4.0, 4.0), obstacles=((0.5, 1.0, 0.8, 1.3),))
    w = _fleet(True, cfg, [(0.0, 0.0, 0.0)])
    w.command(0, 0.4, 0.0)
    for _ in range(100):
        w.step(0.1)
    front = w.true_poses()[0, 0] + AMIGO_SH.front
    assert 2.0 - 0.011 <= front <= 2.0  # stopped at the wall, as the pymunk path does
    assert 0 < w.free_ticks < 100
    w2 = _fleet(True, cfg, [(0.65, 0.0, math.pi / 2)])  # drive north into the box
    w2.command(0, 0.3, 0.0)
    for _ in range(60):
        w2.step(0.1)
    assert w2.true_poses()[0, 1] + AMIGO_SH.front <= 1.0 + 0.001


def test_sonar_finds_a_robot_moved_by_free_flight():
    w = _fleet(True, WorldConfig(arena=None), [(0.0, 0.0, 0.0), (0.0, 3.0, -math.pi / 2)])
    w.command(1, 0.5, 0.0)  # robot 2 drives south until it is 1 m left of robot 1
    for _ in range(40):
        w.step(0.1)
    assert w.free_ticks == 40
    y = w.true_poses()[1, 1]
    r = w.sonar(0)[0]  # the left sonar (0.070, 0.100, 90°)
    expected = y - AMIGO_SH.front - 0.100
    assert r == pytest.approx(expected, abs=0.015)


def _pymunk_poses(w: World) -> np.ndarray:
    """True poses read from the pymunk bodies one by one (no cache involved)."""
    return np.array([(b.position.x, b.position.y, b.angle) for b in w.space.bodies])


def _pymunk_velocities(w: World) -> np.ndarray:
    return np.array([(*b.velocity, b.angular_velocity) for b in w.space.bodies])


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_state_after_free_flight_is_what_pymunk_returns(noise):
    """The state a free-flight tick wrote is kept as the cache: every query afterwards
    must equal a fresh pymunk read bit for bit (a robot resting at -0.0 included)."""
    cfg = WorldConfig(arena=None, odometry_noise=noise, seed=2)
    w = _fleet(True, cfg, [(-0.0, -0.0, -0.0), (3.0, 0.0, 2.5), (0.0, 3.0, -2.0)])
    rng = np.random.default_rng(3)
    for _ in range(60):
        v, om = rng.uniform(-0.5, 0.5, 3), rng.uniform(-1.0, 1.0, 3)
        v[0] = om[0] = 0.0  # robot 1 stays at rest where it was placed
        w.command_all(v, om)
        w.step(0.1)
        odo, vel, true = w.observe()
        fresh = _pymunk_poses(w)
        assert true.tobytes() == fresh.tobytes() == w.true_poses().tobytes()
        assert odo.tobytes() == w.odometry().tobytes()
        assert vel.tobytes() == w.velocities().tobytes()
        assert w._state()[:3, 3:6].tobytes() == _pymunk_velocities(w).tobytes()
    assert w.free_ticks == 60


def test_touching_the_bodies_refreshes_the_cache():
    w = _fleet(True, WorldConfig(arena=None), [(0.0, 0.0, 0.0), (3.0, 0.0, 0.0)])
    w.command_all(np.array([0.4, 0.4]), np.zeros(2))
    for _ in range(10):
        w.step(0.1)
    assert w.free_ticks == 10
    w.set_pose(1, (2.0, 1.0, 0.5))
    assert tuple(w.true_poses()[1]) == (2.0, 1.0, 0.5)
    w.stop(0, emergency=True)
    w.step(0.1)
    assert w.free_ticks == 11
    assert w.true_poses().tobytes() == _pymunk_poses(w).tobytes()
    assert w.velocities()[0].tolist() == [0.0, 0.0]


def test_observe_returns_separate_arrays():
    w = _fleet(True, WorldConfig(arena=None), [(0.0, 0.0, 0.0)])
    w.step(0.1)
    odo, vel, true = w.observe()
    odo[:] = vel[:] = 7.0
    assert w.true_poses().tolist() == true.tolist() == [[0.0, 0.0, 0.0]]
    assert w.velocities().tolist() == [[0.0, 0.0]]
