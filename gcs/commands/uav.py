"""`gcs uav`: scripted UAV operations against a CommBox link (sim:// or a port).

    gcs uav --link URL --addr N OPERATION [options]

Exit status: 0 acknowledged success, 1 refusal or failure, 2 bad input.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.cli import UsageError
from gcs.commands import common
from gcs.inputfile import InputFileError, read_input_file

if TYPE_CHECKING:
    from gcs.uav.results import OpResult

WAYPOINT_COLUMNS = ("alt", "airspeed", "lat", "lon", "radius")


MAX_WAYPOINT_BYTES = 1024 * 1024
"""A waypoint file larger than this is refused unread (a list of thousands is 100 kB)."""


def _read_waypoint_text(p: Path) -> str:
    """The text of a waypoint file: ASCII, in a regular file of at most MAX_WAYPOINT_BYTES."""
    try:
        data = read_input_file(p, MAX_WAYPOINT_BYTES)
        return data.decode("ascii").replace("\r\n", "\n")
    except InputFileError as exc:
        raise UsageError(f"{p}: waypoint file: {exc}") from None
    except UnicodeDecodeError as exc:
        raise UsageError(f"{p}: waypoint file: not ASCII ({exc.reason})") from None


def check_waypoint_target(path: str | Path) -> Path:
    """Where `download` will write: refused before the download when it cannot be written
    (a folder, a FIFO or device, a missing or read-only folder)."""
    p = Path(path)
    if p.is_symlink() or (p.exists() and not p.is_file()):
        raise UsageError(f"{p}: not a regular file (a folder, FIFO, device or symlink)")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{p}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"{p}: not writable")
    return p


def read_waypoint_file(path: str | Path):
    """Waypoints from an ASCII file with columns `alt airspeed lat lon radius` (comments `%`)."""
    from drivers.commbox.packets import Waypoint
    from gcs.uav import limits

    p = Path(path)
    text = _read_waypoint_text(p)
    names = list(WAYPOINT_COLUMNS)
    rows = []
    for lineno, line in enumerate(text.split("\n"), 1):  # \f, \v: not line ends
        s = line.strip()
        if not s:
            continue
        if s.startswith("%"):
            words = s[1:].split()
            if set(WAYPOINT_COLUMNS) <= set(words):
                names = words
            continue
        try:
            vals = [float(x) for x in s.split()]
        except ValueError as exc:
            raise UsageError(f"{p}:{lineno}: expected numbers ({' '.join(names)})") from exc
        if not all(math.isfinite(v) for v in vals):
            raise UsageError(f"{p}:{lineno}: every value must be a finite number")
        if len(vals) != len(names):
            raise UsageError(
                f"{p}:{lineno}: expected {len(names)} columns ({' '.join(names)}), got {len(vals)}"
            )
        row = dict(zip(names, vals, strict=True))
        try:
            for name in WAYPOINT_COLUMNS:
                limits.check(name, row[name])
        except limits.LimitError as exc:
            raise UsageError(f"{p}:{lineno}: {exc}") from None
        rows.append(row)
    if not rows:
        raise UsageError(f"{p}: no waypoints (expected lines of {' '.join(names)})")
    return [
        Waypoint(
            alt=r["alt"], airspeed=r["airspeed"], lat=r["lat"], lon=r["lon"], radius=r["radius"]
        )
        for r in rows
    ]


def write_waypoint_file(path: str | Path, wps, comment: str = "") -> None:
    lines = ["% gcs waypoint list" + (f": {comment}" if comment else "")]
    lines.append("% units: alt m above home, airspeed m/s, lat/lon deg, radius m")
    lines.append("% " + " ".join(WAYPOINT_COLUMNS))
    for w in wps:
        lines.append(f"{w.alt:.6g} {w.airspeed:.6g} {w.lat:.7f} {w.lon:.7f} {w.radius:.6g}")
    try:
        Path(path).write_text("\n".join(lines) + "\n", encoding="ascii")
    except OSError as exc:
        raise UsageError(f"{path}: cannot write the waypoint file ({exc.strerror})") from None


def _station(args, run_name: str | None = None):
    from drivers.commbox.transport import TransportError
    from gcs.uav.station import UavStation

    try:
        return UavStation(
            args.link,
            ack_timeout=args.timeout,
            retries=args.retries,
            logs_dir=args.logs,
            run_name=run_name or f"uav{args.addr}",
        )
    except (TransportError, ConnectionError, ValueError) as exc:
        raise UsageError(str(exc)) from exc


def _run(args) -> int:
    op = args.operation
    if op == "follow":
        return _follow(args)
    if op in ("upload",):
        wps = read_waypoint_file(args.file)
    if op == "download":
        check_waypoint_target(args.file)
    st = _station(args)
    try:
        if op == "telemetry":
            return _telemetry(st, args)
        if op == "status":
            return _status(st, args.addr)
        r = _operation(st, args, wps if op == "upload" else None)
    except KeyboardInterrupt:
        print("interrupted: link closed, logs flushed", flush=True)
        raise
    finally:
        st.close()
    print(r.message)
    return r.status


def _operation(st, args, wps):
    from drivers.commbox.packets import Mode

    op, a = args.operation, args.addr
    if op == "zero-pressure":
        return st.zero_pressure(a)
    if op == "check-sensors":
        r = st.check_sensors(a)
        if r.data:
            for name, ok in r.data.items():
                print(f"  {name:15s} {'good' if ok else 'BAD'}")
        return r
    if op == "failsafe":
        off = set(args.disable or [])
        return st.set_failsafes(
            a,
            gps_timeout=None if "gps" in off else args.gps_timeout,
            low_battery=None if "low-battery" in off else args.low_battery,
            critical_battery=None if "critical-battery" in off else args.critical_battery,
            comm_timeout=None if "comm" in off else args.comm_timeout,
            alt_min=None if "altitude" in off else args.alt_min,
            alt_max=None if "altitude" in off else args.alt_max,
            comm_action=args.comm_action,
        )
    if op == "home":
        return st.set_home(a)
    if op == "takeoff":
        return st.takeoff(a, args.alt, args.airspeed, args.radius, args.lat, args.lon)
    if op == "land":
        return st.land(
            a,
            args.lat,
            args.lon,
            args.rally_lat,
            args.rally_lon,
            args.descent_rate,
            args.radius,
            args.break_alt,
            args.airspeed,
        )
    if op in ("loiter", "nav", "manual"):
        return st.set_mode(a, Mode[op.upper()])
    if op == "rc":
        return _rc(st, a)
    if op == "upload":
        return st.upload_waypoints(a, wps)
    if op == "download":
        r = st.download_waypoints(a)
        if r.ok:
            write_waypoint_file(args.file, r.data, f"downloaded from aircraft {a}")
            r.message += f" -> {args.file}"
        return r
    raise UsageError(f"unknown operation {op}")  # pragma: no cover - argparse restricts


def _rc(st, addr: int) -> OpResult:
    """The CommBox keeps which aircraft its transmitter drives; over MAVLink there is no modem
    and the station's sticks last only as long as the station, so a one-shot `rc` would set
    nothing: it is refused, saying where the sticks are."""
    from gcs.uav.results import OpResult

    if st.adapter.family == "mavlink":
        return OpResult(
            False,
            f"aircraft {addr}: rc refused: over MAVLink each aircraft's transmitter is bound to "
            "its own receiver, and the station's sticks live in the console (F3, RC panel)",
        )
    return st.set_rc_destination(addr)


def _telemetry(st, args) -> int:
    """Poll and log for --seconds; exit 1 when the link died on the way (or never answered)."""
    a = args.addr
    lg = st.start_telemetry_log(a)
    try:
        end = st.now() + args.seconds
        while end - st.now() > 1e-3 and st.write_error is None:
            st.run_for(min(1.0, end - st.now()))
    except KeyboardInterrupt as exc:
        st.stop_reason = f"interrupted by {getattr(exc, 'name', 'SIGINT')}"
        raise
    finally:
        h = st.link_health(a)
        lost = [e for e in st.events if e.kind == "link" and e.alert and e.addr == a]
        state = st.link_state(a)
        done = st.stop_telemetry_log(a)
        print(h)
    answered = st.adapter.poll_health(a).polls_answered > 0
    if st.write_error is not None:
        st.stop_reason = st.write_error
        print(f"telemetry: STOPPED at t {st.now():.1f} s, {st.write_error}")
        print(lg.data)
        return 1
    if not answered:
        print("telemetry: NO REPLIES, " + done.message)
    elif lost or state == "lost":
        when = f" at t {lost[0].t:.1f} s" if lost else ""
        print(f"telemetry: LINK LOST{when} ({state} at the end), " + done.message)
    else:
        print("telemetry: " + done.message)
    print(lg.data)
    return 0 if answered and not lost and state != "lost" else 1


def _status(st, addr: int) -> int:
    """One aircraft's state from fresh telemetry; exit 1 when it does not answer."""
    from gcs.uav.watch import failsafe_names

    tel = st.fresh_telemetry(addr, max_age=0.0)
    if tel is None or not tel.std or not tel.nav:
        print(f"aircraft {addr}: no telemetry (link {st.link_state(addr)})")
        return 1
    fs = failsafe_names(int(tel.get("failsafe_status")))
    flags = [
        "airborne" if tel.airborne else "on the ground",
        "pressure zeroed" if tel.pressure_zeroed else "PRESSURE NOT ZEROED",
        "home set" if tel.home_set else "no GPS home",
    ]
    print(f"aircraft {addr}: mode {tel.mode_name}, {', '.join(flags)}")
    print(f"  position  lat {tel.lat:.6f} lon {tel.lon:.6f} alt {tel.alt:.1f} m")
    print(
        f"  speed     airspeed {tel.airspeed:.1f} m/s, ground {tel.ground_speed:.1f} m/s, "
        f"course {math.degrees(tel.course) % 360:.0f} deg"
    )
    print(f"  battery   {tel.get('battery'):.2f} V, {tel.get('gps_sats'):.0f} GPS satellites")
    print(f"  failsafes {', '.join(fs) if fs else 'none fired'}")
    print(f"  link      {st.link_state(addr)}; {st.link_health(addr)}")
    return 0


class _Progress:
    """A progress line rewritten in place on a terminal; plain lines every 10 s when piped."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.every = 1.0 if self.tty else 10.0
        self._open = False

    def show(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r\x1b[K" + text)
            self._open = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self._open:
            self.stream.write("\n")
            self._open = False


def _follow(args) -> int:
    from controllers.follower import FollowerParams
    from gcs.uav.follow import FollowerMode, start_formation

    if args.leader == args.follower:
        raise UsageError("--leader and --follower must be different aircraft")
    plan = read_waypoint_file(args.leader_plan) if args.leader_plan else None
    args.addr = args.follower
    st = _station(args, f"follow{args.leader}-{args.follower}")
    params = FollowerParams(behind=args.behind, right=args.right, above=args.above)
    code = 1
    fm: FollowerMode | None = None
    progress = _Progress()
    try:
        st.ensure_run_folder()
        print(f"run folder: {st.run_folder}", flush=True)
        r, fm = start_formation(
            st,
            args.leader,
            args.follower,
            params,
            plan,
            args.alt,
            args.comm_timeout,
            alt_floor=args.min_alt,
        )
        print(r.message, flush=True)
        if r.ok:
            code = _fly(st, fm, args, progress)
    except KeyboardInterrupt as exc:
        st.stop_reason = f"interrupted by {getattr(exc, 'name', 'SIGINT')}"
        progress.end()
        print("interrupted: follower told to loiter, logs flushed", flush=True)
        raise
    finally:
        progress.end()
        if fm is not None:
            if fm.active:
                fm.disable(st.stop_reason or f"--duration {args.duration:g} s ended")
            for line in fm.summary():
                print(line)
            fm.close()
        st.close()
        print(st.run_folder, flush=True)
    return code


def _fly(st, fm, args, progress: _Progress) -> int:
    """Follow for --duration; stop at once (exit 1) on a suspension or a lost link."""
    end = st.now() + args.duration
    while end - st.now() > 1e-3 and fm.active:
        st.run_for(min(progress.every, end - st.now()))
        dead = [a for a in (args.leader, args.follower) if st.link_state(a) == "lost"]
        if dead:
            progress.end()
            st.stop_reason = f"link lost with aircraft {', '.join(map(str, dead))}"
            print(f"{st.stop_reason}: follow ended")
            return 1
        if st.write_error is not None:  # the follower is told to loiter on the way out
            progress.end()
            st.stop_reason = st.write_error
            print(f"follow STOPPED at t {st.now():.1f} s, {st.write_error}")
            return 1
        lt, ft = st.telemetry(args.leader), st.telemetry(args.follower)
        if lt is not None and ft is not None:
            err = f"{fm.errors[-1]:5.1f} m" if fm.errors else "  n/a"
            progress.show(
                f"t {st.now():7.1f} s  leader {lt.mode_name} {lt.alt:5.1f} m  "
                f"follower {ft.mode_name} {ft.alt:5.1f} m {ft.airspeed:4.1f} m/s  "
                f"error {err}  waypoints {fm.acked}/{fm.sent}"
            )
    progress.end()
    if not fm.active:
        st.stop_reason = f"follower suspended: {fm.stop_reason}"
        print(st.stop_reason)
        return 1
    return 0


def register(subparsers) -> None:
    from gcs.uav.follow import DEFAULT_ALT_FLOOR
    from gcs.uav.limits import argtype

    p = subparsers.add_parser(
        "uav",
        help="scripted UAV operations over a CommBox link",
        description="One UAV operation against a CommBox link; prints the result plainly. "
        "Exit status 0 only on acknowledged success, 1 on refusal or failure (or a link that "
        "died), 2 on bad input, 130 (128 + signal) when interrupted. "
        "Links: sim:// (in-process simulator; sim://?state=ready starts with pressure zeroed "
        "and home set, state=airborne also flying), tcp://HOST:PORT, serial:///dev/DEV?baud=N, "
        "a /dev/ path or a pyserial URL. Values that cannot be flown are refused before they "
        "are sent (ranges: docs/uav.md).",
    )
    p.add_argument("--link", default="sim://", help="link URL (default: sim://)")
    p.add_argument(
        "--addr",
        type=argtype("addr", True),
        default=1,
        metavar="N",
        help="aircraft address (default: 1)",
    )
    p.add_argument(
        "--timeout",
        type=argtype("ack_timeout"),
        default=0.5,
        metavar="S",
        help="acknowledgement timeout per try, s (default: 0.5)",
    )
    p.add_argument(
        "--retries",
        type=argtype("retries", True),
        default=8,
        metavar="K",
        help="resends per packet (default: 8)",
    )
    p.add_argument(
        "--logs", type=common.logs_dir, default="logs", metavar="DIR",
        help="log folder (default: logs)",
    )  # fmt: skip
    ops = p.add_subparsers(dest="operation", metavar="OPERATION", required=True)

    def op(name, help_):
        return ops.add_parser(name, help=help_, description=help_)

    def num(parser, flag, field, default, unit, what, integer=False):
        parser.add_argument(
            flag,
            type=argtype(field, integer),
            default=default,
            metavar=unit.upper().replace("/", "P") or "X",
            help=f"{what}, {unit} (default: {'none' if default is None else default})",
        )

    op("zero-pressure", "zero the absolute and differential pressures (on the ground)")
    op("check-sensors", "run the sensor check (needs zeroed pressures); lists good/bad")
    op("status", "print one aircraft's state (mode, position, battery, failsafes, link)")
    f = op("failsafe", "store failsafe actions and thresholds on the aircraft")
    num(f, "--gps-timeout", "gps_timeout", 10.0, "s", "GPS-loss timeout")
    num(f, "--low-battery", "low_battery", 10.5, "V", "low-battery threshold (goes home)")
    num(f, "--critical-battery", "critical_battery", 9.9, "V", "critical threshold (lands)")
    num(f, "--comm-timeout", "comm_timeout", 10.0, "s", "loss-of-communication timeout")
    num(f, "--alt-min", "alt_min", 20.0, "m", "altitude failsafe floor")
    num(f, "--alt-max", "alt_max", 300.0, "m", "altitude failsafe ceiling")
    f.add_argument(
        "--comm-action",
        choices=("home", "land"),
        default="home",
        help="on loss of communication: home (loiter there) or land at the rally point "
        "(default: home)",
    )
    f.add_argument(
        "--disable",
        nargs="*",
        choices=("gps", "low-battery", "critical-battery", "comm", "altitude"),
        help="failsafes to leave off (default: none)",
    )
    op("home", "set GPS home to the current position (fails without a GPS fix)")
    t = op("takeoff", "send the take-off waypoint, then (once acknowledged) take-off mode")
    num(t, "--alt", "takeoff_alt", 60.0, "m", "take-off altitude above home")
    num(t, "--airspeed", "airspeed", 13.0, "m/s", "airspeed")
    num(t, "--radius", "radius", 50.0, "m", "radius of the orbit at the take-off point")
    t.add_argument(
        "--lat", type=argtype("lat"), help="take-off orbit latitude, deg (default: GPS position)"
    )
    t.add_argument(
        "--lon", type=argtype("lon"), help="take-off orbit longitude, deg (default: GPS position)"
    )
    la = op("land", "send the landing waypoint (descent rate, rally point), then land mode")
    la.add_argument(
        "--lat", type=argtype("lat"), help="touchdown latitude, deg (default: GPS home)"
    )
    la.add_argument(
        "--lon", type=argtype("lon"), help="touchdown longitude, deg (default: GPS home)"
    )
    la.add_argument(
        "--rally-lat",
        type=argtype("lat"),
        help="approach circle centre latitude, deg (default: 120 m south of touchdown)",
    )
    la.add_argument(
        "--rally-lon",
        type=argtype("lon"),
        help="approach circle centre longitude, deg (default: 120 m south of touchdown)",
    )
    num(la, "--descent-rate", "descent_rate", 1.5, "m/s", "descent rate on the approach circle")
    num(la, "--radius", "radius", 50.0, "m", "approach circle radius")
    num(la, "--break-alt", "break_alt", 15.0, "m", "altitude to break out towards touchdown")
    num(la, "--airspeed", "airspeed", 12.0, "m/s", "approach airspeed")
    op("loiter", "circle the current position")
    op("nav", "fly the uploaded waypoint list")
    op("manual", "hand control to the RC transmitter")
    op("rc", "make the RC transmitter control aircraft --addr")
    u = op("upload", "upload a waypoint list file (alt airspeed lat lon radius)")
    u.add_argument("file", help="waypoint file (columns alt airspeed lat lon radius)")
    d = op("download", "download the waypoint list into a file")
    d.add_argument("file", help="file to write (overwritten)")
    fo = op("follow", "fly a follower behind a leader; prints the run folder last")
    fo.add_argument(
        "--leader",
        type=argtype("addr", True),
        required=True,
        metavar="A",
        help="leader address (required)",
    )
    fo.add_argument(
        "--follower",
        type=argtype("addr", True),
        required=True,
        metavar="B",
        help="follower address (required)",
    )
    num(fo, "--behind", "behind", 30.0, "m", "slot distance behind the leader, along its course")
    num(fo, "--right", "right", -20.0, "m", "slot distance right of the track (negative: left)")
    num(fo, "--above", "above", 10.0, "m", "slot height above the leader")
    num(
        fo,
        "--min-alt",
        "follower_floor",
        DEFAULT_ALT_FLOOR,
        "m",
        "lowest altitude above home the follower is ever sent to",
    )
    num(fo, "--duration", "duration", 300.0, "s", "how long to follow")
    num(fo, "--alt", "takeoff_alt", 80.0, "m", "leader altitude")
    num(
        fo,
        "--comm-timeout",
        "comm_timeout",
        10.0,
        "s",
        "loss-of-communication failsafe stored on both aircraft",
    )
    fo.add_argument(
        "--leader-plan",
        metavar="FILE",
        help="leader waypoint list file (default: a 600 x 400 m rectangle around home)",
    )
    fo.add_argument(
        "--logs",
        dest="logs",
        type=common.logs_dir,
        metavar="DIR",
        default=argparse.SUPPRESS,
        help="log folder (default: logs)",
    )
    te = op("telemetry", "poll and log telemetry; prints the log path last")
    num(te, "--seconds", "seconds", 10.0, "s", "how long to poll")
    te.add_argument(
        "--logs",
        dest="logs",
        type=common.logs_dir,
        metavar="DIR",
        default=argparse.SUPPRESS,
        help="log folder (default: logs)",
    )
    p.set_defaults(func=_run)


if __name__ == "__main__":  # pragma: no cover
    from gcs.cli import main

    sys.exit(main(["uav", *sys.argv[1:]]))
