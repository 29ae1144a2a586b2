"""The agents: one controller per robot, run for the whole team in lock-step.

Each tick every connected robot computes from the previous tick's messages only; the family
of its leader-array code writes its command and its next message. Codes without a
controller are refused before the run starts.

With a bus delay of d ticks the neighbours' messages a robot hears at tick k are those
published at tick k - 1 - d (the initial, unpublished ones before that tick exists); its own
memory is last tick's row, never delayed. The team keeps the last d + 1 published messages
for that: references only, since published messages are read-only.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from controllers.base import (
    ControllerFamily,
    Gains,
    Messages,
    Reference,
    TickInput,
    TickOutput,
    Topology,
)
from controllers.registry import available_codes, build_families, message_fields


class UnknownCodeError(ValueError):
    pass


class Team:
    def __init__(self, n: int, gains: Gains, delay: int = 0):
        if delay < 0 or int(delay) != delay:
            raise ValueError(f"bus delay must be a whole number of ticks >= 0, not {delay}")
        self.n, self.gains, self.delay = n, gains, int(delay)
        self.families = build_families()
        self.codes_available = available_codes(self.families)
        self.messages = Messages.allocate(n, message_fields(self.families))
        self._history: deque[Messages] = deque([self.messages] * (self.delay + 1))
        """The last d + 1 published messages, oldest first (the initial ones before)."""
        self.k = 0
        self._codes: bytes | None = None
        self._rows: list[tuple[ControllerFamily, np.ndarray]] = []
        """Each family with the rows whose code it serves, for the codes `_codes`."""

    def check_codes(self, codes: np.ndarray) -> None:
        missing = sorted(set(np.unique(codes).tolist()) - self.codes_available)
        if missing:
            raise UnknownCodeError(
                f"no controller for leader-array code(s) {', '.join(map(str, missing))} yet"
            )

    def tick(
        self,
        t: float,
        links: Topology,
        codes: np.ndarray,
        pose: np.ndarray,
        velocity: np.ndarray,
        reference: Reference,
        stage_started: bool,
        *,
        rows: np.ndarray | None = None,
        delivered: Messages | None = None,
    ) -> TickOutput:
        """One tick of every robot, or of `rows` alone (a distributed agent computes its own
        row); `delivered` replaces what the bus delivers (an agent's neighbours as heard over
        the network)."""
        prev = self.messages
        if delivered is None:
            delivered = self._history[0]  # published at tick k - 1 - d
        inp = TickInput(
            self.k,
            t,
            links,
            codes,
            pose,
            velocity,
            prev,
            self.gains,
            reference,
            stage_started,
            delivered,
        )
        out = TickOutput.idle(self.n, prev)
        out.next["pose"] = pose
        out.next["hand"] = inp.hand
        out.next["velocity"] = velocity
        if codes.tobytes() != self._codes:  # a new stage's codes
            self._codes = codes.tobytes()
            self._rows = [
                (f, served)
                for f in self.families
                if (served := np.flatnonzero(np.isin(codes, tuple(f.codes)))).size
            ]
        for family, family_rows in self._rows:
            if rows is not None:
                family_rows = np.intersect1d(family_rows, rows)
            if family_rows.size:
                family.step(family_rows, inp, out)
        out.next.publish()  # what the robots sent: read-only from here on
        self.messages = out.next
        self._history.append(out.next)
        self._history.popleft()
        self.k += 1
        return out
