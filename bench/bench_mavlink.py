"""Benchmark: a 51-item MAVLink mission (home + 50 waypoints) round trip vs loss.

Lock-step `mavlink+sim://` (the client pumped every `--step` s of simulated time), polling
off, seeded faults in both directions. The stop-and-wait bound is the expected time of the same
exchanges with the MAVLink specification's timeouts: each exchange is lost with probability
1 - (1 - loss)^2 and costs its timeout then (1.5 s for MISSION_COUNT, the final ACK and
MISSION_REQUEST_LIST, 0.25 s for each item exchange).

    python bench/bench_mavlink.py [--seeds 5] [--step 0.002]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from drivers.mavlink.client import ITEM_TIMEOUT, MISSION_TIMEOUT, MavlinkClient  # noqa: E402
from drivers.mavlink.mission import home_item, waypoint  # noqa: E402
from sim.mavlink.link import open_mavlink_sim  # noqa: E402


def round_trip(loss: float, seed: int, step: float) -> tuple[bool, float]:
    world, transport, _ = open_mavlink_sim(f"mavlink+sim://?aircraft=1&loss={loss}&seed={seed}")
    client = MavlinkClient(transport, clock=lambda: world.t)
    lat, lon, _ = world.position(1)
    items = [home_item(lat, lon, 1400.0)]
    items += [waypoint(k, lat + 0.0007 * k, lon + 0.0011 * (k % 7), 50.0 + k) for k in range(1, 51)]
    t0 = world.t
    ok = True
    for op in (client.upload_mission(1, items), client.download_mission(1)):
        while not op.done:
            world.advance(world.t + step)
            client.service()
        ok = ok and op.ok and (op.result is None or op.result[1:] == items[1:])
    return ok, world.t - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--step", type=float, default=0.002)
    args = ap.parse_args()
    print("loss  ok    mean s  max s   bound s")
    for loss in (0.0, 0.1, 0.2, 0.3):
        runs = [round_trip(loss, seed, args.step) for seed in range(args.seeds)]
        times = [t for _, t in runs]
        q = (1 - loss) ** 2
        clean = round_trip(0.0, 0, args.step)[1]
        bound = clean + (1 - q) / q * (3 * MISSION_TIMEOUT + 2 * 51 * ITEM_TIMEOUT)
        ok = sum(o for o, _ in runs)
        print(f"{loss:4.1f}  {ok}/{len(runs)}  {statistics.mean(times):6.2f}  {max(times):6.2f}"
              f"  {bound:6.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
