"""The station's side of a distributed run: planner, clock, observer and logbook.

`gcs run EXPERIMENT --distributed` runs the path planner on the wall clock and publishes, each
tick k, the planner's reference (for leaders) and the schedule (stage, leader array, matrix):
the agents tick when the schedule arrives. It records every agent's published message into the
usual run logs (robotN.txt, planner.txt), a row per robot per tick (NaN where nothing came),
the per-link delivery statistics the agents report (links.txt) and when each agent was last
heard (events.log). By default it starts the robots (`gcs sim`) and the agents itself.
"""

from __future__ import annotations

import logging
import shlex
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from drivers.agents.payload import Kind, Payload, PayloadError, decode, encode
from drivers.agents.session import DEFAULT_ENDPOINT, open_session
from gcs import __version__
from gcs.agents import keys
from gcs.agents.agent import Schedule, schedule_payload
from gcs.agents.core import reference_payload
from gcs.experiment.edf import Experiment, format_edf
from gcs.experiment.planner import Planner, PlannerConfig
from gcs.logbook import LogWriter, create_run_folder, write_metadata
from gcs.runner.runner import PLANNER_COLUMNS, ROBOT_COLUMNS, TickSnapshot, enabled_robots
from sim.placement import team_placement

log = logging.getLogger(__name__)

SILENT_AFTER = 1.0
"""Seconds without a message after which the station reports an agent silent."""
COLUMN = {name: i for i, name in enumerate(ROBOT_COLUMNS)}
LOGGED_FIELDS = {
    "pose": ("x", "y", "theta"),
    "velocity": ("v", "omega"),
    "cmd": ("v_cmd", "omega_cmd"),
    "hand": ("hx", "hy"),
    "team": ("team",),
    "vc": ("vc_x", "vc_y", "vc_theta"),
    "target": ("tx", "ty"),
    "xi": ("xi_x", "xi_y"),
    "zeta": ("zeta_x", "zeta_y"),
}
"""Message fields an agent publishes → the robot-log columns they fill (the rest NaN;
`link` is 1 when the agent's message of the tick reached the station)."""
LOG_LAG = 3
"""Ticks the station waits for a tick's messages before it writes that tick's log rows."""
AGENTS_TIMEOUT = 60.0
"""Seconds the station waits for every agent to report its robot placed."""


@dataclass
class DistributedConfig:
    experiment: Experiment
    path: str = "circle"
    duration: float | None = None
    logs_dir: Path = Path("logs")
    name: str = ""
    endpoint: str = DEFAULT_ENDPOINT
    agents: str = "local"
    """'local': start agents here; 'external': wait for agents started by hand."""
    hosts: dict[int, str] = field(default_factory=dict)
    """Robot number → ssh destination (user@host, ssh://user@host:port): start that agent
    over OpenSSH."""
    ssh_command: tuple[str, ...] = ("ssh",)
    """The ssh client and options of the operator's choosing (`GCS_SSH_COMMAND`)."""
    remote_gcs: str = "gcs"
    """How the remote hosts' shell finds `gcs` (`--remote-gcs`), e.g. a venv's bin/gcs."""
    links: dict[int, str] = field(default_factory=dict)
    """Robot number → robot link URL (default: a `gcs sim` ARCOS endpoint started here)."""
    sim_port: int = 8101
    period: float = 0.1
    placement_radius: float = 1.0
    on_event: object = None
    """Called with each event line (str), e.g. to print or show it."""
    on_tick: object = None
    """Called with a `TickSnapshot` of each logged tick (the console shows agents as robots;
    `lost_links` lists the silent agents)."""


@dataclass
class DistributedResult:
    run_dir: Path
    ticks: int
    wall_time: float
    missing: dict[int, int]
    """Robot number → ticks with no message at the station."""
    link_stats: dict[tuple[int, int], tuple[int, int]]
    """(i, j) → (ticks expected, messages received) as agent i reported."""
    timing: dict[str, float | None]
    stopped: bool

    @property
    def stopped_early(self) -> bool:
        """As `RunResult.stopped_early` (the console reads it of any run)."""
        return self.stopped


class DistributedRun:
    def __init__(self, cfg: DistributedConfig):
        self.cfg = cfg
        exp = cfg.experiment
        self.n = exp.n
        self.run_name = keys.check_run(f"r{datetime.now():%Y%m%d%H%M%S}{id(self) % 1000:03d}")
        self.planner = Planner(exp, PlannerConfig(path=cfg.path, period=cfg.period))
        stage_s = self.planner.config.stage_seconds
        self.duration = 9 * stage_s if cfg.duration is None else cfg.duration
        self.robots = [int(r) + 1 for r in np.flatnonzero(enabled_robots(exp, None))]
        """Robot numbers that run (a code other than 0 in some stage), as in process."""
        self.placement = np.full((self.n, 3), np.nan)
        self.placement[np.array(self.robots) - 1] = team_placement(
            len(self.robots), cfg.placement_radius
        )
        self.last_seen = self.placement.copy()
        """Each robot's last pose heard by the station (its placement until then): what the
        schedule gives an agent joining the run under way, whose robot's odometry restarted."""
        self._lock = threading.Lock()
        self._messages: dict[int, dict[int, Payload]] = {}
        """tick k → robot → message."""
        self._status: dict[int, float] = {}
        self._last_heard: dict[int, float] = {}
        self._silent: set[int] = set()
        self._procs: list[subprocess.Popen] = []
        self._names: dict[int, str] = {}
        """Process id → how events name it ("agent 3 on lab@pc3")."""
        self._output: dict[int, tuple[threading.Thread, deque[str]]] = {}
        """Process id → the thread reading an ssh session's output, and the lines it read
        before the robots were placed."""
        self.events: list[str] = []
        self.session = None
        self._start_wall: float | None = None
        self._placed = threading.Event()
        self._output_lock = threading.Lock()
        self._events_lock = threading.Lock()
        self._spawn_failed = False
        self.latency: list[float] = []
        """Seconds from an agent's publishing to the station's receiving, per message."""
        self.lateness: list[float] = []
        """Seconds by which an agent published tick k after the tick's ideal start."""

    # --- what arrives --------------------------------------------------------------------
    def _on_message(self, sample) -> None:
        try:
            p = decode(sample.payload.to_bytes())
        except PayloadError as exc:
            self._event(f"bad payload on {sample.key_expr}: {exc}")
            return
        if p.kind != Kind.MESSAGE or not 1 <= p.robot <= self.n:
            return
        arrived = time.time()
        with self._lock:
            self._messages.setdefault(p.k, {})[p.robot] = p
            self._last_heard[p.robot] = time.monotonic()
            if "wall" in p.fields and self._start_wall is not None and p.k >= 0:
                sent = float(p.fields["wall"])
                self.latency.append(arrived - sent)
                self.lateness.append(sent - (self._start_wall + p.k * self.cfg.period))

    def _on_status(self, sample) -> None:
        try:
            p = decode(sample.payload.to_bytes())
        except PayloadError:
            return
        if p.kind == Kind.STATUS and 1 <= p.robot <= self.n:
            with self._lock:
                self._status[p.robot] = float(p.fields["state"])

    def _event(self, text: str) -> None:
        """Record an event (from the run's thread, Zenoh's, or an ssh session's reader)."""
        with self._events_lock:
            line = f"{time.time():.3f} {text}"
            self.events.append(line)
            if self._events_file is not None:
                self._events_file.write(line + "\n")
                self._events_file.flush()
            if callable(self.cfg.on_event):
                self.cfg.on_event(text)

    _events_file = None

    # --- processes -----------------------------------------------------------------------
    def _link(self, robot: int) -> str:
        """The robot's own link, or its port on the `gcs sim` the station starts (the k-th
        simulated robot on sim_port + k - 1)."""
        if robot in self.cfg.links:
            return self.cfg.links[robot]
        simulated = [r for r in self.robots if r not in self.cfg.links]
        return f"tcp://127.0.0.1:{self.cfg.sim_port + simulated.index(robot)}"

    def agent_command(self, robot: int) -> list[str]:
        return [
            "gcs", "agent", "--run", self.run_name, "--robot", str(robot),
            "--link", self._link(robot), "--zenoh", self.cfg.endpoint,
        ]  # fmt: skip

    def ssh_argv(self, robot: int) -> list[str]:
        """`ssh -o BatchMode=yes -o LogLevel=ERROR -tt HOST -- REMOTE_GCS agent …`: the
        operator's keys and ssh configuration, never a password prompt (options given in
        `ssh_command` come first, so they win); the pseudo-terminal makes the remote sshd hang
        up the agent (SIGHUP: a clean stop) when the session ends, however it ends. The agent's
        arguments are quoted for the remote shell; `remote_gcs` is the operator's, as is."""
        remote = " ".join([self.cfg.remote_gcs, *map(shlex.quote, self.agent_command(robot)[1:])])
        return [*self.cfg.ssh_command, "-o", "BatchMode=yes", "-o", "LogLevel=ERROR", "-tt",
                self.cfg.hosts[robot], "--", remote]  # fmt: skip

    def start_processes(self) -> None:
        """The simulated robots (when some robot has no link of its own) and the agents."""
        if self.cfg.agents == "external":
            return
        simulated = [r for r in self.robots if r not in self.cfg.links]
        if simulated:
            sim = [sys.executable, "-m", "gcs", "sim", "--robots", str(len(simulated)),
                   "--port", str(self.cfg.sim_port), "--until-stdin-closes"]  # fmt: skip
            self._spawn(sim, stdin=subprocess.PIPE)  # ends with this process, even by kill -9
            _wait_ports(self.cfg.sim_port, len(simulated), timeout=20.0)
        for robot in self.robots:
            host = self.cfg.hosts.get(robot)
            if host:  # OpenSSH with the user's keys: no password is ever stored here
                self._spawn_ssh(robot, host)
            else:
                cmd = self.agent_command(robot)
                self._spawn([sys.executable, "-m", "gcs", *cmd[1:]], f"agent {robot}")

    def _spawn_ssh(self, robot: int, host: str) -> None:
        """The agent over ssh; what the session prints (ssh's errors, the remote agent's
        lines) becomes events naming the agent and its host, once the agent has placed its
        robot (before that, a failure's last line is the one event it gives)."""
        name = f"agent {robot} on {host}"
        try:
            proc = subprocess.Popen(
                self.ssh_argv(robot), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT, text=True, errors="replace",
            )  # fmt: skip
        except OSError as exc:
            self._event(f"{name}: cannot run {self.cfg.ssh_command[0]!r}: {exc.strerror}")
            self._spawn_failed = True
            return
        self._procs.append(proc)
        self._names[proc.pid] = name
        lines: deque[str] = deque(maxlen=100)

        def read() -> None:
            for line in proc.stdout:
                line = line.strip()
                with self._output_lock:
                    if line and self._placed.is_set():
                        self._event(f"{name}: {line}")
                    elif line:
                        lines.append(line)

        reader = threading.Thread(target=read, name=f"ssh-{robot}", daemon=True)
        reader.start()
        self._output[proc.pid] = (reader, lines)

    def _exited_early(self, proc: subprocess.Popen) -> str:
        """One line on a process that ended before the run started."""
        name = self._names.get(proc.pid)
        if proc.pid not in self._output:
            return f"{name or 'a process'} exited early (status {proc.returncode}): " + " ".join(
                map(str, proc.args)
            )
        reader, lines = self._output[proc.pid]
        reader.join(2.0)
        why = lines[-1] if lines else "no output"
        return f"{name}: the ssh session ended (status {proc.returncode}): {why}"

    def _spawn(self, cmd: list[str], name: str | None = None, stdin=subprocess.DEVNULL):
        proc = subprocess.Popen(cmd, stdin=stdin)
        self._procs.append(proc)
        if name:
            self._names[proc.pid] = name
        return proc

    def stop_processes(self) -> None:
        for proc in reversed(self._procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in self._procs:
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if proc.stdin is not None:
                proc.stdin.close()
        for reader, _ in self._output.values():  # the sessions' last lines, before the logs close
            reader.join(2.0)

    # --- the run -------------------------------------------------------------------------
    def run(self, stop: threading.Event | None = None) -> DistributedResult:
        stop = stop or threading.Event()
        cfg = self.cfg
        self.session = open_session(listen=[cfg.endpoint])
        subs = [
            self.session.declare_subscriber(keys.message(self.run_name, "*"), self._on_message),
            self.session.declare_subscriber(keys.status(self.run_name, "*"), self._on_status),
        ]
        sched_pub = self.session.declare_publisher(keys.schedule(self.run_name))
        ref_pub = self.session.declare_publisher(keys.reference(self.run_name))
        run_dir = self._open_logs()
        wall0 = time.monotonic()
        k = -1
        stopped = False
        try:
            self.start_processes()
            self._event(
                f"run {self.run_name}: waiting for {len(self.robots)} agents on {cfg.endpoint}"
            )
            if not self._place(sched_pub, stop):
                stopped = True
                return self._result(run_dir, 0, wall0, stopped)
            ticks = int(round(self.duration / cfg.period))
            start = time.monotonic()
            self._start_wall = time.time()
            for k in range(ticks):
                if stop.is_set():
                    stopped = True
                    break
                delay = start + k * cfg.period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                sample = self.planner.sample()
                ref_pub.put(encode(reference_payload(k, sample.t, sample.reference)))
                sched_pub.put(encode(schedule_payload(self._schedule(k, sample, k == ticks - 1))))
                self._write_planner(k, sample)
                if k >= LOG_LAG:
                    self._write_rows(k - LOG_LAG)
                self._watch(sample.t)
            time.sleep(LOG_LAG * cfg.period)  # the last ticks' messages
            for last in range(max(0, k - LOG_LAG + 1), k + 1):
                self._write_rows(last)
            return self._result(run_dir, k + 1, wall0, stopped)
        except KeyboardInterrupt:
            stopped = True
            return self._result(run_dir, max(k, 0), wall0, stopped)
        finally:
            for sub in subs:
                sub.undeclare()
            self.stop_processes()
            self._close_logs()
            self.session.close()

    def _schedule(self, k: int, sample, last: bool) -> Schedule:
        return Schedule(
            k,
            sample.t,
            sample.stage_number,
            sample.stage_started,
            np.asarray(sample.stage.leaders, dtype=int),
            np.asarray(sample.stage.matrix, dtype=float),
            self.last_seen,
            self.cfg.period,
            last,
        )

    def _place(self, pub, stop: threading.Event) -> bool:
        """Tick -1 until every agent reports its robot placed."""
        stage = self.cfg.experiment.stage(1)
        prep = Schedule(-1, 0.0, 1, False, np.asarray(stage.leaders, dtype=int),
                        np.asarray(stage.matrix, dtype=float), self.placement,
                        self.cfg.period, False)  # fmt: skip
        end = time.monotonic() + AGENTS_TIMEOUT
        while not self._spawn_failed and not stop.is_set() and time.monotonic() < end:
            pub.put(encode(schedule_payload(prep)))
            with self._lock:
                placed = sorted(r for r, s in self._status.items() if s == 2.0)
            if set(placed) >= set(self.robots):
                self._event(f"all {len(self.robots)} agents placed their robots")
                with self._output_lock:  # what the ssh sessions printed so far
                    self._placed.set()
                    for pid, (_, lines) in self._output.items():
                        for line in lines:
                            self._event(f"{self._names[pid]}: {line}")
                return True
            for proc in self._procs:
                if proc.poll() is not None:
                    self._event(self._exited_early(proc))
                    return False
            time.sleep(0.2)
        if self._spawn_failed:
            return False
        with self._lock:
            missing = sorted(set(self.robots) - set(self._status))
        self._event(f"agents not ready within {AGENTS_TIMEOUT:.0f} s: {missing}")
        return False

    def _watch(self, t: float) -> None:
        """Report agents not heard for SILENT_AFTER seconds, and their return."""
        now = time.monotonic()
        with self._lock:
            heard = dict(self._last_heard)
        for robot in self.robots:
            last = heard.get(robot)
            silent = last is None or now - last > SILENT_AFTER
            if silent and robot not in self._silent and last is not None:
                self._silent.add(robot)
                self._event(f"t={t:.1f} s: agent {robot} silent for {now - last:.1f} s")
            elif not silent and robot in self._silent:
                self._silent.discard(robot)
                self._event(f"t={t:.1f} s: agent {robot} heard again")

    # --- logs ----------------------------------------------------------------------------
    def _open_logs(self) -> Path:
        cfg, exp = self.cfg, self.cfg.experiment
        started = datetime.now()
        run_dir = create_run_folder(cfg.logs_dir, cfg.name or exp.name, started)
        (run_dir / "experiment.edf").write_text(format_edf(exp))
        self._metadata = {
            "experiment": exp.name,
            "experiment_source": str(exp.source),
            "path": cfg.path,
            "software": f"gcs {__version__}",
            "start_time": started.isoformat(timespec="seconds"),
            "clock": "realtime",
            "distributed": True,
            "zenoh_run": self.run_name,
            "zenoh_endpoint": cfg.endpoint,
            "period_s": cfg.period,
            "duration_s": self.duration,
            "robots": self.robots,
            "links": {str(r): self._link(r) for r in self.robots},
            "hosts": {str(r): h for r, h in cfg.hosts.items()},
        }
        write_metadata(run_dir, self._metadata)
        comments = [
            f"gcs {__version__} experiment {exp.name} path {cfg.path} distributed run "
            f"{self.run_name}",
            "units: s, m, rad, m/s, rad/s",
        ]
        self._robot_logs = {
            r: LogWriter(run_dir / f"robot{r}.txt", ROBOT_COLUMNS, comments) for r in self.robots
        }
        self._planner_log = LogWriter(run_dir / "planner.txt", PLANNER_COLUMNS, comments)
        self._events_file = open(run_dir / "events.log", "w")  # noqa: SIM115 - closed at the end
        self._missing = dict.fromkeys(self.robots, 0)
        self._last_message: dict[int, Payload] = {}
        self._codes: dict[int, tuple[np.ndarray, int]] = {}
        self.run_dir = run_dir
        return run_dir

    def _write_planner(self, k: int, sample) -> None:
        ref = sample.reference
        row = [sample.t, sample.stage_number, *ref.vc, *ref.vc_rate, *ref.shape, *ref.oscillator]
        self._planner_log.write_row(row)
        self._codes[k] = (np.asarray(sample.stage.leaders), sample.stage_number, ref.vc.copy())

    def _write_rows(self, k: int) -> None:
        with self._lock:
            got = self._messages.pop(k, {})
        codes, stage, vc = self._codes.pop(k, (np.zeros(self.n), 0, np.full(3, np.nan)))
        t = k * self.cfg.period
        rows = np.full((self.n, len(ROBOT_COLUMNS)), np.nan)
        for robot, writer in self._robot_logs.items():
            p = got.get(robot)
            row = np.full(len(ROBOT_COLUMNS), np.nan)
            row[COLUMN["t"]], row[COLUMN["stage"]] = t, stage
            row[COLUMN["code"]], row[COLUMN["link"]] = codes[robot - 1], p is not None
            if p is None:
                self._missing[robot] += 1
            else:
                for name, columns in LOGGED_FIELDS.items():
                    if name in p.fields:
                        row[[COLUMN[c] for c in columns]] = p.fields[name]
                pose = row[[COLUMN["x"], COLUMN["y"], COLUMN["theta"]]]
                if np.isfinite(pose).all():
                    self.last_seen[robot - 1] = pose
                self._last_message[robot] = p
            writer.write_row(row)
            rows[robot - 1] = row
        if callable(self.cfg.on_tick):
            self.cfg.on_tick(self._snapshot(t, stage, codes, vc, rows))

    def _snapshot(self, t, stage, codes, vc, rows) -> TickSnapshot:
        def cols(*names: str) -> np.ndarray:
            return rows[:, [COLUMN[n] for n in names]]

        return TickSnapshot(
            t=t,
            stage=stage,
            codes=np.asarray(codes, dtype=int),
            matrix=np.asarray(self.cfg.experiment.stage(max(stage, 1)).matrix).copy(),
            pose=cols("x", "y", "theta"),
            true_pose=np.full((self.n, 3), np.nan),
            velocity=cols("v", "omega"),
            hand=cols("hx", "hy"),
            target=cols("tx", "ty"),
            vc_estimate=cols("vc_x", "vc_y", "vc_theta"),
            team=rows[:, COLUMN["team"]].copy(),
            vc=np.asarray(vc, dtype=float),
            lost_links=sorted(self._silent),
        )

    def _close_logs(self) -> None:
        for writer in [*self._robot_logs.values(), self._planner_log]:
            writer.close()
        with open(self.run_dir / "links.txt", "w") as out:
            out.write("% per-link delivery: messages agent i expected from j and received\n")
            out.write("% i j expected received\n")
            for (i, j), (exp, rx) in sorted(self.link_stats().items()):
                out.write(f"{i} {j} {exp} {rx}\n")
        self._metadata["missing_ticks"] = {str(r): c for r, c in self._missing.items()}
        self._metadata["timing_s"] = self.timing()
        self._metadata["events"] = self.events
        write_metadata(self.run_dir, self._metadata)
        with self._events_lock:
            self._events_file.close()
            self._events_file = None

    def timing(self) -> dict[str, float | None]:
        """p50/p99 of the agents' message latency to the station and of their lateness
        (publish time after the tick's ideal start: compute plus schedule delivery), in s."""
        out: dict[str, float | None] = {}
        for name, values in (("latency", self.latency), ("lateness", self.lateness)):
            for q in (50, 99):
                out[f"{name}_p{q}"] = float(np.percentile(values, q)) if values else None
        return out

    def link_stats(self) -> dict[tuple[int, int], tuple[int, int]]:
        stats = {}
        for i, p in self._last_message.items():
            exp, rx = p.fields.get("expected"), p.fields.get("rx")
            if exp is None or rx is None:
                continue
            for j in np.flatnonzero(exp):
                stats[(i, int(j) + 1)] = (int(exp[j]), int(rx[j]))
        return stats

    def _result(self, run_dir: Path, ticks: int, wall0: float, stopped: bool) -> DistributedResult:
        return DistributedResult(
            run_dir, ticks, time.monotonic() - wall0, dict(self._missing), self.link_stats(),
            self.timing(), stopped,
        )  # fmt: skip


def _wait_ports(first: int, count: int, timeout: float) -> None:
    """Until TCP ports first..first+count-1 on 127.0.0.1 accept (the simulator is up)."""
    import socket

    end = time.monotonic() + timeout
    for port in range(first, first + count):
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), 0.5).close()
                break
            except OSError:
                if time.monotonic() > end:
                    raise TimeoutError(
                        f"no simulator on 127.0.0.1:{port} after {timeout} s"
                    ) from None
                time.sleep(0.1)
