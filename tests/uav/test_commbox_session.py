"""Acknowledged means executed (issue 16 item 1): a station process that starts after another
never gets OK for a command the autopilot answered from the earlier process's cache.

Each "process" is a fresh CommBoxClient (its own random packet IDs and session epoch), as every
`gcs uav` run is; the ground truth is the autopilot's own execution log and mode.
"""

from __future__ import annotations

import pytest

from drivers.commbox import packets as P
from drivers.commbox.client import CommBoxClient
from drivers.commbox.packets import PT, Mode
from gcs.uav.station import UavStation
from sim.uav.aircraft import ne_to_latlon
from sim.uav.faults import FaultConfig
from sim.uav.link import WorldTransport, prepare
from sim.uav.world import UavWorld

FAULTS = FaultConfig(loss=0.2, duplicate=0.1, corrupt=0.02)


def flying_world(world: UavWorld) -> UavWorld:
    """Both aircraft airborne, aircraft 1 with a flight plan (so nav and loiter are flyable)."""
    with world.lock:
        prepare(world, "airborne")
        ap = world.autopilots[1]
        ap.waypoints = [
            P.Waypoint(
                P.WpSlot.LIST,
                i,
                P.WpKind.WAYPOINT,
                70.0,
                13.0,
                *ne_to_latlon(n, 300.0, ap.aircraft.home),
            )
            for i, n in enumerate((0.0, 400.0))
        ]
    return world


def mode_executions(world: UavWorld) -> int:
    with world.lock:
        return sum(1 for e in world.autopilots[1].executed if e.type == PT.MODE)


class Tally:
    """Exit-0 operations, and those the autopilot did not execute or left in another mode."""

    def __init__(self) -> None:
        self.ok = self.not_executed = self.wrong_mode = 0

    def check(self, world: UavWorld, ok: bool, before: int, mode: Mode) -> None:
        if not ok:
            return
        self.ok += 1
        self.not_executed += mode_executions(world) != before + 1
        with world.lock:
            self.wrong_mode += world.autopilots[1].mode != mode


def lockstep_operations(world: UavWorld, seed: int, count: int) -> Tally:
    """`count` alternating loiter/nav commands, each from a fresh client, in simulated time."""
    now = [0.0]
    tally = Tally()
    for k in range(count):
        mode = Mode.NAV if k % 2 == 0 else Mode.LOITER
        client = CommBoxClient(WorldTransport(world), clock=lambda: now[0], seed=1000 * seed + k)
        before = mode_executions(world)
        cmd = client.submit(1, P.ModeCmd(mode), desc=f"mode {mode.name.lower()}")
        while not cmd.done:
            now[0] += 0.01
            world.advance(now[0])
            client.service(now=now[0])
        tally.check(world, cmd.ok, before, mode)
    return tally


@pytest.mark.parametrize("faults", [None, FAULTS], ids=["clean", "faults"])
def test_fresh_stations_get_ok_only_for_what_was_executed(faults):
    totals = Tally()
    for seed in range(20):
        world = flying_world(UavWorld(2, faults=faults or FaultConfig(), seed=seed))
        t = lockstep_operations(world, seed, 12)
        totals.ok += t.ok
        totals.not_executed += t.not_executed
        totals.wrong_mode += t.wrong_mode
        assert world.autopilots[2].executed == []  # aircraft 2 heard it all, obeyed none
    assert totals.ok >= 200  # nearly all of 240 commands got through, faults or not
    assert (totals.not_executed, totals.wrong_mode) == (0, 0)


def test_a_resend_within_one_session_is_still_executed_once():
    """The session does not weaken duplicate suppression: radio duplicates and resends after
    lost acks are absorbed, and a repeated SESSION (lost ack) is harmless."""
    world = flying_world(UavWorld(2, faults=FaultConfig(loss=0.3, duplicate=0.3), seed=4))
    now = [0.0]
    client = CommBoxClient(WorldTransport(world), clock=lambda: now[0], seed=4, retries=30)
    cmds = [client.submit(1, P.ModeCmd(m)) for m in (Mode.NAV, Mode.LOITER) * 10]
    while not cmds[-1].done:
        now[0] += 0.01
        world.advance(now[0])
        client.service(now=now[0])
    ap = world.autopilots[1]
    assert all(c.ok for c in cmds)
    assert [(e.type, e.pid) for e in ap.executed] == [(PT.MODE, c.pid) for c in cmds]
    assert ap.duplicates > 0 and ap.sessions == 1


def test_an_autopilot_without_sessions_is_used_as_before():
    """Backwards compatible: an autopilot that refuses SESSION gets the command anyway, and the
    station says once what that means."""
    world = flying_world(UavWorld(1))
    ap = world.autopilots[1]
    real = ap.receive

    def old_autopilot(frame, t):
        if frame.type == PT.SESSION:
            return [ap._ack(frame, P.Status.REFUSED, "refused: packet type 95 not handled")]
        return real(frame, t)

    ap.receive = old_autopilot
    now = [0.0]
    client = CommBoxClient(WorldTransport(world), clock=lambda: now[0], seed=1)
    errors = []
    client.listeners.append(lambda kind, addr, obj, t: kind == "error" and errors.append(obj))
    cmds = [client.submit(1, P.ModeCmd(m)) for m in (Mode.NAV, Mode.LOITER)]
    while not cmds[-1].done:
        now[0] += 0.01
        world.advance(now[0])
        client.service(now=now[0])
    assert [c.ok for c in cmds] == [True, True] and ap.mode == Mode.LOITER
    assert len(errors) == 1 and "refused the session" in errors[0]


def test_fresh_stations_over_tcp(served_world, tmp_path):
    """The same over a real TCP socket: one UavStation per operation, as `gcs uav` makes."""
    srv = served_world(2, faults=FaultConfig(loss=0.1, duplicate=0.05, corrupt=0.01), seed=3)
    world = flying_world(srv.world)
    tally = Tally()
    for k in range(16):
        mode = Mode.NAV if k % 2 == 0 else Mode.LOITER
        before = mode_executions(world)
        st = UavStation(srv.endpoints[0], logs_dir=tmp_path, seed=k % 4)
        try:
            result = st.set_mode(1, mode)
        finally:
            st.close()
        tally.check(world, result.ok, before, mode)
    assert tally.ok >= 14
    assert (tally.not_executed, tally.wrong_mode) == (0, 0)
