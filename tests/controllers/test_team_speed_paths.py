"""The cheap paths of a tick compute what the plain law says.

Team.tick avoids copies and gathers: messages are copy-on-write, rows are slices when they
can be, masks are built only when some robot has not published yet, and neighbour sums are
computed once a tick. These tests hold those paths to the law written out robot by robot,
and to each other (slice, index array, mask; every robot finite or not).
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.base import (
    COMMON_FIELDS,
    EVERY,
    Gains,
    Messages,
    TickInput,
    TickOutput,
    as_index,
    wrap_angle,
)
from controllers.consensus import ConsensusFamily, Slots, consensus_update, track_slots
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


def test_messages_are_copy_on_write_and_published_read_only():
    m = Messages.allocate(3, {"a": COMMON_FIELDS["vc"], "b": COMMON_FIELDS["team"]})
    m["a"][0] = 1.0
    c = m.copy()
    assert np.shares_memory(c._arrays["b"], m._arrays["b"])  # not indexed: not copied
    np.testing.assert_array_equal(c["b"], m["b"])  # indexing takes a copy (it may write)
    assert not np.shares_memory(c._arrays["b"], m._arrays["b"])
    c["a"][1] = 2.0
    c["b"] = np.arange(3.0)
    assert np.isnan(m["a"][1]).all() and np.isnan(m["b"]).all()  # the original is untouched
    assert (c["a"][0] == 1.0).all() and (c["a"][1] == 2.0).all()  # and read where unwritten
    with pytest.raises(ValueError, match="read-only"):
        m["a"][2] = 3.0  # published: last tick's messages cannot change
    c.publish()
    with pytest.raises(ValueError, match="read-only"):
        c["b"][0] = 5.0
    d = c.copy()
    d["b"] = 7.0  # a whole-field write broadcasts like an assignment
    np.testing.assert_array_equal(d["b"], [7.0, 7.0, 7.0])
    np.testing.assert_array_equal(c["b"], [0.0, 1.0, 2.0])


def test_adopted_fields_are_not_copied_and_published_read_only():
    m = Messages.allocate(3, {"a": COMMON_FIELDS["vc"], "b": COMMON_FIELDS["team"]})
    c = m.copy()
    mine = np.ones((3, 3))
    c.adopt("a", mine)  # made for the field: taken as it is
    assert c["a"] is mine
    c.adopt("b", m["b"])  # published already: shared, copied when indexed
    assert c._arrays["b"] is m._arrays["b"]
    assert not np.shares_memory(c["b"], m._arrays["b"])
    with pytest.raises(ValueError, match="takes"):
        c.adopt("a", np.ones((3, 2)))
    c.publish()
    assert not mine.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        c.adopt("a", np.zeros((3, 3)))
    d = c.copy()
    d.set_rows("a", EVERY, mine, adopt=True)  # read-only now: shared, not copied
    assert d._arrays["a"] is mine and not np.shares_memory(d["a"], mine)


def test_drive_takes_every_row_as_given_and_writes_other_rows():
    prev = Messages.allocate(3, dict(COMMON_FIELDS))
    out = TickOutput.idle(3, prev)
    v, omega, target = np.ones(3), np.full(3, 2.0), np.zeros((3, 2))
    out.drive(EVERY, (v, omega), target)
    assert out.v is v and out.omega is omega and out.target is target
    out = TickOutput.idle(3, prev)
    out.drive(np.array([2]), (v[:1], omega[:1]))
    np.testing.assert_array_equal(out.v, [0.0, 0.0, 1.0])
    np.testing.assert_array_equal(out.omega, [0.0, 0.0, 2.0])
    assert np.isnan(out.target).all()


def test_team_publishes_its_messages_and_keeps_the_unwritten_fields():
    n = 4
    team = Team(n, Gains())
    ring = np.roll(np.eye(n), 1, axis=1) + np.roll(np.eye(n), -1, axis=1)
    codes = np.array([3, 1, 1, 2])
    pose = np.column_stack((np.cos(np.arange(n)), np.sin(np.arange(n)), np.arange(n) * 0.3))
    conf0 = team.messages["conf"]
    sent = []
    for k in range(5):
        out = team.tick(k * 0.1, ring, codes, pose, np.zeros((n, 2)), make_reference(), k == 0)
        for name in message_fields(team.families):
            assert not out.next[name].flags.writeable, name
        np.testing.assert_array_equal(out.next["hand"], hand_point(pose, 0.15))
        sent.append((out.next, out.next["vc"].copy()))
    # Consensus robots never write the existence arrays: still the very first ones.
    assert out.next["conf"] is conf0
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
    rows = np.flatnonzero(rng.random(n) < 0.5)
    np.testing.assert_allclose(inp.neighbour_angle_sum(EVERY, theta, own), expected, atol=1e-12)
    got = inp.neighbour_angle_sum(rows, theta, own[rows])
    np.testing.assert_allclose(got, expected[rows], atol=1e-12)
    finite = np.nan_to_num(theta)
    every = inp.neighbour_angle_sum(EVERY, finite, own, all_finite=True)
    np.testing.assert_array_equal(every, inp.neighbour_angle_sum(EVERY, finite, own))


@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("beta", [None, 1.0])
@pytest.mark.parametrize("n, p", [(6, 0.5), (60, 0.1), (150, 0.03)])
def test_consensus_update_is_the_law_robot_by_robot(n, p, beta, missing):
    rng = np.random.default_rng(n + int(10 * missing))
    inp = tick_input(rng, n, random_graph(rng, n, p), missing=missing)
    expected = consensus_by_robot(inp, range(n), beta)
    np.testing.assert_allclose(consensus_update(inp, EVERY, beta), expected, atol=1e-12)
    rows = np.flatnonzero(rng.random(n) < 0.6)
    np.testing.assert_allclose(consensus_update(inp, rows, beta), expected[rows], atol=1e-12)
    block = as_index(np.arange(2, n - 1))
    assert isinstance(block, slice)
    np.testing.assert_allclose(consensus_update(inp, block, beta), expected[block], atol=1e-12)


def test_track_slots_same_for_a_slice_an_index_array_and_missing_estimates():
    rng = np.random.default_rng(3)
    n = 6
    inp = tick_input(rng, n, random_graph(rng, n, 0.5), missing=0.0)
    offsets = Slots.of(circle_offsets(np.ones(n, bool), 1.0))
    vc_new = inp.prev["vc"] + rng.normal(scale=0.01, size=(n, 3))
    outs = []
    for rows in (EVERY, np.arange(n), slice(0, n)):
        out = TickOutput.idle(n, inp.prev)
        track_slots(inp, out, rows, vc_new, offsets)
        outs.append(out)
    for out in outs[1:]:
        np.testing.assert_array_equal(out.v, outs[0].v)
        np.testing.assert_array_equal(out.omega, outs[0].omega)
        np.testing.assert_array_equal(out.target, outs[0].target)
    # Robots without an estimate stay idle; the others get what they get with the rest.
    gap = vc_new.copy()
    gap[[1, 4]] = np.nan
    out = TickOutput.idle(n, inp.prev)
    track_slots(inp, out, EVERY, gap, offsets)
    keep = np.array([0, 2, 3, 5])
    assert (out.v[[1, 4]] == 0).all() and np.isnan(out.target[[1, 4]]).all()
    np.testing.assert_array_equal(out.v[keep], outs[0].v[keep])
    np.testing.assert_array_equal(out.target[keep], outs[0].target[keep])
    # Robots without a slot (a NaN offset) stay idle too, alone or beside missing estimates.
    holes = circle_offsets(np.ones(n, bool), 1.0)
    holes[[0, 4]] = np.nan
    for vc, idle in ((vc_new, [0, 4]), (gap, [0, 1, 4])):
        out = TickOutput.idle(n, inp.prev)
        track_slots(inp, out, EVERY, vc, Slots.of(holes))
        rest = np.setdiff1d(np.arange(n), idle)
        assert (out.v[idle] == 0).all() and np.isnan(out.target[idle]).all()
        np.testing.assert_array_equal(out.v[rest], outs[0].v[rest])
        np.testing.assert_array_equal(out.target[rest], outs[0].target[rest])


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
