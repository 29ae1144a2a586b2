"""UAV tab (thesis fig. 5.5): preflight, waypoints, modes, RC, telemetry and command states.

Every operation is one call on the headless `UavStation`, run in a bounded thread worker (the
calls wait for the acknowledgement); the tab only shows what the station holds.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable

import numpy as np
from rich.text import Text
from textual import work
from textual.app import ComposeResult, SystemCommand
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical
from textual.message import Message
from textual.screen import ModalScreen
from textual.widget import Widget
from textual.widgets import Button, DataTable, Input, Label, Select, Static

from gcs.tui.model import Console
from gcs.tui.screens.dialogs import ConfirmScreen, FormScreen, MessageScreen
from gcs.tui.widgets.plots import LinePlot
from gcs.tui.widgets.tables import TextTable, ThumbSyncedTable

FIELDS = [
    ("alt", "altitude m"),
    ("speed", "air/gnd m/s"),
    ("course", "course °"),
    ("att", "roll/pitch °"),
    ("battery", "battery V"),
    ("mode", "mode"),
    ("gps", "GPS"),
    ("lat", "lat °"),
    ("lon", "lon °"),
    ("home", "to home m"),
    ("wp", "waypoint"),
    ("to_wp", "to wp m"),
    ("link", "link"),
    ("failsafe", "failsafes"),
]
TALL = {"failsafe": 2}
"""Rows of more than one line: every failsafe named in full, two to a line."""
VALUE_WIDTH = 14
TELEMETRY_COLUMNS = [
    ("", "field", 12),
    ("leader", "leader", VALUE_WIDTH),
    ("follower", "follower", VALUE_WIDTH),
]
PLOT_HZ = 1.0
"""Altitude/airspeed plot redraws per second (telemetry comes every 0.5 s per aircraft)."""
HISTORY_POINTS = 300
"""Telemetry samples kept per aircraft for the plot (150 s at the default 0.5 s poll)."""
COMMAND_ROWS = 40
"""Commands kept in the table (the station keeps them all)."""
FAILSAFE_NAMES = ["gps", "low bat", "crit bat", "comm", "alt"]
"""Bits of 249's failsafe status word (drivers.commbox.packets.Failsafe), as shown."""
OPERATIONS = [
    ("zero", "Zero prs", "Zero pressure"),
    ("sensors", "Sensors", "Check sensors"),
    ("failsafe", "Failsafe", "Set failsafes"),
    ("home", "GPS home", "Set GPS home"),
    ("waypoints", "Waypts", "Waypoint list"),
    ("log", "Log", "Start/stop telemetry log"),
    ("rc", "RC dest", "RC destination to this aircraft"),
    ("takeoff", "Take-off", "Take off"),
    ("land", "Land", "Land"),
    ("loiter", "Loiter", "Loiter"),
    ("nav", "Nav", "Navigate the waypoint list"),
    ("manual", "Manual", "Manual (RC) mode"),
    ("follow", "Follow", "Enable follower mode"),
    ("unfollow", "Unfollow", "Disable follower (loiter)"),
]
CONFIRM = {"takeoff", "land", "loiter", "nav", "manual", "follow", "unfollow"}
FAILSAFE_FORM = [
    ("gps_timeout", "GPS loss timeout s", "10"),
    ("low_battery", "low battery V", "10.5"),
    ("critical_battery", "critical battery V", "9.9"),
    ("comm_timeout", "comm loss timeout s", "10"),
    ("alt_min", "altitude min m", "20"),
    ("alt_max", "altitude max m", "300"),
]


def _f(v: float | None, spec: str) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def _distance(tel, lat_key: str, lon_key: str) -> float:
    """Metres from the aircraft to the point (lat_key, lon_key) of its navigation packet."""
    from gcs.uav.station import latlon_offset

    lat, lon = tel.nav.get(lat_key), tel.nav.get(lon_key)
    if lat is None or lon is None or not math.isfinite(tel.lat) or (lat == 0.0 and lon == 0.0):
        return math.nan
    north, east = latlon_offset(tel.lat, tel.lon, float(lat), float(lon))
    return math.hypot(north, east)


def failsafe_text(bits: int) -> str:
    names = [n for b, n in enumerate(FAILSAFE_NAMES) if bits >> b & 1]
    if not names:
        return "none"
    return "\n".join(", ".join(names[k : k + 2]) for k in range(0, len(names), 2))


def link_text(uav, addr: int) -> str:
    state = uav.link_state(addr)
    age = uav.now() - uav.adapter.poll_health(addr).last_telemetry  # nan before any
    return {"ok": "ok", "lost": "LOST"}.get(state, "no data") + (
        f" {age:.1f} s" if math.isfinite(age) else ""
    )


def telemetry_cells(uav, addr: int) -> dict[str, str]:
    """The panel's values for one aircraft, as text (units in the row labels)."""
    from drivers.commbox import packets as P

    tel = uav.telemetry(addr)
    if tel is None or not tel.std:
        return {key: "-" for key, _ in FIELDS} | {"link": link_text(uav, addr)}
    roll, pitch = tel.get("roll"), tel.get("pitch")
    sats = tel.std.get("gps_sats", 0)
    fs = int(tel.std.get("failsafe_status", 0) or 0)
    alt = _f(tel.alt, "6.1f") if tel.pressure_zeroed else _f(tel.alt, ".0f") + " not zeroed"
    current = tel.nav.get("current_command")
    plan = getattr(uav, "plans", {}).get(addr)
    wp = "-" if current is None else f"{int(current) + 1} of {len(plan) if plan else '?'}"
    course = math.degrees(tel.course) % 360 if math.isfinite(tel.course) else tel.course
    return {
        "alt": alt,
        "speed": f"{_f(tel.airspeed, '.1f')}/{_f(tel.ground_speed, '.1f')}",
        "course": _f(course, "5.0f"),
        "att": f"{_f(math.degrees(roll), '.0f')}/{_f(math.degrees(pitch), '.0f')}",
        "battery": _f(tel.get("battery"), "5.2f"),
        "mode": tel.mode_name,
        "gps": f"{'3D' if tel.status(P.SS_GPS_LOCK) else 'no fix'} {sats} sats",
        "lat": _f(tel.lat, ".6f"),
        "lon": _f(tel.lon, ".6f"),
        "home": _f(_distance(tel, "home_lat", "home_lon"), ".0f")
        if tel.home_set
        else "home not set",
        "wp": wp,
        "to_wp": _f(_distance(tel, "desired_lat", "desired_lon"), ".0f"),
        "link": link_text(uav, addr),
        "failsafe": failsafe_text(fs),
    }


def throttle_text(uav, addr: int) -> str:
    """Where the aircraft's throttle is, from its last telemetry (for the Manual question)."""
    tel = uav.telemetry(addr)
    value = tel.get("throttle") if tel is not None else math.nan
    if not math.isfinite(value):
        return "its throttle is not known (no telemetry)"
    return f"its throttle is at {value:.0f} %"


class RcPanel(Widget, can_focus=True):
    """In manual mode the keyboard moves the RC sticks of the RC destination aircraft."""

    DEFAULT_CSS = "RcPanel { height: 2; } RcPanel:focus { background: $boost; }"
    BINDINGS = [
        Binding("left", "stick('aileron', -10)", "Ail-", show=False),
        Binding("right", "stick('aileron', 10)", "Ail+", show=False),
        Binding("up", "stick('elevator', 10)", "Elev+", show=False),
        Binding("down", "stick('elevator', -10)", "Elev-", show=False),
        Binding("pageup,plus", "stick('throttle', 10)", "Thr+"),
        Binding("pagedown,minus", "stick('throttle', -10)", "Thr-"),
        Binding("comma", "stick('rudder', -10)", "Rud-", show=False),
        Binding("full_stop", "stick('rudder', 10)", "Rud+", show=False),
        Binding("space", "centre", "Centre sticks"),
    ]
    LIMITS = {
        "aileron": (-100, 100),
        "elevator": (-100, 100),
        "rudder": (-100, 100),
        "throttle": (0, 100),
    }

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.sticks = {"aileron": 0, "elevator": 0, "throttle": 0, "rudder": 0}
        self.last = ""

    def render(self) -> str:
        s = self.sticks
        focus = "←→ ail ↑↓ elev PgUp/PgDn thr ,. rud" if self.has_focus else "Tab here to fly RC"
        return (
            f"RC % ail {s['aileron']:+d} elev {s['elevator']:+d} thr {s['throttle']:d} "
            f"rud {s['rudder']:+d} {self.last}\n{focus}"
        )

    def action_stick(self, name: str, delta: int) -> None:
        lo, hi = self.LIMITS[name]
        self.sticks[name] = max(lo, min(hi, self.sticks[name] + delta))
        self.refresh()
        self.post_message(UavPane.SticksMoved())

    def action_centre(self) -> None:
        self.sticks.update(aileron=0, elevator=0, rudder=0)
        self.refresh()
        self.post_message(UavPane.SticksMoved())

    def on_focus(self) -> None:
        self.refresh()

    def on_blur(self) -> None:
        self.refresh()


class WaypointsScreen(ModalScreen[None]):
    """The waypoint list being prepared for one aircraft: add, edit, remove, upload, download."""

    BINDINGS = [Binding("escape", "dismiss", "Close")]
    COLS = [
        ("#", "i", 3),
        ("alt m", "alt", 6),
        ("v m/s", "v", 5),
        ("lat", "lat", 10),
        ("lon", "lon", 11),
        ("r m", "r", 5),
    ]

    def __init__(self, pane: UavPane, addr: int):
        super().__init__()
        self.pane, self.addr = pane, addr

    @property
    def wps(self) -> list:
        return self.pane.console_waypoints(self.addr)

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog wide"):
            yield Label(f"Waypoints for aircraft {self.addr}", classes="dialog-title")
            yield DataTable(id="wp-table", cursor_type="row")
            yield Static("", id="wp-status")
            with Horizontal(classes="dialog-buttons"):
                for bid, label in (
                    ("wp-add", "Add"),
                    ("wp-edit", "Edit"),
                    ("wp-remove", "Remove"),
                    ("wp-upload", "Upload"),
                    ("wp-download", "Download"),
                    ("wp-close", "Close"),
                ):
                    yield Button(label, id=bid, compact=True)

    def on_mount(self) -> None:
        table = self.query_one("#wp-table", DataTable)
        for label, key, width in self.COLS:
            table.add_column(label, key=key, width=width)
        self.fill()

    def fill(self) -> None:
        table = self.query_one("#wp-table", DataTable)
        table.clear()
        for i, w in enumerate(self.wps):
            table.add_row(
                str(i + 1),
                f"{w.alt:.0f}",
                f"{w.airspeed:.1f}",
                f"{w.lat:.6f}",
                f"{w.lon:.6f}",
                f"{w.radius:.0f}",
            )
        tel = self.pane.gcs.uav.telemetry(self.addr)
        cur = tel.nav.get("current_command", "-") if tel else "-"
        self.query_one("#wp-status", Static).update(
            f"{len(self.wps)} waypoints; aircraft's current waypoint: {cur}"
        )

    def status(self, text: str) -> None:
        self.query_one("#wp-status", Static).update(text)

    def edit(self, index: int | None) -> None:
        from drivers.commbox.packets import Waypoint
        from gcs.uav.station import offset_latlon

        if index is None:
            tel = self.pane.gcs.uav.telemetry(self.addr)
            base = (tel.lat, tel.lon) if tel and math.isfinite(tel.lat) else (40.2338, -111.6585)
            lat, lon = offset_latlon(*base, 150.0 * (len(self.wps) + 1), 0.0)
            w = Waypoint(alt=80.0, airspeed=13.0, lat=lat, lon=lon, radius=50.0)
        else:
            w = self.wps[index]
        fields = [
            ("alt", "altitude m", f"{w.alt:g}"),
            ("airspeed", "airspeed m/s", f"{w.airspeed:g}"),
            ("lat", "latitude °", f"{w.lat:.7f}"),
            ("lon", "longitude °", f"{w.lon:.7f}"),
            ("radius", "radius m", f"{w.radius:g}"),
        ]

        def done(values) -> None:
            if not values or any(v is None for v in values.values()):
                return
            if (
                not (-90 <= values["lat"] <= 90 and -180 <= values["lon"] <= 180)
                or values["radius"] <= 0
            ):
                self.status("latitude/longitude out of range or radius not positive: not changed")
                return
            new = Waypoint(**values)
            if index is None:
                self.wps.append(new)
            else:
                self.wps[index] = new
            self.fill()

        self.app.push_screen(FormScreen("Waypoint", fields, allow_empty=False), done)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        event.stop()
        table = self.query_one("#wp-table", DataTable)
        row = table.cursor_row if self.wps else None
        bid = event.button.id
        if bid == "wp-add":
            self.edit(None)
        elif bid == "wp-edit" and row is not None:
            self.edit(row)
        elif bid == "wp-remove" and row is not None and row < len(self.wps):
            del self.wps[row]
            self.fill()
        elif bid == "wp-upload":
            self.status("uploading…")
            self.pane.run_op(
                "waypoint upload",
                self.pane.gcs.uav.upload_waypoints,
                self.addr,
                list(self.wps),
                then=self.after,
            )
        elif bid == "wp-download":
            self.status("downloading…")
            self.pane.run_op(
                "waypoint download",
                self.pane.gcs.uav.download_waypoints,
                self.addr,
                then=self.after_download,
            )
        elif bid == "wp-close":
            self.dismiss(None)

    def after(self, result) -> None:
        self.status(result.message)

    def after_download(self, result) -> None:
        if result.ok:
            self.wps[:] = list(result.data)
            self.fill()
        self.status(result.message)


class UavPane(Vertical):
    class SticksMoved(Message):
        """The operator moved an RC stick (sent to the RC destination aircraft)."""

    def __init__(self, console: Console, **kwargs):
        super().__init__(**kwargs)
        self.gcs = console
        self.history: dict[int, deque] = {}
        self._cmd_rows = 0
        self._states: dict[int, str] = {}
        self._event_count = 0
        self.last_result = ""
        self.results: list = []
        self._shown: dict[str, dict[str, str]] = {}
        self._status = ""

    @property
    def uav(self):
        return self.gcs.uav

    def compose(self) -> ComposeResult:
        if self.uav is None:
            yield Static("No UAV link (start with --uav-link sim:// or a port).", id="uav-none")
            return
        c = self.gcs
        with Horizontal(id="uav-controls"):
            yield Label(f"link {self.uav.link[:22]}  ", id="uav-link")
            yield Label("leader ")
            yield Input(
                str(c.leader), id="uav-leader", compact=True, restrict=r"[0-9]*", max_length=3
            )
            yield Label(" follower ")
            yield Input(
                str(c.follower), id="uav-follower", compact=True, restrict=r"[0-9]*", max_length=3
            )
            yield Label(" act on ")
            yield Select(
                [("leader", "leader"), ("follower", "follower")],
                value="leader",
                allow_blank=False,
                id="uav-target",
                compact=True,
            )
        with Grid(id="uav-ops"):
            for op, label, _ in OPERATIONS:
                yield Button(label, id=f"op-{op}", compact=True, classes="op")
        with Horizontal(id="uav-body"):
            yield TextTable(TELEMETRY_COLUMNS, id="uav-telemetry")
            with Vertical(id="uav-side"):
                yield LinePlot(title="alt m / airspeed m/s", id="uav-plot")
                yield ThumbSyncedTable(id="uav-commands", cursor_type="none")
                yield Static("", id="uav-status")
                yield RcPanel(id="uav-rc")

    def on_mount(self) -> None:
        if self.uav is None:
            return
        tel = self.query_one("#uav-telemetry", TextTable)
        for key, label in FIELDS:
            tel.add_row(key, label, "-", "-", height=TALL.get(key, 1))
        cmds = self.query_one("#uav-commands", DataTable)
        for label, key, width in (
            ("t s", "t", 4),
            ("ac", "ac", 2),
            ("command", "desc", 12),
            ("state", "state", 7),
        ):
            cmds.add_column(label, key=key, width=width)

    # --- addresses -----------------------------------------------------------------------
    def addr(self, role: str) -> int:
        box = self.query_one(f"#uav-{role}", Input)
        return int(box.value) if box.value.isdigit() else (1 if role == "leader" else 2)

    def target(self) -> int:
        role = self.query_one("#uav-target", Select).value
        return self.addr(str(role))

    def console_waypoints(self, addr: int) -> list:
        return self.gcs.waypoints.setdefault(addr, [])

    # --- the tick ------------------------------------------------------------------------
    def update_live(self, tick: int, force: bool = False, hz: float = 5.0) -> None:
        uav = self.uav
        if uav is None:
            return
        tel_table = self.query_one("#uav-telemetry", TextTable)
        grew = False
        for role in ("leader", "follower"):
            addr = self.addr(role)
            cells = telemetry_cells(uav, addr)
            lost = uav.link_state(addr) == "lost"
            shown = self._shown.setdefault(role, {})
            for key, _ in FIELDS:
                value = cells[key]
                mark = ("dim " if lost and key != "link" else "") + value
                if shown.get(key) != mark:
                    shown[key] = mark
                    style = "bold red" if key == "link" and lost else "dim" if lost else ""
                    tel_table.update_cell(key, role, Text(value, style=style))
            t = uav.telemetry(addr)
            if t is not None and math.isfinite(t.t):
                h = self.history.setdefault(addr, deque(maxlen=HISTORY_POINTS))
                if not h or t.t > h[-1][0]:
                    h.append((t.t, t.alt, t.airspeed))
                    grew = True
        if force or (grew and tick % max(1, round(hz / PLOT_HZ)) == 0):
            self.replot()
        self.update_commands()
        self.pull_events()

    def replot(self) -> None:
        series = []
        for role, colour in (("leader", "cyan"), ("follower", "magenta")):
            h = self.history.get(self.addr(role))
            if h:
                a = np.array(h)
                series.append((f"alt{self.addr(role)}", a[:, 0], a[:, 1], colour))
                series.append(
                    (
                        f"v{self.addr(role)}",
                        a[:, 0],
                        a[:, 2],
                        "yellow" if role == "leader" else "green",
                    )
                )
        self.query_one("#uav-plot", LinePlot).show(series)

    def update_commands(self) -> None:
        """The newest COMMAND_ROWS commands (older rows are removed: the table stays small);
        the line below gives the highlighted (else the newest) command in full."""
        uav = self.uav
        cmds = self.query_one("#uav-commands", DataTable)
        first, records = uav.commands.newest(COMMAND_ROWS)
        n = first + len(records)
        for i in range(max(self._cmd_rows, first), n):
            r = records[i - first]
            cmds.add_row(f"{r.t:4.0f}", str(r.addr), r.desc, r.state, key=str(i))
            self._states[i] = r.state
        for key in [k for k in self._states if k < first]:
            del self._states[key]
            if str(key) in cmds.rows:
                cmds.remove_row(str(key))
        if n > self._cmd_rows:
            cmds.move_cursor(row=cmds.row_count - 1)
            cmds.scroll_end(animate=False)
        for i in range(max(first, self._cmd_rows - 12), min(self._cmd_rows, n)):
            r = records[i - first]
            if self._states.get(i) != r.state and str(i) in cmds.rows:
                self._states[i] = r.state
                cmds.update_cell(str(i), "state", r.state)
        self._cmd_rows = n
        detail = ""
        if records:
            row = cmds.cursor_row if 0 <= cmds.cursor_row < cmds.row_count else cmds.row_count - 1
            key = int(cmds.coordinate_to_cell_key((row, 0)).row_key.value or n - 1)
            r = records[key - first] if first <= key < n else records[-1]
            why = f": {r.reason}" if r.reason else ""
            detail = f"ac{r.addr} {r.desc} {r.state}{why}"
        logs = ", ".join(f"ac{a} {lg.lines} lines" for a, lg in uav.loggers.items()) or "off"
        fm = getattr(uav, "follower", None)
        follow = (
            f"follower {fm.follower} on leader {fm.leader}: {fm.sent} waypoints sent"
            if fm is not None and fm.active
            else "follower off"
        )
        status = f"{detail}\nlog: {logs} · {follow}\n{self.last_result}"
        if status != self._status:
            self._status = status
            self.query_one("#uav-status", Static).update(status)

    def pull_events(self) -> None:
        """Copy the station's new events into the console's event log (no station lock: the
        station only appends to its event list)."""
        uav = self.uav
        if uav is None:
            return
        n = len(uav.events)
        new = uav.events[self._event_count : n]
        self._event_count = n
        for e in new:
            alert = getattr(e, "alert", False) or e.kind == "failsafe"
            level = "error" if alert or e.kind in ("failed", "refused", "link") else "info"
            text = e.text if e.text.startswith(e.kind) else f"{e.kind}: {e.text}"
            self.gcs.events.add(f"uav{e.addr}" if e.addr else "uav", text, level)

    # --- operations ----------------------------------------------------------------------
    def run_op(
        self, desc: str, fn: Callable, *args, then: Callable | None = None, **kwargs
    ) -> None:
        self.last_result = f"{desc}: sent, waiting for acknowledgement…"
        self._op_worker(desc, fn, args, kwargs, then)

    @work(thread=True, group="uav-ops")
    def _op_worker(self, desc, fn, args, kwargs, then) -> None:
        try:
            result = fn(*args, **kwargs)
        except Exception as exc:  # shown to the operator, never swallowed
            from gcs.uav.station import OpResult

            result = OpResult(False, f"{desc}: {type(exc).__name__}: {exc}")
        self.app.call_from_thread(self._done, desc, result, then)

    def _done(self, desc, result, then) -> None:
        self.results.append((desc, result))
        self.last_result = ("ok: " if result.ok else "FAILED: ") + result.message
        self.gcs.events.add("uav", self.last_result, "info" if result.ok else "error")
        self.app.notify(result.message, severity="information" if result.ok else "error")
        if then is not None:
            then(result)

    def operation(self, op: str) -> None:
        uav = self.uav
        if uav is None:
            self.app.notify("no UAV link", severity="error")
            return
        addr = self.target()
        if op == "follow" or op == "unfollow":
            addr = self.addr("follower")
        simple: dict[str, tuple[str, Callable, tuple]] = {
            "zero": ("zero pressure", uav.zero_pressure, (addr,)),
            "home": ("set GPS home", uav.set_home, (addr,)),
            "rc": ("RC destination", uav.set_rc_destination, (addr,)),
            "takeoff": ("take-off", uav.takeoff, (addr,)),
            "land": ("land", uav.land, (addr,)),
            "loiter": ("loiter", uav.loiter, (addr,)),
            "nav": ("navigation", uav.nav, (addr,)),
            "manual": ("manual", uav.manual, (addr,)),
            "follow": ("follower on", uav.enable_follower, (self.addr("leader"), addr)),
            "unfollow": ("follower off", uav.disable_follower, ()),
        }
        if op in simple:
            desc, fn, args = simple[op]
            if op in CONFIRM:
                what = {
                    "takeoff": f"Take off aircraft {addr}? It will climb out on full throttle.",
                    "land": f"Land aircraft {addr} at its GPS home?",
                    "loiter": f"Put aircraft {addr} in loiter?",
                    "nav": f"Fly aircraft {addr} along its waypoint list?",
                    "manual": f"Hand aircraft {addr} to the RC sticks (manual)? "
                    f"By telemetry {throttle_text(uav, addr)}; the RC throttle stick is at "
                    f"{self.query_one(RcPanel).sticks['throttle']} %.",
                    "follow": f"Make aircraft {addr} follow aircraft {self.addr('leader')}?",
                    "unfollow": f"Stop following: aircraft {addr} will loiter.",
                }[op]

                def answer(yes: bool | None) -> None:
                    if yes:
                        self.run_op(desc, fn, *args)

                self.app.push_screen(ConfirmScreen(what), answer)
            else:
                self.run_op(desc, fn, *args)
        elif op == "sensors":
            self.run_op("check sensors", uav.check_sensors, addr, then=self._sensor_dialog)
        elif op == "failsafe":

            def send(values) -> None:
                if values is not None:
                    self.run_op("failsafes", uav.set_failsafes, addr, **values)

            self.app.push_screen(
                FormScreen(f"Failsafes of aircraft {addr} (empty = off)", FAILSAFE_FORM), send
            )
        elif op == "waypoints":
            self.app.push_screen(WaypointsScreen(self, addr))
        elif op == "log":
            if addr in uav.loggers:
                self.run_op("stop log", uav.stop_telemetry_log, addr)
            else:
                role = "leader" if addr == self.addr("leader") else "follower"
                self.run_op("start log", uav.start_telemetry_log, addr, role)

    def _sensor_dialog(self, result) -> None:
        if isinstance(result.data, dict):
            lines = [f"{'good' if ok else 'BAD '}  {name}" for name, ok in result.data.items()]
        else:
            lines = [result.message]
        self.app.push_screen(MessageScreen("Sensor check", lines))

    def on_button_pressed(self, event: Button.Pressed) -> None:
        bid = event.button.id or ""
        if bid.startswith("op-"):
            event.stop()
            self.operation(bid[3:])

    def on_uav_pane_sticks_moved(self, event) -> None:
        rc = self.query_one(RcPanel)
        self.send_sticks(dict(rc.sticks))

    @work(thread=True, group="rc", exclusive=True)
    def send_sticks(self, sticks: dict) -> None:
        result = self.uav.set_rc_sticks(**sticks)
        rc = self.query_one(RcPanel)
        rc.last = "acked" if result.ok else "not acked"
        self.app.call_from_thread(rc.refresh)

    def commands(self) -> Iterable[SystemCommand]:
        if self.uav is None:
            return
        for op, _, title in OPERATIONS:
            yield SystemCommand(
                f"UAV: {title}",
                f"{title} (the aircraft chosen in the UAV tab)",
                lambda o=op: self.operation(o),
            )
