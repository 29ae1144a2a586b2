"""The console runs an experiment as agent processes and shows them like robots."""

from __future__ import annotations

import numpy as np

from gcs.tui.app import build_app
from tests.tui.conftest import wait_for


async def test_console_shows_the_agents_of_a_distributed_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    app = build_app(logs_dir=tmp_path / "logs", uav_link=None, duration=3.0, distributed=True)
    app.gcs.distributed_options = {"endpoint": "tcp/127.0.0.1:28461", "sim_port": 28231}
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f5")
        service = app.gcs.experiments
        assert await wait_for(pilot, lambda: service.latest()[1] is not None, timeout=120)
        snap = service.latest()[1]
        moving = np.isfinite(snap.pose[:4]).all()  # robots 1-4 run in chapter2
        assert moving, snap.pose
        assert await wait_for(pilot, lambda: not service.running, timeout=60)
        assert service.error is None
        assert not service.result.stopped_early
        events = [e.text for e in service.events.since(0)]
        assert any("distributed over Zenoh" in text for text in events)
        assert any(text.startswith("finished after 30 ticks") for text in events), events
