"""Soak: false lost-link alarms with two aircraft polled on the wall clock under CPU load.

The console's set-up: the in-process simulator on the wall clock (``sim://?clock=wall``), two
aircraft polled at 2 Hz with telemetry logs, beside it a GIL-heavy thread standing in for the
UI and the experiment (pure-Python work in 50 ms bursts, 10 per second) and `--hogs` CPU hog
processes. `--heap N` also keeps N small objects alive (a console whose memory grew, as in
issue 12 item 16) and runs a full garbage collection every `--gc-every` s: a whole-process
pause (every thread, the in-process simulator too) of about a second for 2 million objects,
the suspected cause of the console's 1.3-1.7 s gaps. No fault is injected, so every lost-link
event is false. Counted:

- ``station``: lost-link events of the station (`UavStation.link_state`, the one definition);
- ``age rule``: what the old rule would have said (no telemetry for 2 poll periods + one poll
  timeout = 1.25 s), sampled every 20 ms;
- the longest telemetry gap per aircraft.

    python bench/bench_uav_soak.py [--minutes 30] [--hogs 2] [--link URL]

Only counts from one run compare with each other (the machine is shared).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.uav.station import UavStation  # noqa: E402


def hog(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10000))


def ui_load(stop: threading.Event) -> None:
    """Pure-Python bursts holding the interpreter like a render pass or a controller tick."""
    while not stop.is_set():
        t_end = time.perf_counter() + 0.05
        while time.perf_counter() < t_end:
            sum(i * i for i in range(2000))
        stop.wait(0.05)


def gc_pauses(stop: threading.Event, heap: int, every: float, pauses: list) -> None:
    import gc

    keep = [[i] for i in range(heap)]  # tracked containers, like a grown console
    while not stop.wait(every):
        t0 = time.perf_counter()
        gc.collect()
        pauses.append(time.perf_counter() - t0)
    del keep


def soak(link: str, seconds: float, hogs: int, heap: int = 0, gc_every: float = 10.0) -> dict:
    stop_p = multiprocessing.Event()
    procs = [multiprocessing.Process(target=hog, args=(stop_p,), daemon=True) for _ in range(hogs)]
    for p in procs:
        p.start()
    stop = threading.Event()
    ui = threading.Thread(target=ui_load, args=(stop,), daemon=True)
    pauses: list[float] = []
    if heap:
        threading.Thread(target=gc_pauses, args=(stop, heap, gc_every, pauses), daemon=True).start()
    with tempfile.TemporaryDirectory() as logs:
        st = UavStation(link, logs_dir=logs)
        for a in (1, 2):
            st.start_telemetry_log(a)
        ui.start()
        old_rule = {1: 0, 2: 0}
        lost_now = {1: False, 2: False}
        gaps = {1: 0.0, 2: 0.0}
        limit = 2 * st.client.poll_period + st.client.poll_timeout
        t_end = time.monotonic() + seconds
        time.sleep(2.0)  # first telemetry
        while time.monotonic() < t_end:
            now = st.now()
            for a in (1, 2):
                age = st.client.link_health(a).age(now)
                gaps[a] = max(gaps[a], age)
                lost = age > limit
                if lost and not lost_now[a]:
                    old_rule[a] += 1
                lost_now[a] = lost
            time.sleep(0.02)
        lost_events = [e for e in st.events if e.kind == "link" and e.alert]
        lines = {a: st.loggers[a].lines for a in (1, 2)}
        stop.set()
        st.close()
    stop_p.set()
    for p in procs:
        p.join(2)
    return {
        "station": len(lost_events),
        "age rule": sum(old_rule.values()),
        "gap": gaps,
        "lines/s": {a: n / seconds for a, n in lines.items()},
        "pauses": pauses,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="soak length (default: 30)")
    ap.add_argument("--hogs", type=int, default=2, help="CPU hog processes (default: 2)")
    ap.add_argument(
        "--link",
        default="sim://?aircraft=2&state=airborne&clock=wall",
        help="link (default: the in-process simulator on the wall clock)",
    )
    ap.add_argument("--heap", type=int, default=0, help="objects kept alive (default: 0)")
    ap.add_argument("--gc-every", type=float, default=10.0, help="s between full collections")
    args = ap.parse_args()
    r = soak(args.link, args.minutes * 60, args.hogs, args.heap, args.gc_every)
    if r["pauses"]:
        p = r["pauses"]
        print(f"{len(p)} full collections, pause {min(p):.2f}-{max(p):.2f} s")
    print(
        f"{args.minutes:g} min, {args.hogs} hogs: false lost-link events: station "
        f"{r['station']}, old age rule {r['age rule']}; longest telemetry gap "
        f"{r['gap'][1]:.2f} s / {r['gap'][2]:.2f} s; log lines/s "
        f"{r['lines/s'][1]:.2f} / {r['lines/s'][2]:.2f}"
    )


if __name__ == "__main__":
    main()
