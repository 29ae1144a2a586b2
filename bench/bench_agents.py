"""Distributed agents over Zenoh on this machine: accuracy, timing and missed ticks.

    python bench/bench_agents.py chapter2 [--duration 90]   # distributed vs in-process
    python bench/bench_agents.py ring --robots 16 [--duration 300]

`chapter2` runs `gcs run chapter2 --distributed --path circle` and the in-process wall-clock
run of the same file (`--realtime`), and reports for each the final error of every
follower's virtual-centre estimate and of every robot's hand point to its target, and the
RMS difference of the two runs' trajectories. `ring` runs N agents on a ring (robot 1 the
leader, code 3; the others code 1) and reports missed ticks, message latency and how late
agents publish after each tick's start (p50/p99). Both start `gcs sim` and the agents as
local processes; results go to bench/results/ (ignored by git) and stdout.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from gcs.logbook import read_log, read_metadata

GCS = [sys.executable, "-m", "gcs"]


def ring_edf(n: int) -> str:
    a = np.zeros((n, n), dtype=int)
    for i in range(n):
        a[i, (i - 1) % n] = a[i, (i + 1) % n] = 1
    codes = [3] + [1] * (n - 1)
    text = []
    for s in range(1, 10):
        text.append(f"CM{s}")
        text += [" ".join(map(str, row)) for row in a]
        text += [f"LA{s}", " ".join(map(str, codes)), f"DF{s}", "0 0 0 0", f"CO{s}", "0 0 0 0 0 0"]
    return "\n".join(text) + "\n"


def run(args: list[str]) -> Path:
    out = subprocess.run([*GCS, "run", *args], capture_output=True, text=True, check=True)
    print(out.stdout, end="")
    return Path(out.stdout.strip().splitlines()[-1])


def final_errors(folder: Path) -> dict[str, float]:
    planner = read_log(folder / "planner.txt")
    vc_err, slot_err = [], []
    for path in sorted(folder.glob("robot*.txt")):
        log = read_log(path)
        last = np.flatnonzero(np.isfinite(log["x"]))
        if not last.size or log["code"][last[-1]] == 0:
            continue
        i = last[-1]
        j = np.argmin(np.abs(planner["t"] - log["t"][i]))
        if log["code"][i] != 3:
            vc_err.append(
                np.hypot(log["vc_x"][i] - planner["vc_x"][j], log["vc_y"][i] - planner["vc_y"][j])
            )
        slot_err.append(np.hypot(log["hx"][i] - log["tx"][i], log["hy"][i] - log["ty"][i]))
    return {"vc_estimate_m": float(max(vc_err)), "slot_m": float(max(slot_err))}


def trajectory_rms(a: Path, b: Path) -> float:
    diffs = []
    for path in sorted(a.glob("robot*.txt")):
        if not (b / path.name).exists():  # a robot that does not run in the other
            continue
        la, lb = read_log(path), read_log(b / path.name)
        n = min(len(la["t"]), len(lb["t"]))
        d = np.hypot(la["x"][:n] - lb["x"][:n], la["y"][:n] - lb["y"][:n])
        diffs.append(d[np.isfinite(d)])
    d = np.concatenate(diffs)
    return float(np.sqrt(np.mean(d * d)))


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("case", choices=("chapter2", "ring"))
    p.add_argument("--duration", type=float)
    p.add_argument("--robots", type=int, default=16)
    p.add_argument("--zenoh-port", type=int, default=27447)
    p.add_argument("--sim-port", type=int, default=18101)
    a = p.parse_args()
    logs = Path(tempfile.mkdtemp(prefix="bench-agents-"))
    net = ["--zenoh", f"tcp/127.0.0.1:{a.zenoh_port}", "--sim-port", str(a.sim_port)]
    result: dict = {"case": a.case}
    if a.case == "chapter2":
        duration = str(a.duration or 90)
        dist = run(["chapter2", "--path", "circle", "--duration", duration, "--distributed",
                    "--logs", str(logs), *net])  # fmt: skip
        local = run(["chapter2", "--path", "circle", "--duration", duration, "--realtime",
                     "--logs", str(logs)])  # fmt: skip
        result["distributed"] = final_errors(dist)
        result["in_process"] = final_errors(local)
        result["trajectory_rms_m"] = trajectory_rms(dist, local)
        result["timing_s"] = read_metadata(dist).get("timing_s")
        result["missing_ticks"] = read_metadata(dist).get("missing_ticks")
    else:
        edf = logs / f"ring{a.robots}.edf"
        edf.write_text(ring_edf(a.robots))
        dist = run([str(edf), "--duration", str(a.duration or 300), "--distributed",
                    "--logs", str(logs), *net])  # fmt: skip
        meta = read_metadata(dist)
        result["robots"] = a.robots
        result["missing_ticks"] = meta.get("missing_ticks")
        result["timing_s"] = meta.get("timing_s")
        stats = np.loadtxt(dist / "links.txt", comments="%", ndmin=2)
        result["delivered_in_time"] = float(stats[:, 3].sum() / stats[:, 2].sum())
    print(json.dumps(result, indent=2))
    out = Path(__file__).parent / "results"
    out.mkdir(exist_ok=True)
    (out / f"agents-{a.case}.json").write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
