"""The station split (issue 14 item 1): a link-independent core under the feature modules,
over an autopilot adapter; no import cycle."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass

from drivers.commbox.packets import Mode
from gcs.uav import modes, preflight
from gcs.uav.adapter import AutopilotAdapter, PollHealth
from gcs.uav.core import StationCore

FEATURES = ("follow", "preflight", "modes", "waypoints", "telemetry_log", "station")


def _modules_after(stmt: str) -> set[str]:
    code = f"import sys; {stmt}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


def test_core_imports_no_feature_and_no_link():
    mods = _modules_after("import gcs.uav.core")
    assert not {f"gcs.uav.{f}" for f in FEATURES} & mods
    assert "gcs.uav.commbox_adapter" not in mods and "drivers.commbox.client" not in mods


def test_follower_does_not_import_the_station():
    mods = _modules_after("import gcs.uav.follow")
    assert "gcs.uav.station" not in mods


@dataclass(eq=False)
class Done:
    desc: str
    ok: bool = True
    reason: str = ""
    reply: object = None
    state: str = "acked"
    done: bool = True

    def wait(self, timeout=None) -> bool:
        return True


class ScriptedAutopilot:
    """An autopilot family the core has never heard of: every send acknowledged at once."""

    family = "scripted"
    poll_period = 0.5

    def __init__(self) -> None:
        self.listeners = []
        self.sent: list[str] = []
        self.misses = 0
        self.poll_addrs = [1]
        self.known = {1}

    def start(self) -> None: ...
    def service(self, now: float) -> None: ...
    def close(self) -> None: ...
    def wait_bound(self, pending):
        return 1.0

    def cancel(self, pending, reason): ...
    def set_polling(self, addrs, period=None):
        self.poll_addrs = list(addrs)

    def poll_health(self, addr):
        return PollHealth(0.0, 0, 0, self.misses)

    def health_summary(self, addr, now):
        return "scripted"

    def _send(self, desc: str) -> Done:
        self.sent.append(desc)
        return Done(desc)

    def zero_pressure(self, addr):
        return self._send("zero pressure")

    def set_mode(self, addr, mode):
        return self._send(f"mode {Mode(mode).name.lower()}")


def test_the_core_runs_over_any_adapter():
    ap = ScriptedAutopilot()
    t = [0.0]
    core = StationCore(ap, lambda: t[0], lockstep=True, link="scripted://")
    _: AutopilotAdapter = ap  # type: ignore[assignment]  (structurally enough for the core)
    assert preflight.zero_pressure(core, 1).ok and ap.sent == ["zero pressure"]
    std = {"mode": int(Mode.LOITER), "failsafe_status": 0, "system_status": 1 << 14}
    for listener in ap.listeners:
        listener("std", 1, std, 0.0)
    assert modes.set_mode(core, 1, Mode.NAV).ok
    for listener in ap.listeners:
        listener("std", 1, {**std, "mode": int(Mode.NAV)}, 0.5)
    assert core.airborne(1) and core.alerts() == []
    assert any("loiter -> nav (commanded)" in e.text for e in core.events)
    # silence with unanswered requests: the one definition says lost
    t[0] = 3.0
    ap.misses = 2
    assert core.link_state(1) == "lost"
    core.close()
