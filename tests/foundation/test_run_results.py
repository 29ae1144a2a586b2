"""What a run reports about itself: lost robot links, early stops, its actual duration."""

from __future__ import annotations

import json

import numpy as np

from gcs.experiment.edf import example_path, read_edf
from gcs.logbook import read_log
from gcs.runner import RunConfig, run_experiment


class FakeLink:
    """A robot on a link that is healthy except for the polls in `down` (0-based)."""

    def __init__(self, down: range):
        self.down, self.polls = down, 0
        self.commands: list[tuple[float, float]] = []
        self.closed = False
        self.url = "fake://robot"

    def open(self, initial_pose):
        self._pose = tuple(initial_pose)

    def command(self, v, omega):
        self.commands.append((v, omega))

    def pose(self):
        return self._pose

    def velocity(self):
        return (0.0, 0.0)

    def healthy(self):
        self.polls += 1
        return self.polls - 1 not in self.down

    def close(self):
        self.closed = True


def _run(tmp_path, link: FakeLink, duration: float, **kwargs):
    config = RunConfig(
        read_edf(example_path("chapter2")),
        duration=duration,
        logs_dir=tmp_path,
        links={2: "fake://robot"},
        link_factory=lambda url: link,
        **kwargs,
    )
    return run_experiment(config)


def test_a_lost_link_gives_nan_rows_and_is_recorded(tmp_path):
    link = FakeLink(down=range(3, 7))
    result = _run(tmp_path, link, 1.0)
    assert result.link_events == [(0.3, 2, "lost"), (0.7, 2, "regained")]
    assert not result.stopped_early and result.stop_reason == ""
    log = read_log(result.run_dir / "robot2.txt")
    lost = (log["t"] >= 0.3 - 1e-9) & (log["t"] < 0.7 - 1e-9)
    assert lost.sum() == 4
    assert np.isnan(log["x"][lost]).all() and np.isnan(log["theta"][lost]).all()
    assert np.isfinite(log["x"][~lost]).all()
    np.testing.assert_array_equal(log["link"], np.where(lost, 0.0, 1.0))
    np.testing.assert_array_equal(read_log(result.run_dir / "robot1.txt")["link"], 1.0)
    meta = json.loads((result.run_dir / "metadata.json").read_text())
    assert meta["link_events"] == [[0.3, 2, "lost"], [0.7, 2, "regained"]]
    assert meta["stopped_early"] is False and meta["actual_duration_s"] == 1.0


def test_ctrl_c_stops_robots_and_records_the_early_stop(tmp_path):
    link = FakeLink(down=range(0))
    ticks = []

    def interrupt(snapshot):
        ticks.append(snapshot.t)
        if len(ticks) == 5:
            raise KeyboardInterrupt

    result = _run(tmp_path, link, 10.0, on_tick=interrupt)
    assert result.stopped_early and result.stop_reason == "interrupted by SIGINT"
    assert result.signal == 2
    assert link.commands[-1] == (0.0, 0.0) and link.closed
    meta = json.loads((result.run_dir / "metadata.json").read_text())
    assert meta["stopped_early"] is True and meta["stop_reason"] == "interrupted by SIGINT"
    assert meta["actual_duration_s"] == 0.4  # four whole ticks before the interrupt
    for path in result.run_dir.glob("*.txt"):
        assert path.read_bytes().endswith(b"\n")
        assert len(np.loadtxt(path, comments="%", ndmin=2)) == 5  # the interrupted tick too
