"""CPU and memory of the real console (`gcs`) in a real terminal (tmux), with the example
experiment running and the two simulated aircraft polled.

    python bench/bench_console.py [--seconds 60] [--size 80x24] [--tab experiments|uav]
                                  [--every 5] [--gcs PATH] [--hogs N] [--folder DIR]
                                  [--follow]

Starts `gcs` in a detached tmux session of the given size in a temporary folder, presses F5
(start the loaded experiment) and the tab key, then samples the process's CPU time and RSS
from /proc every `--every` seconds. Prints each sample, the mean CPU in % of one core, RSS at
the start and end, and the machine's load average (the machine may be shared: compare runs
made together, not with figures from another day). The experiment restarts when it ends so
that a soak keeps one running. `--hogs N` runs N busy loops beside it (a loaded machine);
at the end the lost-link events the station wrote (`events.log` under the logs folder, kept
in `--folder` when given) are counted: on the embedded simulator every one is false.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICKS = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")
TAB_KEYS = {"experiments": "F1", "editor": "F2", "uav": "F3", "logs": "F4"}


def tmux(*args: str) -> str:
    return subprocess.run(["tmux", *args], check=True, capture_output=True, text=True).stdout


def cpu_rss(pid: int) -> tuple[float, float]:
    """(CPU seconds, RSS MB) of one process."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICKS
    rss = int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 1e6
    return cpu, rss


def console_pid(pane_pid: int) -> int:
    """The python process running gcs below the tmux pane's shell."""
    for _ in range(100):
        out = subprocess.run(
            ["pgrep", "-P", str(pane_pid)], capture_output=True, text=True
        ).stdout.split()
        if out:
            return int(out[0])
        time.sleep(0.1)
    raise RuntimeError("gcs did not start in tmux")


def screen(session: str) -> str:
    return tmux("capture-pane", "-t", session, "-p")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--size", default="80x24")
    ap.add_argument("--tab", default="experiments", choices=sorted(TAB_KEYS))
    ap.add_argument("--every", type=float, default=5.0, help="seconds between samples")
    ap.add_argument("--gcs", default=str(Path(sys.executable).with_name("gcs")))
    ap.add_argument("--hogs", type=int, default=0, help="busy loops to run beside it")
    ap.add_argument("--folder", help="working folder to keep (default: a temporary one)")
    ap.add_argument(
        "--follow",
        action="store_true",
        help="aircraft start airborne and aircraft 2 follows aircraft 1 (a command a second)",
    )
    args = ap.parse_args()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.hogs)]
    try:
        return soak(args)
    finally:
        for hog in hogs:
            hog.kill()


def run_ended(folder: Path) -> bool:
    """Whether the newest experiment run's metadata says it has ended (the runner writes
    `actual_duration_s` only then; a UAV session's folder has no such key). Read from the
    files, not the screen: the status line is on the Experiments tab only."""
    for path in sorted(folder.glob("logs/*/metadata.json"), reverse=True):
        try:
            meta = json.loads(path.read_text())
        except (OSError, ValueError):
            return False  # being written
        if "actual_duration_s" in meta:
            return meta["actual_duration_s"] is not None
    return False


def restart(session: str, tab_key: str) -> None:
    """Start the loaded experiment again from its own tab (F5 acts there), then go back."""
    for key in ("F1", "F5", tab_key):
        tmux("send-keys", "-t", session, key)
        time.sleep(0.5)


def enable_follower(session: str) -> None:
    """Follow from the command palette, as an operator would, and confirm."""
    for keys in (["F3"], ["C-p"], ["-l", "Enable follower"], ["Enter"], ["y"]):
        tmux("send-keys", "-t", session, *keys)
        time.sleep(1.0)
    end = time.monotonic() + 30
    while "follower 2 on leader 1" not in screen(session):
        if time.monotonic() > end:
            raise RuntimeError("follower mode did not start:\n" + screen(session))
        time.sleep(0.5)


def lost_link_events(folder: Path) -> list[str]:
    lines = []
    for path in sorted(folder.rglob("events.log")):
        lines += [line for line in path.read_text().splitlines() if "link lost" in line]
    return lines


def soak(args: argparse.Namespace) -> int:
    if shutil.which("tmux") is None:
        print("tmux is needed", file=sys.stderr)
        return 2
    width, height = args.size.split("x")
    session = f"bench-console-{os.getpid()}"
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.folder or scratch
        Path(tmp).mkdir(parents=True, exist_ok=True)
        command = [args.gcs]
        if args.follow:
            command = [args.gcs, "tui", "--uav-link", "'sim://?state=airborne&clock=wall'"]
        tmux("new-session", "-d", "-s", session, "-x", width, "-y", height, "-c", tmp,
             " ".join(command))  # fmt: skip
        try:
            pane = int(tmux("display-message", "-p", "-t", session, "#{pane_pid}").strip())
            pid = pane if Path(f"/proc/{pane}/cmdline").read_bytes().find(b"gcs") >= 0 else 0
            pid = pid or console_pid(pane)
            end = time.monotonic() + 60
            while "F5" not in screen(session) and time.monotonic() < end:
                time.sleep(0.5)
            tmux("send-keys", "-t", session, "F5")
            time.sleep(1.0)
            if args.follow:
                enable_follower(session)
            tmux("send-keys", "-t", session, TAB_KEYS[args.tab])
            time.sleep(2.0)
            cpu0, rss0 = cpu_rss(pid)
            t0 = time.monotonic()
            last_cpu, last_t = cpu0, t0
            runs = 1
            print(f"  t s   CPU %   RSS MB   load  (gcs pid {pid}, {args.size}, {args.tab} tab)")
            while time.monotonic() - t0 < args.seconds:
                time.sleep(args.every)
                cpu, rss = cpu_rss(pid)
                now = time.monotonic()
                load = os.getloadavg()[0]
                pct = 100 * (cpu - last_cpu) / (now - last_t)
                print(f"{now - t0:5.0f} {pct:7.1f} {rss:8.1f} {load:6.2f}", flush=True)
                last_cpu, last_t = cpu, now
                if run_ended(Path(tmp)):  # keep an experiment running
                    runs += 1
                    restart(session, TAB_KEYS[args.tab])
            wall = time.monotonic() - t0
            mean = 100 * (cpu - cpu0) / wall
            print(
                f"mean CPU {mean:.1f} % of one core over {wall:.0f} s; RSS {rss0:.1f} -> "
                f"{rss:.1f} MB; load average {os.getloadavg()} on {os.cpu_count()} cores; "
                f"{runs} runs started"
            )
            print(screen(session))
        finally:
            lost = lost_link_events(Path(tmp))
            print(f"lost-link events in events.log: {len(lost)}", *lost[:10], sep="\n  ")
            subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
