"""Does an exit-0 `gcs uav` operation over MAVLink mean the vehicle executed it, once, on the
right aircraft? Ground truth from the simulator itself.

Per seed, a real `gcs sim --aircraft 2 --mavlink-port 0 --time-scale F --truth-log FILE
[--loss --duplicate --corrupt] --seed S` subprocess; then every `gcs uav` operation, in the
order of tests/mavlink/test_station.py::test_every_operation_over_tcp_against_gcs_sim, each as
a fresh `gcs uav --link mavlink+tcp://127.0.0.1:P --addr A ...` process, alternating aircraft
1 and 2 at each step. The vehicles' truth log (`MavVehicle.note`: commands executed, commands
answered from the cached ACK, parameters set, missions stored, mode and arming changes) is read
after each process has exited, and each record is charged to that operation:

- lost: exit 0, but an action the operation consists of is not in the log (or the stored
  mission or parameter is not the one sent);
- duplicated: an action executed more than once (parameter re-sets, harmless by nature, are
  counted apart);
- misaddressed: anything executed on the other aircraft;
- unexpected: an exit-0 operation executed something it does not consist of;
- executed without exit 0: an operation that exited non-zero, though the vehicle accepted one
  of its actions (the parameters of a refused take-off's waypoint aside);
- status wrong: `status` printed a mode other than the vehicle's.

Then, on a second simulator of the same seed, `gcs uav follow --leader 1 --follower 2`:
its exit status, DO_REPOSITION executed on the follower against "waypoints acknowledged: A of
S", any reposition executed on the leader, and commands executed twice in a row with the same
parameters.

The failsafe step stores a 120 s loss-of-communication timeout: between two processes the
station's heartbeat stops, and at --time-scale 5 the default 10 s would be 2 s of wall clock.

    python bench/bench_mavlink_station.py [--seeds 20] [--time-scale 5] [--no-follow]
        [--follow-seconds 20] [--only-faults | --only-clean]
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from gcs.uav.mavlink_adapter import FROM_PLANE  # noqa: E402

GCS = Path(sys.executable).with_name("gcs")
PLAN = (
    "% alt airspeed lat lon radius\n"
    "60 13 40.2350 -111.6585 30\n70 14 40.2350 -111.6560 30\n65 13.5 40.2338 -111.6560 25\n"
)
WPS = [(40.2350, -111.6585), (40.2350, -111.6560), (40.2338, -111.6560)]
FAILSAFE = {
    "FS_GCS_ENABL": 1.0,
    "FS_LONG_TIMEOUT": 120.0,
    "FS_LONG_ACTN": 1.0,
    "BATT_LOW_VOLT": 10.5,
    "BATT_FS_LOW_ACT": 1.0,
    "BATT_CRT_VOLT": 9.9,
    "BATT_FS_CRT_ACT": 2.0,
    "FENCE_ALT_MIN": 20.0,
    "FENCE_ALT_MAX": 300.0,
    "FENCE_ENABLE": 1.0,
}
C = mav
MODE_CMD = C.MAV_CMD_DO_SET_MODE
STEPS = [  # (argv, expected exit status, what the output says), as in tests/mavlink
    (("takeoff",), 1, "take-off without GPS home"),
    (("zero-pressure",), 0, "pressures zeroed"),
    (("check-sensors",), 0, "all sensors good"),
    (("failsafe", "--comm-timeout", "120"), 0, "failsafes set"),
    (("home",), 0, "GPS home set"),
    (("status",), 0, "pressure zeroed, home set"),
    (("takeoff", "--alt", "70"), 0, "taking off to 70 m"),
    (("status",), 0, "airborne"),  # (repeated until it is)
    (("nav",), 1, "navigation without waypoints"),
    (("upload", "{plan}"), 0, "3 waypoints uploaded"),
    (("download", "{down}"), 0, "3 waypoints downloaded"),
    (("loiter",), 0, "mode loiter"),
    (("nav",), 0, "mode nav"),
    (("rc",), 1, "rc refused: over MAVLink"),  # nothing a fresh process could set
    (("manual",), 0, "mode manual"),
    (("telemetry", "--seconds", "1.5"), 0, "telemetry: "),
    (("land",), 0, "landing"),
]
MUTATING = ("command", "param", "mission", "set_mode")


def expected_actions(argv: tuple[str, ...], armed: bool) -> list[tuple]:
    """The actions an operation consists of: ("command", id, param2 or None), ("param",
    name, value), ("mission", kind)."""
    op = argv[0]
    if op == "zero-pressure":
        return [("command", C.MAV_CMD_PREFLIGHT_CALIBRATION, None)]
    if op == "check-sensors":
        return [("command", C.MAV_CMD_RUN_PREARM_CHECKS, None)]
    if op == "failsafe":
        return [("param", n, v) for n, v in FAILSAFE.items()]
    if op == "home":
        return [("command", C.MAV_CMD_DO_SET_HOME, None)]
    if op == "takeoff":
        alt = float(argv[2]) if len(argv) > 2 else 60.0
        acts = [("param", "TKOFF_ALT", alt), ("param", "AIRSPEED_CRUISE", 13.0)]
        if not armed:
            acts.append(("command", C.MAV_CMD_COMPONENT_ARM_DISARM, None))
        return acts + [("command", MODE_CMD, 13.0)]
    modes = {"nav": 10.0, "loiter": 12.0, "manual": 0.0}
    if op in modes:
        return [("command", MODE_CMD, modes[op])]
    if op == "upload":
        return [("mission", "plan")]
    if op == "land":
        return [("mission", "landing"), ("command", C.MAV_CMD_DO_LAND_START, None)]
    return []  # status, download, telemetry, rc (rc is the station's own setting)


def action_of(rec: dict) -> tuple | None:
    k = rec["kind"]
    if k == "command":
        p2 = rec["params"][1] if rec["command"] == MODE_CMD else None
        return ("command", rec["command"], p2)
    if k == "param":
        return ("param", rec["name"], None)
    if k == "mission":
        cmds = [i[0] for i in rec["items"]]
        return ("mission", "landing" if C.MAV_CMD_DO_LAND_START in cmds else "plan")
    if k == "set_mode":
        return ("command", MODE_CMD, float(rec["mode"]))
    return None


def mission_ok(rec: dict, kind: str) -> bool:
    items = rec["items"]
    got = [(round(x / 1e7, 6), round(y / 1e7, 6)) for c, x, y, _ in items[1:4]]
    if got != WPS or items[4][0] != C.MAV_CMD_DO_JUMP:
        return False
    return kind == "plan" or [i[0] for i in items[5:]] == [
        C.MAV_CMD_DO_LAND_START, C.MAV_CMD_NAV_WAYPOINT, C.MAV_CMD_NAV_LAND,
    ]  # fmt: skip


class Truth:
    """The simulator's truth log, read as it grows."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.pos = 0
        self.state: dict[int, dict] = collections.defaultdict(lambda: {"mode": 0, "armed": False})

    def new(self) -> list[dict]:
        if not self.path.exists():
            return []
        with open(self.path, encoding="ascii") as f:
            f.seek(self.pos)
            text = f.read()
        cut = text.rfind("\n") + 1
        self.pos += cut
        recs = [json.loads(line) for line in text[:cut].splitlines() if line]
        for r in recs:
            if r["kind"] == "state":
                self.state[r["sys"]] = {"mode": r["mode"], "armed": r["armed"]}
        return recs


def start_sim(args: list[str], truth: Path) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(
        [str(GCS), "sim", "--aircraft", "2", "--mavlink-port", "0", "--truth-log", str(truth),
         *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )  # fmt: skip
    line = proc.stdout.readline()
    m = re.match(r"mavlink 1: mavlink\+tcp://127\.0\.0\.1:(\d+)$", line.strip())
    if not m:
        proc.kill()
        raise RuntimeError(f"gcs sim printed {line!r}: {proc.stderr.read()}")
    return proc, int(m.group(1))


def stop_sim(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def gcs_uav(port: int, logs: Path, *argv: str, timeout: float = 300) -> tuple[int, str]:
    cmd = [str(GCS), "uav", "--link", f"mavlink+tcp://127.0.0.1:{port}", "--logs", str(logs),
           *argv]  # fmt: skip
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        return -1, f"timed out after {timeout} s: {exc.stdout or ''}"
    return p.returncode, p.stdout + p.stderr


def settle(truth: Truth) -> list[dict]:
    """The records a finished process left: its last frames cross the simulated radio within
    a few of the server's 2 ms polls."""
    time.sleep(0.15)
    return truth.new()


class Tally:
    FIELDS = ("ops", "exit0", "refused_as_expected", "failed", "lost", "duplicated",
              "misaddressed", "unexpected", "executed_not_exit0", "undone", "param_resets",
              "cached", "status_wrong", "wrong_status", "reason_lost", "said_else")  # fmt: skip

    def __init__(self) -> None:
        self.n = dict.fromkeys(self.FIELDS, 0)
        self.reasons: collections.Counter[str] = collections.Counter()
        self.notes: list[str] = []

    def add(self, other: Tally) -> None:
        for k in self.FIELDS:
            self.n[k] += other.n[k]
        self.reasons.update(other.reasons)
        self.notes += other.notes


def judge(t: Tally, argv, addr, code, out, want_status, said, recs, armed_before, truth, where):
    """Charge one operation's records (see the module docstring)."""
    op = argv[0]
    t.n["ops"] += 1
    mine = [r for r in recs if r["sys"] == addr and r["kind"] in MUTATING]
    other = [r for r in recs if r["sys"] != addr and r["kind"] in MUTATING]
    t.n["cached"] += sum(1 for r in recs if r["kind"] == "cached")
    if other:
        t.n["misaddressed"] += len(other)
        t.notes.append(f"{where}: {op} on {addr} executed on the other aircraft: {other}")
    lines = out.strip().splitlines() or [""]
    if (code == 0) != (want_status == 0):
        t.n["wrong_status"] += 1
        t.notes.append(f"{where}: {op} on {addr}: exit {code}, expected {want_status}: "
                       f"{lines[-1]}")  # fmt: skip
    elif said not in out and want_status != 0:
        t.n["reason_lost"] += 1  # refused as expected; the STATUSTEXT naming why was lost
    elif said not in out:
        t.n["said_else"] += 1
        t.notes.append(f"{where}: {op} on {addr}: exit 0 without {said!r}: "
                       + " | ".join(lines[:2]))  # fmt: skip
    expected = expected_actions(argv, armed_before)
    counts = collections.Counter(action_of(r) for r in mine)
    if code != 0:
        if want_status != 0:
            t.n["refused_as_expected"] += 1
        else:
            t.n["failed"] += 1
        last = out.strip().splitlines()[-1] if out.strip() else "(no output)"
        t.reasons[f"{op}: {re.sub(r'[0-9.]+ s', 'N s', last)[:110]}"] += 1
        accepted = [r for r in mine if r["kind"] in ("command", "set_mode", "mission")
                    and r.get("result", 0) == 0]  # fmt: skip
        wanted = {a if a[0] != "param" else ("param", a[1], None) for a in expected}
        took = [r for r in accepted if action_of(r) in wanted]
        arm = [r for r in took if r.get("command") == C.MAV_CMD_COMPONENT_ARM_DISARM]
        if [r["params"][0] for r in arm] == [1.0, 0.0] and len(took) == 2:
            t.n["undone"] += 1  # a refused take-off disarms again (mavlink_adapter.Chain undo)
        elif took:
            t.n["executed_not_exit0"] += len(took)
            t.notes.append(f"{where}: {op} on {addr} exit {code} but executed {took}")
        return
    t.n["exit0"] += 1
    for act in expected:
        key = act if act[0] != "param" else ("param", act[1], None)
        n = counts.pop(key, 0)
        if n == 0:
            t.n["lost"] += 1
            t.notes.append(f"{where}: {op} on {addr} exit 0 but {act} not executed")
            continue
        if act[0] == "param":
            t.n["param_resets"] += n - 1
            last = [r for r in mine if r["kind"] == "param" and r["name"] == act[1]][-1]
            if not math.isclose(last["value"], act[2], rel_tol=1e-6):
                t.n["lost"] += 1
                t.notes.append(f"{where}: {act[1]} = {last['value']}, sent {act[2]}")
        elif n > 1:
            t.n["duplicated"] += n - 1
            t.notes.append(f"{where}: {op} on {addr}: {act} executed {n} times")
        if act[0] == "mission":
            rec = [r for r in mine if r["kind"] == "mission"][-1]
            if not mission_ok(rec, act[1]):
                t.n["lost"] += 1
                t.notes.append(f"{where}: {op} on {addr}: stored mission {rec['items']}")
        if act[0] == "command":
            rec = [r for r in mine if action_of(r) == key][-1]
            if rec.get("result", 0) != 0:
                t.n["lost"] += 1
                t.notes.append(f"{where}: {op} on {addr} exit 0 but refused: {rec}")
    if counts:
        t.n["unexpected"] += sum(counts.values())
        t.notes.append(f"{where}: {op} on {addr} also executed {dict(counts)}")
    if op == "status":
        m = re.search(r": mode (\w+),", out)
        mode = truth.state[addr]["mode"]
        if m and m.group(1) != FROM_PLANE.get(mode).name.lower():
            t.n["status_wrong"] += 1
            t.notes.append(f"{where}: status on {addr} says {m.group(1)}, vehicle mode {mode}")


def operations(faults: list[str], seed: int, scale: float, work: Path) -> tuple[Tally, float]:
    truth_path = work / f"truth-ops-{seed}.jsonl"
    truth_path.unlink(missing_ok=True)
    proc, port = start_sim([*faults, "--seed", str(seed), "--time-scale", str(scale)], truth_path)
    truth = Truth(truth_path)
    t, t0 = Tally(), time.monotonic()
    logs = work / "logs"
    files = {"plan": str(work / "plan.txt"), "down": str(work / "down.txt")}
    Path(files["plan"]).write_text(PLAN)
    try:
        for argv0, status, said in STEPS:
            argv = tuple(a.format(**files) for a in argv0)
            for addr in (1, 2):
                armed = truth.state[addr]["armed"]
                tries = 60 if said == "airborne" and armed else 1
                for k in range(tries):
                    recs = truth.new()  # the autopilot's own changes meanwhile
                    armed = truth.state[addr]["armed"]
                    code, out = gcs_uav(port, logs, "--addr", str(addr), *argv)
                    recs += settle(truth)
                    done = said in out or k == tries - 1
                    if done or any(r["kind"] in MUTATING for r in recs):
                        where = f"seed {seed} step {argv[0]}"
                        try:
                            judge(t, argv, addr, code, out, status, said, recs, armed, truth,
                                  where)  # fmt: skip
                        except Exception as exc:  # noqa: BLE001 - a bench bug, not a result
                            t.notes.append(f"{where}: JUDGE FAILED {exc!r} on {recs} / {out}")
                    if done:
                        break
                    time.sleep(0.2)
    finally:
        stop_sim(proc)
    return t, time.monotonic() - t0


def follow(faults: list[str], seed: int, scale: float, seconds: float, work: Path) -> dict:
    truth_path = work / f"truth-follow-{seed}.jsonl"
    truth_path.unlink(missing_ok=True)
    proc, port = start_sim([*faults, "--seed", str(seed), "--time-scale", str(scale)], truth_path)
    t0 = time.monotonic()
    try:
        code, out = gcs_uav(port, work / "logs", "follow", "--leader", "1", "--follower", "2",
                            "--duration", str(seconds), "--comm-timeout", "120")  # fmt: skip
        time.sleep(0.15)
    finally:
        stop_sim(proc)
    recs = Truth(truth_path).new()
    m = re.search(r"waypoints acknowledged: (\d+) of (\d+)", out)
    acked, sent = map(int, m.groups()) if m else (-1, -1)
    cmds = [r for r in recs if r["kind"] == "command"]
    repos = [r for r in cmds if r["command"] == C.MAV_CMD_DO_REPOSITION]
    twice, last = 0, {}
    for r in cmds:
        key = (r["command"], tuple(r["params"]))
        if last.get(r["sys"]) == key and r["command"] != C.MAV_CMD_DO_REPOSITION:
            twice += 1
        last[r["sys"]] = key
    sep = re.search(r"minimum separation: ([\d.]+) m", out)
    return {
        "code": code,
        "acked": acked,
        "sent": sent,
        "executed": sum(1 for r in repos if r["sys"] == 2),
        "on_leader": sum(1 for r in repos if r["sys"] == 1),
        "twice": twice,
        "sep": float(sep.group(1)) if sep else math.nan,
        "wall": time.monotonic() - t0,
        "last": "" if code == 0 else (out.strip().splitlines() or [""])[-1][:100],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="faulty seeds 1..N (default 20)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--time-scale", type=float, default=5.0, help="gcs sim --time-scale (5)")
    ap.add_argument(
        "--follow-seconds", type=float, default=20.0, help="follow --duration, station s (20)"
    )
    ap.add_argument("--no-follow", action="store_true", help="skip the follow runs")
    ap.add_argument("--only-faults", action="store_true", help="skip the no-fault pass")
    ap.add_argument("--only-clean", action="store_true", help="only the no-fault pass")
    ap.add_argument("--loss", default="0.3")
    ap.add_argument("--duplicate", default="0.05")
    ap.add_argument("--corrupt", default="0.01")
    args = ap.parse_args()
    faulty = ["--loss", args.loss, "--duplicate", args.duplicate, "--corrupt", args.corrupt]
    passes = [] if args.only_faults else [("none", [], 0)]
    if not args.only_clean:
        passes += [("faults", faulty, s)
                   for s in range(args.first_seed, args.first_seed + args.seeds)]  # fmt: skip
    head = ("pass", "seed", "ops", "exit0", "refused", "failed", "lost", "dup", "misaddr",
            "unexp", "exec!0", "undone", "p-reset", "cached", "st-wrong", "bad-exit",
            "why-lost", "said-else", "wall s")  # fmt: skip
    fhead = ("follow", "exit", "acked/sent", "executed", "on leader", "twice", "min sep", "s")
    print(f"faults: loss {args.loss}, duplicate {args.duplicate}, corrupt {args.corrupt}; "
          f"time scale {args.time_scale}", flush=True)  # fmt: skip
    print(" ".join(f"{h:>8}" for h in head) + "   | " + " ".join(f"{h:>10}" for h in fhead))
    totals = {"none": Tally(), "faults": Tally()}
    fol_tot = {"none": [], "faults": []}
    with tempfile.TemporaryDirectory(prefix="bench-mav-station-") as tmp:
        work = Path(tmp)
        for name, faults, seed in passes:
            t, wall = operations(faults, seed, args.time_scale, work)
            totals[name].add(t)
            n = t.n
            row = [name, seed, n["ops"], n["exit0"], n["refused_as_expected"], n["failed"],
                   n["lost"], n["duplicated"], n["misaddressed"], n["unexpected"],
                   n["executed_not_exit0"], n["undone"], n["param_resets"], n["cached"],
                   n["status_wrong"], n["wrong_status"], n["reason_lost"], n["said_else"],
                   f"{wall:.0f}"]  # fmt: skip
            line = " ".join(f"{v:>8}" for v in row)
            if not args.no_follow:
                f = follow(faults, seed, args.time_scale, args.follow_seconds, work)
                fol_tot[name].append(f)
                line += "   | " + " ".join(f"{v:>10}" for v in (
                    "", f["code"], f"{f['acked']}/{f['sent']}", f["executed"], f["on_leader"],
                    f["twice"], f"{f['sep']:.1f}", f"{f['wall']:.0f}"))  # fmt: skip
                if f["last"]:
                    line += f"  ({f['last']})"
            print(line, flush=True)
            for note in t.notes:
                print("    " + note, flush=True)
    for name, t in totals.items():
        if not t.n["ops"]:
            continue
        print(f"\ntotal {name}: " + ", ".join(f"{k} {v}" for k, v in t.n.items()))
        for reason, count in t.reasons.most_common():
            print(f"  {count:4d}  {reason}")
        fs = fol_tot[name]
        if fs:
            ok = sum(f["code"] == 0 for f in fs)
            print(
                f"  follow: exit 0 {ok}/{len(fs)}; repositions executed on the follower "
                f"{sum(f['executed'] for f in fs)}, acknowledged {sum(f['acked'] for f in fs)}, "
                f"sent {sum(f['sent'] for f in fs)}; on the leader "
                f"{sum(f['on_leader'] for f in fs)}; repeated {sum(f['twice'] for f in fs)}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
