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
from drivers.agents.payload import Kind, Payload
from controllers.registry import message_fields
from gcs.runner.team import Team

EXTRA_FIELDS = ("cmd", "target")
"""Fields an agent publishes beyond its message, for the station's logs: (v, ω) commanded
and the formation target (x, y)."""


class AgentCore:
    def __init__(self, n: int, robot: int, gains: Gains | None = None):
        if not 1 <= robot <= n:
            raise ValueError(f"robot {robot} is not in a team of {n}")
        self.n, self.robot, self.row = n, robot, robot - 1
        self.team = Team(n, gains or Gains())
        self.fields = list(message_fields(self.team.families))
        self.latest: dict[int, Payload] = {}
        """The newest message heard from each robot (0-based row)."""
        self.received = np.zeros(n, dtype=np.int64)
        """Per neighbour: messages that arrived in time for a tick where a_ij = 1."""
        self.expected = np.zeros(n, dtype=np.int64)
        """Per neighbour: ticks where a_ij = 1 (and both were connected)."""

    def hear(self, payload: Payload) -> None:
        """Keep `payload` if it is the newest of its robot (late or repeated ones are dropped)."""
        row = payload.robot - 1
        if payload.kind != Kind.MESSAGE or not 0 <= row < self.n or row == self.row:
            return
        old = self.latest.get(row)
        if old is None or payload.k > old.k:
            self.latest[row] = payload

    def _neighbours(self, k: int, matrix: np.ndarray, codes: np.ndarray) -> np.ndarray:
        """Rows j heard at tick k: a_ij = 1, both connected, and j's tick k - 1 message here.
        At tick 0 every neighbour is heard with its initial message, as the in-process bus
        delivers the unpublished initial messages on the first tick."""
        wanted = np.flatnonzero((np.asarray(matrix)[self.row] != 0) & (codes != 0))
        wanted = wanted[wanted != self.row] if codes[self.row] != 0 else wanted[:0]
        self.expected[wanted] += 1
        if k == 0:
            heard = wanted
        else:
            fresh = [j for j in wanted if (p := self.latest.get(j)) is not None and p.k == k - 1]
            heard = np.array(fresh, dtype=int)
        self.received[heard] += 1
        return heard

    def _delivered(self, heard: np.ndarray) -> Messages:
        """Last tick's messages as this agent has them: its own row, and each heard neighbour's."""
        arrays = {name: np.array(self.team.messages[name]) for name in self.fields}
        for j in heard:
            if j not in self.latest:  # tick 0: the initial message, as allocated
                continue
            sent = self.latest[j].fields
            for name in self.fields:
                if name in sent:
                    arrays[name][j] = sent[name]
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
        a = sp.csr_array(
            (np.ones(heard.size), (np.full(heard.size, self.row), heard)), shape=(self.n, self.n)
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
