"""Codes 1-3 and the team's contract, held to the laws written out robot by robot.

The consensus update and the slot tracking against docs/controllers.md one robot at a time,
on random graphs with robots that have published nothing yet; what the team publishes.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from controllers.angles import wrap_angle
from controllers.base import COMMON_FIELDS, Gains, Messages, TickInput, TickOutput
from controllers.consensus import ConsensusFamily, consensus_update, track_slots
from controllers.formation import circle_offsets
from controllers.handpoint import hand_point
from controllers.registry import build_families, message_fields
from gcs.runner.team import Team
from tests.controllers.conftest import make_reference


def random_graph(rng, n: int, p: float) -> np.ndarray:
    a = (rng.random((n, n)) < p).astype(float)
    np.fill_diagonal(a, 0.0)
    return a


def tick_input(rng, n: int, matrix: np.ndarray, codes=None, missing: float = 0.2) -> TickInput:
    """A tick with random estimates; a fraction `missing` of the robots has none yet."""
    prev = Messages.allocate(n, dict(COMMON_FIELDS))
    vc = np.column_stack((rng.normal(size=(n, 2)), rng.uniform(-4, 4, n)))
    vc_prev = vc + rng.normal(scale=0.05, size=(n, 3))
    vc[rng.random(n) < missing] = np.nan
    prev["vc"], prev["vc_prev"] = vc, vc_prev
    pose = np.column_stack((rng.normal(size=(n, 2)), rng.uniform(-np.pi, np.pi, n)))
    codes = np.ones(n, dtype=int) if codes is None else np.asarray(codes)
    return TickInput(0, 0.0, matrix, codes, pose, np.zeros((n, 2)), prev, Gains(), make_reference())


def consensus_by_robot(inp: TickInput, rows, beta) -> np.ndarray:
    """The P-like / PD-like law of docs/controllers.md, one robot at a time."""
    a = inp.A.toarray()
    vc, vc_prev = inp.prev["vc"], inp.prev["vc_prev"]
    g = inp.gains
    out = []
    for i in rows:
        own = vc[i]
        heard = [j for j in np.flatnonzero(a[i]) if np.isfinite(vc[j]).all()]
        if not heard:
            out.append(own.copy())
            continue
        if not np.isfinite(own).all():  # a first estimate: the informed neighbours' mean
            out.append(np.mean([vc[j] for j in heard], axis=0))
            continue
        step = np.zeros(3)
        for j in heard:
            d = vc[j] - own
            d[2] = wrap_angle(d[2])
            step += g.T * g.gamma * d
            if beta is not None:
                change = np.nan_to_num(vc[j] - vc_prev[j])
                change[2] = wrap_angle(change[2])
                step += beta * change
        out.append(own + step / len(heard))
    return np.array(out).reshape(-1, 3)


def test_published_messages_are_read_only_and_next_tick_starts_from_them():
    m = Messages.allocate(3, {"a": COMMON_FIELDS["vc"], "b": COMMON_FIELDS["team"]})
    m["a"] = np.ones((3, 3))
    nxt = m.copy()  # publishes m
    with pytest.raises(ValueError):
        m["a"][0, 0] = 5.0
    nxt.write("a", [1], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(m["a"], np.ones((3, 3)))  # what was sent stays sent
    np.testing.assert_array_equal(nxt["a"][[0, 2]], np.ones((2, 3)))
    np.testing.assert_array_equal(nxt["a"][1], [2.0, 2.0, 2.0])
    assert np.isnan(nxt["b"]).all()  # never written: the initial value


def test_team_publishes_its_messages_and_keeps_the_unwritten_fields():
    n = 4
    team = Team(n, Gains())
    ring = np.roll(np.eye(n), 1, axis=1) + np.roll(np.eye(n), -1, axis=1)
    codes = np.array([3, 1, 1, 2])
    pose = np.column_stack((np.cos(np.arange(n)), np.sin(np.arange(n)), np.arange(n) * 0.3))
    sent = []
    for k in range(5):
        out = team.tick(k * 0.1, ring, codes, pose, np.zeros((n, 2)), make_reference(), k == 0)
        for name in message_fields(team.families):
            assert not out.next[name].flags.writeable, name
        np.testing.assert_array_equal(out.next["hand"], hand_point(pose, 0.15))
        sent.append((out.next, out.next["vc"].copy()))
    # Consensus robots never write the existence arrays: still no values, no memory.
    assert np.isnan(out.next["conf"]).all() and out.next["conf"].strides == (0, 0)
    assert np.isfinite(out.next["vc"]).all()
    # What each tick sent is unchanged by the ticks after it.
    for messages, vc in sent:
        np.testing.assert_array_equal(messages["vc"], vc)
    assert not np.array_equal(sent[0][1], sent[-1][1], equal_nan=True)


@pytest.mark.parametrize("n, p", [(5, 0.5), (40, 0.2), (200, 0.03)])
def test_neighbour_angle_sum_is_the_sum_over_heard_robots(n, p):
    rng = np.random.default_rng(n)
    inp = tick_input(rng, n, random_graph(rng, n, p))
    theta = rng.uniform(-10, 10, n)
    theta[rng.random(n) < 0.2] = np.nan
    own = rng.uniform(-10, 10, n)
    a = inp.A.toarray()
    heard = [[j for j in np.flatnonzero(a[i]) if np.isfinite(theta[j])] for i in range(n)]
    expected = np.array(
        [sum(wrap_angle(theta[j] - own[i]) for j in js) for i, js in enumerate(heard)]
    )
    np.testing.assert_allclose(inp.topology.angle_sum(theta, own), expected, atol=1e-12)


@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("beta", [None, 1.0])
@pytest.mark.parametrize("n, p", [(6, 0.5), (60, 0.1), (150, 0.03)])
def test_consensus_update_is_the_law_robot_by_robot(n, p, beta, missing):
    rng = np.random.default_rng(n + int(10 * missing))
    inp = tick_input(rng, n, random_graph(rng, n, p), missing=missing)
    expected = consensus_by_robot(inp, range(n), beta)
    np.testing.assert_allclose(consensus_update(inp, np.arange(n), beta), expected, atol=1e-12)
    rows = np.flatnonzero(rng.random(n) < 0.6)
    np.testing.assert_allclose(consensus_update(inp, rows, beta), expected[rows], atol=1e-12)
    sparse = TickInput(
        0, 0.0, sp.csr_array(inp.A), inp.codes, inp.pose, inp.velocity, inp.prev, inp.gains,
        inp._reference,
    )  # fmt: skip
    np.testing.assert_array_equal(
        consensus_update(sparse, rows, beta), consensus_update(inp, rows, beta)
    )


def slot_command_by_robot(inp: TickInput, i: int, vc_new: np.ndarray, delta: np.ndarray):
    """(v, ω, target) of robot i tracking slot δ about its new estimate (§2.1.5)."""
    g = inp.gains
    x, y, th = vc_new
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    target = np.array([x, y]) + rot @ delta
    rate = np.zeros(3)
    if np.isfinite(inp.prev["vc"][i]).all():
        rate = (vc_new - inp.prev["vc"][i]) / g.T
        rate[2] = wrap_angle(vc_new[2] - inp.prev["vc"][i][2]) / g.T
    ff = rate[:2] + rate[2] * np.array([[0.0, -1.0], [1.0, 0.0]]) @ rot @ delta
    hand = hand_point(inp.pose[i : i + 1], g.hand_distance)[0]
    u = ff - g.k_track * (hand - target)
    c, s = np.cos(inp.pose[i, 2]), np.sin(inp.pose[i, 2])
    v, w = c * u[0] + s * u[1], (c * u[1] - s * u[0]) / g.hand_distance
    scale = 1.0 / max(abs(v) / g.max_speed, abs(w) / g.max_rot_speed, 1.0)
    return v * scale, w * scale, target


def test_track_slots_is_the_law_robot_by_robot_and_idle_without_estimate_or_slot():
    rng = np.random.default_rng(3)
    n = 6
    inp = tick_input(rng, n, random_graph(rng, n, 0.5), missing=0.3)
    delta = circle_offsets(np.ones(n, bool), 1.0)
    delta[4] = np.nan  # no slot
    vc_new = np.nan_to_num(inp.prev["vc"]) + rng.normal(scale=0.01, size=(n, 3))
    vc_new[1] = np.nan  # no estimate
    out = TickOutput.idle(n, inp.prev)
    track_slots(inp, out, np.arange(n), vc_new, delta)
    for i in range(n):
        if i in (1, 4):
            assert out.v[i] == 0.0 and out.omega[i] == 0.0 and np.isnan(out.target[i]).all()
            continue
        v, w, target = slot_command_by_robot(inp, i, vc_new[i], delta[i])
        np.testing.assert_allclose([out.v[i], out.omega[i]], [v, w], atol=1e-12)
        np.testing.assert_allclose(out.target[i], target, atol=1e-12)


def test_consensus_family_same_with_a_disconnected_robot_between():
    """Rows 0-3 as a slice, or rows 0, 1, 3, 4 around a code-0 robot: the same commands."""
    rng = np.random.default_rng(7)
    n = 4
    a = random_graph(rng, n, 0.7)
    inp = tick_input(rng, n, a, codes=[3, 1, 2, 1], missing=0.25)
    gap = np.insert(np.insert(a, 2, 0.0, axis=0), 2, 0.0, axis=1)
    prev = Messages.allocate(n + 1, dict(COMMON_FIELDS))
    for name in ("vc", "vc_prev"):
        prev[name] = np.insert(inp.prev[name], 2, np.nan, axis=0)
    pose = np.insert(inp.pose, 2, 0.0, axis=0)
    codes = np.array([3, 1, 0, 2, 1])
    inp5 = TickInput(0, 0.0, gap, codes, pose, np.zeros((5, 2)), prev, Gains(), make_reference())
    out4, out5 = TickOutput.idle(n, inp.prev), TickOutput.idle(n + 1, prev)
    ConsensusFamily().step(np.arange(n), inp, out4)
    ConsensusFamily().step(np.array([0, 1, 3, 4]), inp5, out5)
    keep = [0, 1, 3, 4]
    np.testing.assert_allclose(out5.v[keep], out4.v, atol=1e-12)
    np.testing.assert_allclose(out5.omega[keep], out4.omega, atol=1e-12)
    np.testing.assert_allclose(out5.next["vc"][keep], out4.next["vc"], atol=1e-12)
    assert out5.v[2] == 0.0 and np.isnan(out5.next["vc"][2]).all()


def test_consensus_family_rows_of_other_codes_stay_idle():
    rng = np.random.default_rng(11)
    inp = tick_input(rng, 3, random_graph(rng, 3, 1.0), codes=[3, 1, 4], missing=0.0)
    out = TickOutput.idle(3, inp.prev)
    ConsensusFamily().step(np.arange(3), inp, out)
    assert out.v[2] == 0.0 and np.isnan(out.next["vc"][2]).all()
    assert np.isfinite(out.next["vc"][:2]).all()


def test_every_family_field_is_published():
    fields = message_fields(build_families())
    team = Team(2, Gains())
    out = team.tick(
        0.0,
        np.zeros((2, 2)),
        np.array([3, 1]),
        np.zeros((2, 3)),
        np.zeros((2, 2)),
        make_reference(),
        True,
    )
    assert all(name in out.next for name in fields)


def test_a_sparse_ring_of_3000_robots_hears_the_leader_one_hop_per_tick():
    """The chapter 2 team at swarm size: a sparse ring, no N x N array anywhere."""
    n = 3000
    i = np.arange(n)
    ring = sp.csr_array(
        (np.ones(2 * n), (np.concatenate((i, i)), np.concatenate(((i + 1) % n, (i - 1) % n)))),
        shape=(n, n),
    )
    team = Team(n, Gains())
    codes = np.ones(n, dtype=int)
    codes[0] = 3
    pose = np.column_stack((np.cos(i), np.sin(i), np.zeros(n)))
    for k in range(4):
        out = team.tick(k * 0.1, ring, codes, pose, np.zeros((n, 2)), make_reference(), k == 0)
        hops = np.minimum(i, n - i)  # ring distance from the leader
        informed = np.isfinite(out.next["vc"][:, 0])
        np.testing.assert_array_equal(informed, hops <= k)
    assert out.next["conf"].strides == (0, 0)  # never written: a broadcast, no memory
    moving = informed & (hops > 0)
    assert (out.v[moving] != 0).all() and (out.v[~informed] == 0).all()
