"""The result of one station operation, as the console, `gcs uav` and the tests read it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class OpResult:
    ok: bool
    message: str
    data: object = None

    @property
    def status(self) -> int:
        """Exit status of `gcs uav`: 0 acknowledged success, 1 refused or failed."""
        return 0 if self.ok else 1

    def __bool__(self) -> bool:
        return self.ok
