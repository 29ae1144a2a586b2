"""The mission protocol over `gcs sim --mavlink-port`, at no loss and at 10 % loss."""

from __future__ import annotations

import time

from drivers.mavlink.client import ITEM_TIMEOUT, MISSION_TIMEOUT, open_client
from drivers.mavlink.mission import home_item, waypoint

LAT, LON = 40.2338, -111.6585


def fifty_waypoints():
    items = [home_item(LAT, LON, 1400.0)]
    return items + [
        waypoint(k, LAT + 0.0007 * k, LON + 0.0011 * (k % 7), 50.0 + k, param2=k % 3)
        for k in range(1, 51)
    ]


def round_trip(url: str, items) -> tuple[float, list]:
    client = open_client(url)
    try:
        deadline = time.monotonic() + 10
        while 1 not in client.systems() and time.monotonic() < deadline:
            time.sleep(0.02)
        t0 = time.monotonic()
        up = client.upload_mission(1, items)
        assert up.wait(120) and up.ok, up.reason
        down = client.download_mission(1)
        assert down.wait(120) and down.ok, down.reason
        return time.monotonic() - t0, down.result
    finally:
        client.close()


def stop_and_wait_bound(loss: float, n_items: int, t_lossless: float) -> float:
    """Expected time of a stop-and-wait round trip: the lossless time plus, for each exchange,
    the expected number of timeouts ((1 - q) / q, q = (1 - loss)^2 both ways) times its timeout:
    MISSION_COUNT, the final MISSION_ACK and MISSION_REQUEST_LIST at 1.5 s, the item exchanges
    of both directions at 0.25 s (the MAVLink specification's timeouts)."""
    q = (1 - loss) ** 2
    timeouts = 3 * MISSION_TIMEOUT + 2 * n_items * ITEM_TIMEOUT
    return t_lossless + (1 - q) / q * timeouts


def test_fifty_waypoints_round_trip_at_ten_percent_loss(gcs_sim, capsys):
    items = fifty_waypoints()
    t_clean, clean = round_trip(gcs_sim(), items)
    t_lossy, lossy = round_trip(gcs_sim("--loss", "0.1", "--seed", "4"), items)
    assert clean[1:] == items[1:]
    assert lossy[1:] == items[1:]  # item 0 is the autopilot's home, as in ArduPilot
    bound = stop_and_wait_bound(0.1, len(items), t_clean)
    with capsys.disabled():
        print(f"\n51-item round trip: {t_clean:.2f} s clean, {t_lossy:.2f} s at 10 % loss; "
              f"stop-and-wait bound {bound:.2f} s")  # fmt: skip
    assert t_lossy < 2 * bound
