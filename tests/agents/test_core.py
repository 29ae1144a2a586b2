"""A team of agents exchanging payloads computes exactly what the in-process team does."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.base import Gains
from drivers.agents.payload import decode, encode
from gcs.agents.core import AgentCore, reference_of, reference_payload
from gcs.experiment.edf import example_path, read_edf
from gcs.experiment.planner import Planner, PlannerConfig
from gcs.runner.team import Team
from sim.placement import circle_placement

T = 0.1


def unicycle(pose: np.ndarray, v: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Every robot moved one tick by its command (a kinematic stand-in for the world)."""
    out = pose.copy()
    out[:, 0] += v * np.cos(pose[:, 2]) * T
    out[:, 1] += v * np.sin(pose[:, 2]) * T
    out[:, 2] += omega * T
    return out


def run_both(name: str, ticks: int, lost: set[tuple[int, int]] = frozenset()):
    """(in-process log, agents' log) of (v, ω) per tick; `lost` drops (tick, robot) messages
    between agents and the same links in process."""
    exp = read_edf(example_path(name))
    n = exp.n
    planner_a = Planner(exp, PlannerConfig(path="circle", period=T))
    planner_b = Planner(exp, PlannerConfig(path="circle", period=T))
    team = Team(n, Gains())
    agents = [AgentCore(n, i + 1) for i in range(n)]
    pose_a = circle_placement(n)
    pose_b = pose_a.copy()
    vel = np.zeros((n, 2))
    logs_a, logs_b = [], []
    published: list = [None] * n
    from gcs.runner.bus import Bus

    bus = Bus()
    for k in range(ticks):
        sa, sb = planner_a.sample(), planner_b.sample()
        codes = np.asarray(sa.stage.leaders)
        links = bus.links(sa.stage.matrix, codes)
        if lost:
            a = links.A.toarray()
            for kk, robot in lost:
                if kk == k - 1:
                    a[:, robot - 1] = 0
            from controllers.base import Topology

            links = Topology(a)
        out = team.tick(sa.t, links, codes, pose_a, vel, sa.reference, sa.stage_started)
        logs_a.append(np.column_stack((out.v, out.omega)))
        pose_a = unicycle(pose_a, out.v, out.omega)

        ref = reference_of(decode(encode(reference_payload(k, sb.t, sb.reference))))
        v, w = np.zeros(n), np.zeros(n)
        sent = []
        for agent in agents:
            for j, msg in enumerate(published):
                if msg is not None and (k - 1, j + 1) not in lost:
                    agent.hear(decode(msg))
            o = agent.step(
                k,
                sb.t,
                sb.stage.matrix,
                codes,
                pose_b[agent.row],
                vel[agent.row],
                ref,
                sb.stage_started,
            )
            v[agent.row], w[agent.row] = o.v[agent.row], o.omega[agent.row]
            sent.append(encode(agent.message(k, sb.t, o)))
        published = sent
        logs_b.append(np.column_stack((v, w)))
        pose_b = unicycle(pose_b, v, w)
    return np.array(logs_a), np.array(logs_b)


@pytest.mark.parametrize(
    "name", ["chapter2", "dynamic_formation", "dynamic_membership", "oscillator"]
)
def test_agents_compute_what_the_team_computes(name):
    a, b = run_both(name, 250)
    assert np.abs(a).max() > 0.01  # the robots move
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)  # summation order only


def test_a_lost_message_is_the_in_process_bus_loss():
    lost = {(k, 2) for k in range(40, 60)}
    a, b = run_both("chapter2", 120, lost)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)  # summation order only
    clean, _ = run_both("chapter2", 120)
    assert not np.array_equal(a, clean)  # the loss did change what the robots did
