"""One robot's controller as a distributed agent: the in-process team's code, for one row.

The agent keeps a `Team` of the whole team's size and asks it for its own row only
(`Team.tick(rows=...)`), so the laws are exactly those of the in-process runner. What the bus
does in process, the network does here: the agent hears neighbour j at tick k only when
a_ij = 1 in the stage's matrix, both are connected, and j's message of tick k - 1 arrived in
time; a message that did not arrive is a lost message, as with `--loss` in process.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from controllers.base import Gains, Messages, Reference, TickOutput, Topology
from controllers.registry import message_fields
from drivers.agents.payload import Kind, Payload
from gcs.runner.team import Team

KEEP_TICKS = 4
"""Ticks of messages kept per neighbour (a neighbour may run a tick or two ahead)."""


class AgentCore:
    def __init__(self, n: int, robot: int, gains: Gains | None = None):
        if not 1 <= robot <= n:
            raise ValueError(f"robot {robot} is not in a team of {n}")
        self.n, self.robot, self.row = n, robot, robot - 1
        self.team = Team(n, gains or Gains())
        self.fields = list(message_fields(self.team.families))
        self.heard: dict[int, dict[int, Payload]] = {}
        """Messages heard, by robot (0-based row) and tick, the last KEEP_TICKS of each."""
        self.received = np.zeros(n, dtype=np.int64)
        """Per neighbour: messages that arrived in time for a tick where a_ij = 1."""
        self.expected = np.zeros(n, dtype=np.int64)
        """Per neighbour: ticks where a_ij = 1 (and both were connected)."""

    def hear(self, payload: Payload) -> None:
        """Keep `payload` among its robot's last few ticks (repeats and stale ones dropped):
        a neighbour that ticks ahead must not hide the message of the tick this agent is on."""
        row = payload.robot - 1
        if payload.kind != Kind.MESSAGE or not 0 <= row < self.n or row == self.row:
            return
        kept = self.heard.setdefault(row, {})
        kept[payload.k] = payload
        while len(kept) > KEEP_TICKS:
            del kept[min(kept)]

    def newest(self, row: int) -> int:
        """The tick of the newest message heard from `row` (-2 for none)."""
        kept = self.heard.get(row)
        return max(kept) if kept else -2

    def _neighbours(self, k: int, matrix: np.ndarray, codes: np.ndarray) -> dict[int, Payload]:
        """Neighbours j heard at tick k, with the message they published at tick k - 1:
        a_ij = 1, both connected, and that message here. At tick 0 every neighbour is heard
        with its initial message (None here), as the in-process bus delivers the unpublished
        initial messages on the first tick."""
        wanted = np.flatnonzero((np.asarray(matrix)[self.row] != 0) & (codes != 0))
        wanted = wanted[wanted != self.row] if codes[self.row] != 0 else wanted[:0]
        self.expected[wanted] += 1
        if k == 0:
            heard = dict.fromkeys(wanted.tolist())
        else:
            heard = {
                int(j): p for j in wanted if (p := self.heard.get(j, {}).get(k - 1)) is not None
            }
        self.received[list(heard)] += 1
        return heard

    def _delivered(self, heard: dict[int, Payload | None]) -> Messages:
        """Last tick's messages as this agent has them: its own row, and each heard neighbour's."""
        arrays = {name: np.array(self.team.messages[name]) for name in self.fields}
        for j, p in heard.items():
            if p is None:  # tick 0: the initial message, as allocated
                continue
            for name in self.fields:
                if name in p.fields:
                    arrays[name][j] = p.fields[name]
        delivered = Messages(arrays)
        delivered.publish()
        return delivered

    def step(
        self,
        k: int,
        t: float,
        matrix: np.ndarray,
        codes: np.ndarray,
        pose: np.ndarray,
        velocity: np.ndarray,
        reference: Reference,
        stage_started: bool,
    ) -> TickOutput:
        """Tick k for this robot: own odometry `pose` (x, y, θ) and `velocity` (v, ω)."""
        if self.team.k != k:  # joined late or restarted: the team counts ticks from here
            self.team.k = k
        heard = self._neighbours(k, matrix, codes)
        cols = np.array(sorted(heard), dtype=int)
        a = sp.csr_array(
            (np.ones(cols.size), (np.full(cols.size, self.row), cols)), shape=(self.n, self.n)
        )
        full_pose = np.full((self.n, 3), np.nan)
        full_pose[self.row] = pose
        full_vel = np.full((self.n, 2), np.nan)
        full_vel[self.row] = velocity
        return self.team.tick(
            t,
            Topology(a),
            codes,
            full_pose,
            full_vel,
            reference,
            stage_started,
            rows=np.array([self.row]),
            delivered=self._delivered(heard),
        )

    def message(self, k: int, t: float, out: TickOutput) -> Payload:
        """The payload this agent publishes for tick k: its row of every message field, its
        command and its target."""
        row = self.row
        fields = {name: out.next[name][row] for name in self.fields}
        fields["cmd"] = np.array([out.v[row], out.omega[row]])
        fields["target"] = out.target[row]
        return Payload(Kind.MESSAGE, self.robot, k, t, fields)


def reference_payload(k: int, t: float, ref: Reference) -> Payload:
    fields = {
        "vc": ref.vc,
        "vc_rate": ref.vc_rate,
        "shape": ref.shape,
        "oscillator": ref.oscillator,
        "alpha": ref.alpha,
        "stage": np.array(float(ref.stage)),
    }
    return Payload(Kind.REFERENCE, 0, k, t, fields)


def reference_of(p: Payload) -> Reference:
    f = p.fields
    return Reference(
        f["vc"], f["vc_rate"], f["shape"], f["oscillator"], f["alpha"], int(f["stage"])
    )
