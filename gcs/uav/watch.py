"""What the aircraft do on their own: failsafe triggers and mode changes nobody commanded,
read from each standard telemetry packet (249) as it arrives, so each becomes an alert
within one poll of the telemetry that shows it."""

from __future__ import annotations

import threading
from dataclasses import dataclass

from drivers.commbox.packets import Failsafe, Mode


def mode_name(mode: int) -> str:
    return Mode(mode).name.lower() if mode in Mode._value2member_map_ else f"mode {mode}"


def failsafe_names(bits: int) -> list[str]:
    return [f.name.lower() for f in Failsafe if bits >> int(f) & 1]


@dataclass
class Finding:
    kind: str  # "failsafe" or "mode"
    text: str
    alert: bool


class ModeWatch:
    """Per aircraft: the last mode and failsafe word seen, and the mode last commanded."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self._mode: dict[int, int] = {}
        self._failsafe: dict[int, int] = {}
        self._commanded: dict[int, int] = {}

    def commanded(self, addr: int, mode: int, pending=None) -> None:
        """The station is sending `mode` to `addr` (the operator's or the follower's order);
        once `pending` ends refused, failed or cancelled, a change to it is no longer one."""
        with self.lock:
            self._commanded[addr] = (int(mode), pending)

    def _expected(self, addr: int, mode: int) -> bool:
        entry = self._commanded.get(addr)
        if entry is None or entry[0] != mode:
            return False
        p = entry[1]
        return p is None or not (p.done and not p.ok)

    def telemetry(self, addr: int, values: dict) -> list[Finding]:
        out: list[Finding] = []
        try:
            mode = int(values.get("mode", -1))
            fs = int(values.get("failsafe_status", 0))
        except (TypeError, ValueError, OverflowError):
            return out
        with self.lock:
            old_fs = self._failsafe.get(addr, 0)
            old_mode = self._mode.get(addr)
            self._failsafe[addr] = fs
            self._mode[addr] = mode
            raised = fs & ~old_fs
            if raised:
                names = ", ".join(failsafe_names(raised)) or f"bits {raised:#x}"
                out.append(Finding("failsafe", f"failsafe triggered: {names}", True))
            cleared = old_fs & ~fs
            if cleared:
                out.append(
                    Finding(
                        "failsafe", f"failsafe cleared: {', '.join(failsafe_names(cleared))}", False
                    )
                )
            if old_mode is not None and mode != old_mode:
                if self._expected(addr, mode):
                    del self._commanded[addr]
                    text = f"mode {mode_name(old_mode)} -> {mode_name(mode)} (commanded)"
                    out.append(Finding("mode", text, False))
                else:
                    why = f" after failsafe {', '.join(failsafe_names(fs))}" if fs else ""
                    text = (
                        f"switched itself from {mode_name(old_mode)} to {mode_name(mode)}"
                        f"{why} (not commanded)"
                    )
                    out.append(Finding("mode", text, True))
        return out
