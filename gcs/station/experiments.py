"""Starting, watching and stopping experiment runs from the console (or any client).

A run executes in its own thread; displays read `latest()` (the newest tick snapshot) at their
own rate, so the run never waits for a screen.
"""

from __future__ import annotations

import threading
from dataclasses import replace

from gcs.runner import RunConfig, Runner, RunResult, StopRequest, TickSnapshot
from gcs.station.events import EventLog


class ExperimentService:
    def __init__(self, events: EventLog | None = None):
        self.events = events or EventLog()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = StopRequest()
        self._latest: TickSnapshot | None = None
        self._version = 0
        self.result: RunResult | None = None
        self.error: str | None = None
        self.config: RunConfig | None = None
        self._lost: set[int] = set()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, config: RunConfig) -> None:
        """Start a run in the background (real time by default for a live display)."""
        if self.running:
            raise RuntimeError("an experiment is already running; stop it first")
        self._stop = StopRequest()
        self.config = replace(config, on_tick=self._on_tick, stop=self._stop)
        runner = Runner(self.config)  # validates before the thread starts
        self.result, self.error, self._latest, self._lost = None, None, None, set()
        self.events.add(
            "experiment",
            f"started {config.experiment.name} on path {config.path}"
            f" ({'real time' if runner.realtime else 'lock-step'})",
        )
        self._thread = threading.Thread(
            target=self._run, args=(runner,), daemon=True, name="experiment"
        )
        self._thread.start()

    def _run(self, runner: Runner) -> None:
        try:
            self.result = runner.run()
            how = "stopped" if self.result.stopped_early else "finished"
            self.events.add(
                "experiment",
                f"{how} after {self.result.sim_time:.1f} s; logs in {self.result.run_dir}",
            )
        except Exception as exc:  # reported to the operator, never swallowed silently
            self.error = f"{type(exc).__name__}: {exc}"
            self.events.add("experiment", f"failed: {self.error}", "error")

    def start_distributed(self, config) -> None:
        """Start a distributed run (a `gcs.agents.station.DistributedConfig`) in the
        background: the agents show like robots, a silent agent like a lost link."""
        from gcs.agents.station import DistributedRun

        if self.running:
            raise RuntimeError("an experiment is already running; stop it first")
        self._stop = StopRequest()
        config.on_tick = self._on_tick
        run = DistributedRun(config)
        self.result, self.error, self._latest, self._lost = None, None, None, set()
        self.config = None
        self.events.add(
            "experiment",
            f"started {config.experiment.name} distributed over Zenoh at {config.endpoint} "
            f"(run {run.run_name})",
        )
        self._thread = threading.Thread(
            target=self._run_distributed, args=(run,), daemon=True, name="experiment"
        )
        self._thread.start()

    def _run_distributed(self, run) -> None:
        try:
            result = run.run(self._stop)
            self.result = result
            how = "stopped" if result.stopped else "finished"
            self.events.add(
                "experiment", f"{how} after {result.ticks} ticks; logs in {result.run_dir}"
            )
        except Exception as exc:  # reported to the operator, never swallowed silently
            self.error = f"{type(exc).__name__}: {exc}"
            self.events.add("experiment", f"failed: {self.error}", "error")

    def _on_tick(self, snapshot: TickSnapshot) -> None:
        lost = set(snapshot.lost_links)
        for robot in sorted(lost - self._lost):
            self.events.add("robot", f"robot {robot}: link lost", "error")
        for robot in sorted(self._lost - lost):
            self.events.add("robot", f"robot {robot}: link back")
        self._lost = lost
        with self._lock:
            self._latest = snapshot
            self._version += 1

    def latest(self) -> tuple[int, TickSnapshot | None]:
        """(version, newest snapshot); the version grows by one per tick."""
        with self._lock:
            return self._version, self._latest

    def stop(self, timeout: float = 5.0, reason: str = "") -> None:
        """Stop the run; `reason` (e.g. "interrupted by SIGTERM") goes in its metadata
        instead of "stopped by the operator"."""
        self._stop.request(reason)
        if self._thread is not None:
            self._thread.join(timeout)

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the run to end; True if it has."""
        if self._thread is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()
