"""The follower's closest approach over MAVLink and over the CommBox: the station's figure
against the simulator's true one.

`gcs uav follow` reports "minimum separation" as the station sees it: the distance its
follower law computes once a second from polled telemetry (the leader extrapolated to now).
This runs the same follow in process on lock-step `mavlink+sim://` and `sim://`
(`?aircraft=2&state=airborne&seed=S`: both aircraft loitering 20 m apart, as the tests start
them) through `gcs.uav.follow.start_formation`, and samples the true distance between the two
simulated aircraft every 0.1 s as well.

    python bench/bench_follower_separation.py [--seeds 4] [--seconds 120]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.follower import FollowerParams  # noqa: E402
from gcs.uav.follow import start_formation  # noqa: E402
from gcs.uav.station import UavStation  # noqa: E402


def fly(link: str, seconds: float, logs: str, settle: float) -> tuple[float, ...]:
    """(station's minimum separation, true minimum, when (s after enabling), true minimum
    after `settle` s, RMS error)."""
    st = UavStation(link, logs_dir=logs)
    w = st.world
    if hasattr(w, "vehicles"):
        acs = {i: v.ap.aircraft for i, v in w.vehicles.items()}
    else:
        acs = {i: a.aircraft for i, a in w.autopilots.items()}
    try:
        r, fm = start_formation(st, 1, 2, FollowerParams(behind=30, right=-20, above=10))
        assert r.ok, r.message
        t0, dmin, tmin, late = st.now(), math.inf, 0.0, math.inf
        while st.now() - t0 < seconds:
            st.run_for(0.1)
            d = math.hypot(acs[1].n - acs[2].n, acs[1].e - acs[2].e)
            if d < dmin:
                dmin, tmin = d, st.now() - t0
            if st.now() - t0 >= settle:
                late = min(late, d)
        fm.disable()
        errs = fm.errors
        rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else math.nan
        est = fm.min_separation
        fm.close()
    finally:
        st.close()
    return est, dmin, tmin, late, rms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--settle", type=float, default=20.0, help="s before the late minimum (20)")
    args = ap.parse_args()
    print(f"{args.seconds:.0f} s runs; station's minimum / true minimum (at s) / true minimum "
          f"after {args.settle:.0f} s / RMS error, m")  # fmt: skip
    print(f"{'seed':>4}  {'MAVLink':>38}  {'CommBox':>38}")
    with tempfile.TemporaryDirectory() as logs:
        for seed in range(1, args.seeds + 1):
            cells = []
            for scheme in ("mavlink+sim", "sim"):
                link = f"{scheme}://?aircraft=2&state=airborne&seed={seed}"
                est, true, when, late, rms = fly(link, args.seconds, logs, args.settle)
                cells.append(f"{est:5.1f} / {true:5.1f} ({when:4.1f} s) / {late:5.1f} / {rms:4.1f}")
            print(f"{seed:>4}  {cells[0]:>38}  {cells[1]:>38}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
