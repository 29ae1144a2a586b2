"""Codes 4-16 compute what the plain law says, robot by robot.

The laws written out one robot at a time (docs/controllers.md), on random graphs with robots
that have published nothing yet, and the families the same with a disconnected robot between
their rows.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from controllers.angles import wrap_angle
from controllers.attitude import AttitudeFamily
from controllers.base import Gains, Messages, TickInput, TickOutput, Topology
from controllers.dynamic_formation import (
    DynamicFormationFamily,
    _slot_offsets,
    vector_consensus,
)
from controllers.ellipse import ellipse_slots
from controllers.existence import existence_step, rank_and_count
from controllers.formation import circle_offsets
from controllers.handpoint import hand_point, unicycle_command
from controllers.oscillator import OscillatorFamily, exact_step_matrix, oscillator_step
from controllers.registry import build_families, message_fields
from controllers.velocity import VelocityConsensusFamily
from tests.controllers.conftest import make_reference

FIELDS = message_fields(build_families())


def random_graph(rng, n: int, p: float) -> np.ndarray:
    a = (rng.random((n, n)) < p).astype(float)
    np.fill_diagonal(a, 0.0)
    return a


def random_tick(rng, n: int, matrix, codes, missing: float = 0.2, gains=None) -> TickInput:
    """A tick with random last messages; each field is missing (NaN) for a fraction
    `missing` of the robots, as for robots that have not published it yet."""
    prev = Messages.allocate(n, FIELDS)
    pose = np.column_stack((rng.normal(size=(n, 2)), rng.uniform(-4, 4, n)))
    values = {
        "pose": pose,
        "hand": hand_point(pose, 0.15),
        "velocity": rng.normal(scale=0.2, size=(n, 2)),
        "vc": np.column_stack((rng.normal(size=(n, 2)), rng.uniform(-4, 4, n))),
        "hvel": rng.normal(scale=0.2, size=(n, 2)),
        "att_est": rng.uniform(-4, 4, n),
        "att_rate": rng.normal(scale=0.3, size=n),
        "xi": rng.normal(size=(n, 2)),
        "zeta": rng.normal(scale=0.1, size=(n, 2)),
        "osc_alpha": rng.choice([0.0044, 0.071], size=(n, 1)) * np.ones((1, 2)),
        "shape": np.column_stack(
            (rng.uniform(0.5, 3, (n, 2)), rng.uniform(1, 6, n), rng.uniform(0, 1, n))
        ),
        "conf": rng.choice([0.0, 0.5, 0.75, 1.0, np.nan], size=(n, n)),
        "member": rng.choice([0.0, 1.0], size=(n, n)),
        "slot": rng.normal(size=(n, 2)),
    }
    values["vc_prev"] = values["vc"] + rng.normal(scale=0.05, size=(n, 3))
    values["att_est_prev"] = values["att_est"] + rng.normal(scale=0.05, size=n)
    values["shape_prev"] = values["shape"] + rng.normal(scale=0.01, size=(n, 4))
    for name, value in values.items():
        if name not in ("conf", "member"):
            value[rng.random(n) < missing] = np.nan
        prev[name] = value
    ref = make_reference(
        vc=(0.3, -0.2, 0.7),
        vc_rate=(0.05, 0.0, 0.1),
        shape=(2.0, 1.0, 4.0, 0.2),
        oscillator=(1.2, 0.3, -0.05, 0.1),
        alpha=(0.0044, 0.02),
    )
    pose_now = pose + rng.normal(scale=0.01, size=(n, 3))
    pose_now[~np.isfinite(pose_now)] = 0.3
    velocity = rng.normal(scale=0.2, size=(n, 2))
    codes = np.asarray(codes)
    return TickInput(0, 0.0, matrix, codes, pose_now, velocity, prev, gains or Gains(), ref)


def finite(x) -> bool:
    return bool(np.isfinite(x).all())


def heard_by(inp: TickInput, i: int) -> np.ndarray:
    return np.flatnonzero(inp.A.toarray()[i])


def command(inp: TickInput, i: int, u: np.ndarray) -> tuple[float, float]:
    g = inp.gains
    v, w = unicycle_command(inp.pose[i : i + 1], u[None], g.hand_distance, g.max_speed, 0.87)
    return float(v[0]), float(w[0])


# --- code 4 -------------------------------------------------------------------------------
def velocity_by_robot(inp: TickInput, i: int) -> tuple[float, float, np.ndarray]:
    """(v, ω, next ζ_i) of robot i by the law of docs/controllers.md, code 4."""
    g, prev, L = inp.gains, inp.prev, inp.gains.hand_distance
    delta = np.nan_to_num(circle_offsets(inp.codes != 0, g.formation_radius))

    def measured(pose, vel):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([c * vel[0] - L * s * vel[1], s * vel[0] + L * c * vel[1]])

    h_i = prev["hand"][i] if finite(prev["hand"][i]) else hand_point(inp.pose[i : i + 1], L)[0]
    z_i = prev["hvel"][i] if finite(prev["hvel"][i]) else measured(inp.pose[i], inp.velocity[i])
    u = np.zeros(2)
    for j in heard_by(inp, i):
        h_j, z_j = prev["hand"][j], prev["hvel"][j]
        if not finite(z_j):
            z_j = measured(prev["pose"][j], prev["velocity"][j])
        if finite(h_j) and finite(z_j):
            u -= 0.5 * ((h_i - delta[i]) - (h_j - delta[j])) + 1.0 * (z_i - z_j)
    z = z_i + g.T * u
    speed = np.hypot(*z)
    if speed > g.max_speed:
        z = z * (g.max_speed / speed)
    return (*command(inp, i, z), z)


@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("n, p", [(5, 0.6), (40, 0.15), (150, 0.03)])
def test_velocity_consensus_is_the_law_robot_by_robot(n, p, missing):
    rng = np.random.default_rng(n + int(10 * missing))
    codes = np.where(rng.random(n) < 0.8, 4, 3)
    inp = random_tick(rng, n, random_graph(rng, n, p), codes, missing)
    rows = np.flatnonzero(codes == 4)
    out = TickOutput.idle(n, inp.prev)
    VelocityConsensusFamily().step(rows, inp, out)
    for i in rows:
        v, w, z = velocity_by_robot(inp, i)
        np.testing.assert_allclose([out.v[i], out.omega[i]], [v, w], atol=1e-12)
        np.testing.assert_allclose(out.next["hvel"][i], z, atol=1e-12)


# --- codes 5-11, robot mode ---------------------------------------------------------------
def attitude_by_robot(inp: TickInput, i: int) -> tuple[float, float, float]:
    """(ω, next θ̂_i, next w_i) of robot i by the laws of codes 5-11 (robot mode); NaN for
    what its variant does not publish."""
    g, prev, code = inp.gains, inp.prev, int(inp.codes[i])
    ref, lead = inp._reference, code in (7, 9, 11)
    th_c, th_rate = ref.vc[2], ref.vc_rate[2]
    phi, phi_i = prev["pose"][:, 2], inp.pose[i, 2]
    js = heard_by(inp, i)
    est_new = w_new = np.nan
    if code in (5, 6, 7):
        near = [j for j in js if np.isfinite(phi[j])]
        rate = sum(wrap_angle(phi[j] - phi_i) for j in near) / len(near) if near else 0.0
        if lead:
            rate += th_rate + wrap_angle(th_c - phi_i)
    elif code in (8, 9):
        est, own = prev["att_est"], prev["att_est"][i]
        near = [j for j in js if np.isfinite(est[j])]
        est_new = own
        if lead:
            est_new = th_c
        elif near and np.isfinite(own):
            change = sum(wrap_angle(np.nan_to_num(est[j] - prev["att_est_prev"][j])) for j in near)
            pull = sum(wrap_angle(est[j] - own) for j in near)
            est_new = own + (change + g.T * 1.0 * pull) / len(near)
        elif near:  # a first estimate: the neighbours' mean
            est_new = wrap_angle(sum(wrap_angle(est[j]) for j in near) / len(near))
        rate = 0.0
        if np.isfinite(est_new):
            rate = wrap_angle(est_new - phi_i)
            if np.isfinite(own):
                rate += wrap_angle(est_new - own) / g.T
    else:
        rates = np.where(np.isfinite(prev["att_rate"]), prev["att_rate"], prev["velocity"][:, 1])
        w_i = prev["att_rate"][i] if np.isfinite(prev["att_rate"][i]) else 0.0
        near = [j for j in js if np.isfinite(phi[j]) and np.isfinite(rates[j])]
        tau = -sum(0.5 * wrap_angle(phi_i - phi[j]) + (w_i - rates[j]) for j in near)
        if lead:
            tau += -0.5 * wrap_angle(phi_i - th_c) - (w_i - th_rate)
        w_new = rate = float(np.clip(w_i + g.T * tau, -g.max_rot_speed, g.max_rot_speed))
    return float(np.clip(rate, -g.max_rot_speed, g.max_rot_speed)), est_new, w_new


@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("n, p", [(7, 0.5), (60, 0.1), (150, 0.03)])
def test_attitude_robot_mode_is_the_law_robot_by_robot(n, p, missing):
    rng = np.random.default_rng(2 * n + int(10 * missing))
    codes = rng.choice([5, 6, 7, 8, 9, 10, 11, 8, 10], size=n)
    inp = random_tick(rng, n, random_graph(rng, n, p), codes, missing)
    out = TickOutput.idle(n, inp.prev)
    AttitudeFamily().step(np.arange(n), inp, out)
    for i in range(n):
        w, est, rate = attitude_by_robot(inp, i)
        assert out.v[i] == 0.0
        np.testing.assert_allclose(out.omega[i], w, atol=1e-12)
        if inp.codes[i] in (8, 9):
            np.testing.assert_allclose(out.next["att_est"][i], est, atol=1e-12)
        if inp.codes[i] in (10, 11):
            np.testing.assert_allclose(out.next["att_rate"][i], rate, atol=1e-12)


# --- codes 15-16 --------------------------------------------------------------------------
def oscillator_by_robot(inp: TickInput, i: int, method: str):
    """(v, ω, next ξ_i, next ζ_i) of robot i by eqs. 4.10-4.13 as built (None: no α yet)."""
    g, prev, ref = inp.gains, inp.prev, inp._reference
    lead = inp.codes[i] == 16
    js = heard_by(inp, i)
    near = [j for j in js if finite(prev["osc_alpha"][j])]
    if lead:
        alpha = ref.alpha
    elif near:
        alpha = sum(prev["osc_alpha"][j] for j in near) / len(near)
    elif finite(prev["osc_alpha"][i]):
        alpha = prev["osc_alpha"][i]
    else:
        return None
    beta = 10.0 * alpha
    hand = hand_point(inp.pose[i : i + 1], g.hand_distance)[0]
    xi, zeta = prev["xi"][i], prev["zeta"][i]
    if not (finite(xi) and finite(zeta)):
        xi, zeta = hand, np.zeros(2)
    near = [j for j in js if finite(prev["xi"][j]) and finite(prev["zeta"][j])]
    c = beta * len(near) + (beta if lead else 0.0)
    w_xi = beta * sum((prev["xi"][j] for j in near), np.zeros(2))
    w_zeta = beta * sum((prev["zeta"][j] for j in near), np.zeros(2))
    if lead:
        w_xi, w_zeta = w_xi + beta * ref.oscillator[:2], w_zeta + beta * ref.oscillator[2:]
    xi_new, zeta_new = np.zeros(2), np.zeros(2)
    for ax in range(2):
        xb = w_xi[ax] / c[ax] if c[ax] > 0 else 0.0
        zb = w_zeta[ax] / c[ax] if c[ax] > 0 else 0.0
        if method == "exact":
            f = exact_step_matrix(float(alpha[ax]), float(c[ax]), g.T)
            xi_new[ax], zeta_new[ax] = f @ np.array([xi[ax], zeta[ax], xb, zb])
        else:
            u = -alpha[ax] * xi[ax] + c[ax] * (zb - zeta[ax])
            xi_new[ax] = xi[ax] + g.T * zeta[ax] + 0.5 * g.T**2 * u
            zeta_new[ax] = zeta[ax] + g.T * u
    u = (xi_new - xi) / g.T - g.k_track * (hand - xi)
    return (*command(inp, i, u), xi_new, zeta_new)


@pytest.mark.parametrize("method", ["exact", "zoh"])
@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("n, p", [(6, 0.5), (50, 0.1), (140, 0.03)])
def test_oscillator_is_the_law_robot_by_robot(n, p, missing, method):
    rng = np.random.default_rng(3 * n + int(10 * missing))
    codes = np.where(rng.random(n) < 0.2, 16, 15)
    gains = Gains(extra={"oscillator_method": method})
    inp = random_tick(rng, n, random_graph(rng, n, p), codes, missing, gains)
    out = TickOutput.idle(n, inp.prev)
    OscillatorFamily().step(np.arange(n), inp, out)
    for i in range(n):
        law = oscillator_by_robot(inp, i, method)
        if law is None:
            assert out.v[i] == 0.0 and np.isnan(out.next["xi"][i]).all()
            continue
        v, w, xi, zeta = law
        np.testing.assert_allclose([out.v[i], out.omega[i]], [v, w], atol=1e-12)
        np.testing.assert_allclose(out.next["xi"][i], xi, atol=1e-12)
        np.testing.assert_allclose(out.next["zeta"][i], zeta, atol=1e-12)
        np.testing.assert_allclose(out.target[i], xi, atol=1e-12)


def test_stacked_exact_step_is_the_step_per_robot_and_axis():
    rng = np.random.default_rng(4)
    xi, zeta, xb, zb = rng.normal(size=(4, 30, 2))
    c = rng.choice([0.0, 0.044, 0.71, 3.0], size=(30, 2))
    alpha = rng.choice([0.0044, 0.071], size=(30, 2))
    got = oscillator_step(xi, zeta, xb, zb, c, alpha, 0.1)
    for r in range(30):
        for ax in range(2):
            f = exact_step_matrix(alpha[r, ax], c[r, ax], 0.1)
            s = [xi[r, ax], zeta[r, ax], *((xb[r, ax], zb[r, ax]) if c[r, ax] > 0 else (0, 0))]
            np.testing.assert_allclose([got[0][r, ax], got[1][r, ax]], f @ s, rtol=0, atol=1e-12)


# --- codes 12-14 --------------------------------------------------------------------------
def confidence_by_robot(a: np.ndarray, conf: np.ndarray, i: int, eps: float) -> np.ndarray:
    """Robot i's new confidence array: the decaying maximum of docs/controllers.md."""
    c = np.nan_to_num(conf)
    heard = np.flatnonzero(a[i])
    new = np.zeros(len(c))
    if heard.size:
        new = np.maximum(c[heard].max(axis=0) - eps, 0.0)
        new[heard] = 1.0
    new[i] = 1.0
    return new


@pytest.mark.parametrize("n, p", [(1, 0.0), (4, 0.6), (30, 0.1), (30, 0.0), (200, 0.02)])
def test_existence_is_the_decaying_maximum_robot_by_robot(n, p):
    rng = np.random.default_rng(5 * n)
    a = random_graph(rng, n, p)
    a[0] = 0.0  # one robot hears nobody
    conf = rng.choice([0.0, 1 / 32, 0.5, 0.7, 1.0, np.nan], size=(n, n))
    member = rng.choice([0.0, 1.0, np.nan], size=(n, n))
    rows = np.flatnonzero(rng.random(n) < 0.7)
    expected = np.array([confidence_by_robot(a, conf, i, 0.1) for i in rows]).reshape(-1, n)
    was = np.nan_to_num(member[rows]) > 0.5
    for links in (a, sp.csr_array(a), Topology(a)):
        new, mem = existence_step(links, rows, conf, member, 0.1, 0.5, 0.25)
        np.testing.assert_array_equal(new, expected)
        np.testing.assert_array_equal(mem, np.where(was, expected >= 0.25, expected >= 0.5))
    rank, count = rank_and_count(mem, rows)
    for k, i in enumerate(rows):
        present = (mem[k] > 0.5) | (np.arange(n) == i)
        assert count[k] == present.sum() and rank[k] == present[:i].sum()


def test_existence_ignores_stored_zeros():
    a = sp.csr_array(np.array([[0.0, 1.0], [1.0, 0.0]]))
    a.data[0] = 0.0  # robot 1 does not hear robot 2 after all
    new, _ = existence_step(a, np.arange(2), np.full((2, 2), np.nan), np.zeros((2, 2)))
    np.testing.assert_array_equal(new, [[1.0, 0.0], [1.0, 1.0]])


def vector_consensus_by_robot(inp: TickInput, i: int, beta) -> np.ndarray:
    """Robot i's next shape estimate by the P-like / PD-like rule of codes 12-13."""
    g, shape, before = inp.gains, inp.prev["shape"], inp.prev["shape_prev"]
    own = shape[i]
    near = [j for j in heard_by(inp, i) if finite(shape[j])]
    if not near:
        return own
    if not finite(own):
        return np.mean([shape[j] for j in near], axis=0)
    step = sum(g.T * g.gamma * (shape[j] - own) for j in near)
    if beta is not None:
        change = [shape[j] - before[j] for j in near]
        step = step + beta * sum((d for d in change if finite(d)), np.zeros(4))
    return own + step / len(near)


@pytest.mark.parametrize("missing", [0.0, 0.3])
@pytest.mark.parametrize("beta", [None, 0.5])
@pytest.mark.parametrize("n, p", [(6, 0.5), (60, 0.1)])
def test_shape_consensus_is_the_law_robot_by_robot(n, p, beta, missing):
    rng = np.random.default_rng(7 * n + int(10 * missing))
    inp = random_tick(rng, n, random_graph(rng, n, p), [13] * n, missing)
    rows = np.flatnonzero(rng.random(n) < 0.7)
    expected = np.array([vector_consensus_by_robot(inp, i, beta) for i in rows])
    got = vector_consensus(inp, rows, "shape", "shape_prev", beta)
    np.testing.assert_allclose(got, expected.reshape(-1, 4), atol=1e-12)


def test_slot_offsets_are_each_robots_slot_on_its_own_ellipse():
    shape = np.array([[2.0, 1.0, 4.0, 0.0], [2.0, -1.0, 3.6, 0.3], [np.nan] * 4, [1, 1, 2.5, 0]])
    rank, count = np.array([0, 2, 1, 1]), np.array([4, 4, 4, 3])
    got = _slot_offsets(shape, rank, count)
    np.testing.assert_array_equal(got[0], ellipse_slots(2.0, 1.0, 4, 4, 0.0)[0])
    np.testing.assert_array_equal(got[1], ellipse_slots(2.0, 1.0, 4, 4, 0.3)[2])
    assert np.isnan(got[2]).all()
    np.testing.assert_array_equal(got[3], ellipse_slots(1.0, 1.0, 2, 3, 0.0)[1])  # round half even


# --- every family: the same with a disconnected robot between its rows ---------------------
def with_gap(inp: TickInput, at: int) -> TickInput:
    """The same tick with a code-0 robot (nothing published, no links) inserted at `at`."""
    n = inp.n
    a = np.insert(np.insert(inp.A.toarray(), at, 0.0, axis=0), at, 0.0, axis=1)
    prev = Messages.allocate(n + 1, FIELDS)
    for name in FIELDS:
        value = np.insert(inp.prev[name], at, np.nan, axis=0)
        if FIELDS[name].shape == ("N",):
            value = np.insert(value, at, np.nan if name == "conf" else 0.0, axis=1)
        prev[name] = value
    pose = np.insert(inp.pose, at, 0.0, axis=0)
    velocity = np.insert(inp.velocity, at, 0.0, axis=0)
    codes = np.insert(inp.codes, at, 0)
    return TickInput(0, 0.0, a, codes, pose, velocity, prev, inp.gains, inp._reference)


CASES = [
    (VelocityConsensusFamily, [3, 4, 4, 4, 4], {}),
    (AttitudeFamily, [7, 6, 8, 10, 5], {}),
    (AttitudeFamily, [9, 8, 8, 10, 6], {"attitude_target": "formation"}),
    (AttitudeFamily, [11, 10, 10, 10, 10], {}),
    (DynamicFormationFamily, [14, 13, 12, 13, 12], {}),
    (OscillatorFamily, [16, 15, 15, 15, 15], {"oscillator_spacing": 0.5}),
]


@pytest.mark.parametrize("missing", [0.0, 0.25])
@pytest.mark.parametrize("family, codes, extra", CASES)
def test_family_same_with_a_disconnected_robot_between(family, codes, extra, missing):
    rng = np.random.default_rng(len(codes) + int(10 * missing))
    n = len(codes)
    a = random_graph(rng, n, 0.6)
    a = np.maximum(a, a.T)  # existence needs undirected links
    inp = random_tick(rng, n, a, codes, missing, Gains(extra=extra))
    gap = with_gap(inp, 2)
    mine = np.flatnonzero(np.isin(inp.codes, tuple(family.codes)))
    out, out_gap = TickOutput.idle(n, inp.prev), TickOutput.idle(n + 1, gap.prev)
    family().step(mine, inp, out)
    family().step(np.where(mine >= 2, mine + 1, mine), gap, out_gap)
    keep = [i for i in range(n + 1) if i != 2]
    np.testing.assert_allclose(out_gap.v[keep], out.v, atol=1e-12)
    np.testing.assert_allclose(out_gap.omega[keep], out.omega, atol=1e-12)
    np.testing.assert_allclose(out_gap.target[keep], out.target, atol=1e-12)
    for name in family.fields:
        value = out_gap.next[name][keep]
        if family.fields[name].shape == ("N",):
            value = value[:, keep]
        np.testing.assert_allclose(value, out.next[name], atol=1e-12, err_msg=name)
    assert out_gap.v[2] == 0.0 and out_gap.omega[2] == 0.0
