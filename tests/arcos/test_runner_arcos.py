"""The chapter 2 example experiment over ARCOS: ``gcs sim --robots 4`` in one process, ``gcs run
chapter2.edf --robot N=tcp://127.0.0.1:PORT`` (every robot on a link) in another, for 8 s of
wall clock (what the robots need to reach their formation slots), against the same run on the
embedded simulator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.arcos.test_tcp_process import ROOT

EDF = ROOT / "gcs" / "experiment" / "examples" / "chapter2.edf"


def load_log(path: Path) -> tuple[list[str], np.ndarray]:
    names: list[str] = []
    for line in path.read_text().splitlines():
        if line.startswith("%"):
            names = line[1:].split()
        else:
            break
    return names, np.loadtxt(path, comments="%", ndmin=2)


def run_gcs(args: list[str], timeout: float) -> str:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    return out.stdout


DURATION = 8.0  # s of wall clock: chapter 2's robots reach their slots within about 6 s
REQUIRED = [
    "t",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "hx",
    "hy",
    "code",
    "stage",
    "team",
    "vc_x",
    "vc_y",
    "vc_theta",
    "tx",
    "ty",
]


@pytest.mark.timeout(120)
def test_chapter2_over_arcos_reaches_the_formation_like_in_process(tmp_path):
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--robots", "4", "--port", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        urls = {}
        for _ in range(4):
            label, url = sim.stdout.readline().strip().split(": ")
            urls[int(label.split()[1])] = url
        links = [a for n, u in sorted(urls.items()) for a in ("--robot", f"{n}={u}")]
        stdout = run_gcs(
            ["run", str(EDF), *links, "--duration", str(DURATION), "--logs", str(tmp_path / "a")],
            timeout=90,
        )
    finally:
        sim.kill()
        sim.wait()
    run_dir = Path(stdout.strip().splitlines()[-1])
    ref_out = run_gcs(
        ["run", str(EDF), "--duration", str(DURATION), "--logs", str(tmp_path / "ref")], timeout=60
    )
    ref_dir = Path(ref_out.strip().splitlines()[-1])
    for n in range(1, 5):
        names, data = load_log(run_dir / f"robot{n}.txt")
        ref_names, ref = load_log(ref_dir / f"robot{n}.txt")
        assert set(REQUIRED) <= set(names) and set(REQUIRED) <= set(ref_names)
        col = {name: k for k, name in enumerate(names)}
        assert len(data) == len(ref)  # one row per 100 ms tick, none lost on the wall clock
        assert np.isfinite(data[:, [col["x"], col["y"], col["theta"]]]).all()
        last = data[-1]
        assert last[col["t"]] >= DURATION - 0.2
        # the formation slot (tx, ty) is for the robot's hand point (hx, hy), 0.15 m ahead of
        # the wheel axis, as in the in-process run
        err = np.hypot(last[col["hx"]] - last[col["tx"]], last[col["hy"]] - last[col["ty"]])
        print(f"robot {n}: {err * 100:.1f} cm from its slot at t = {last[col['t']]:.1f} s")
        assert err < 0.1
