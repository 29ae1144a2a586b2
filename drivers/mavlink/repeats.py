"""A radio's repeats of MAVLink frames, told from new frames with the same bytes."""

from __future__ import annotations

import math
from collections import OrderedDict

REPEAT_HORIZON = 1.0
"""s within which a frame received again byte for byte is a radio's repeat: later the same
bytes are a new frame (the sequence number wrapped; a new session of the sender)."""
DEDUP_WINDOW = 64
"""Frames remembered (a sender's sequence number wraps at 256)."""


class RepeatFilter:
    """Says whether a received frame repeats one of the last `DEDUP_WINDOW` frames within
    `REPEAT_HORIZON` s; counts the repeats."""

    def __init__(self) -> None:
        self._seen: OrderedDict[bytes, float] = OrderedDict()
        self.repeats = 0

    def is_repeat(self, raw: bytes, now: float) -> bool:
        if now - self._seen.get(raw, -math.inf) < REPEAT_HORIZON:
            self.repeats += 1
            return True
        self._seen.pop(raw, None)
        self._seen[raw] = now
        while len(self._seen) > DEDUP_WINDOW:
            self._seen.popitem(last=False)
        return False
