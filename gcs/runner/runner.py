"""Running an experiment: planner → agents (through the bus) → robots → logbook, each tick.

Lock-step (the default, simulation only): every agent computes from the previous tick's
messages, then the world advances T; as fast as the CPU allows and deterministic for a seed.
Real time: ticks follow the wall clock, as real links require.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from controllers.base import Gains
from gcs import __version__
from gcs.experiment.edf import MAX_STAGES, Experiment, format_edf
from gcs.experiment.planner import Planner, PlannerConfig, PlannerSample
from gcs.logbook import TeamLogWriter, create_run_folder
from gcs.logbook.runs import METADATA
from gcs.logbook.team import TEAM_FILE, TeamFileWriter
from gcs.logbook.writer import LogWriteError
from gcs.runner.bus import Bus, connected_links
from gcs.runner.links import Fleet, RobotLink, open_link
from gcs.runner.team import Team
from sim.placement import ROBOT_SPACING, team_placement
from sim.world import WorldConfig

TEXT_LOG_LIMIT = 64
"""Runs of up to this many robots log one ASCII file per robot by default; larger ones one
team file (`team.npy`): formatting text costs about 0.2 µs per value, a tenth of a
10 000-robot tick's budget per column."""
LOG_FORMATS = ("auto", "text", "team")
VALIDATE_LIMIT = 512
"""Stages of larger teams are not checked before a run (the checks use dense N x N
matrices and their eigenvalues)."""

ROBOT_COLUMNS = [
    "t",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "v_cmd",
    "omega_cmd",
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
    "xi_x",
    "xi_y",
    "zeta_x",
    "zeta_y",
    "true_x",
    "true_y",
    "true_theta",
    "link",
]
PLANNER_COLUMNS = [
    "t",
    "stage",
    "vc_x",
    "vc_y",
    "vc_theta",
    "vc_vx",
    "vc_vy",
    "vc_omega",
    "a",
    "b",
    "poe",
    "shift",
    "xi_x0",
    "xi_y0",
    "zeta_x0",
    "zeta_y0",
]


@dataclass
class TickSnapshot:
    """A copy of one tick's state for displays (the console reads these at 5-10 Hz)."""

    t: float
    stage: int
    codes: np.ndarray
    matrix: np.ndarray
    pose: np.ndarray
    true_pose: np.ndarray
    velocity: np.ndarray
    hand: np.ndarray
    target: np.ndarray
    vc_estimate: np.ndarray
    team: np.ndarray
    vc: np.ndarray
    lost_links: list[int]


class StopRequest(threading.Event):
    """A stop the runner honours at its next tick, with why (recorded in metadata.json)."""

    reason = ""

    def request(self, reason: str = "") -> None:
        self.reason = reason or self.reason
        self.set()


@dataclass
class RunConfig:
    experiment: Experiment
    path: str = "circle"
    duration: float | None = None
    """Simulated (or wall) seconds; default: all nine stages, 90 s."""
    seed: int = 0
    logs_dir: Path = Path("logs")
    realtime: bool = False
    time_scale: float = 1.0
    """Real-time runs: simulated seconds per wall second (links need 1.0)."""
    robots: list[int] | None = None
    """Robot numbers (1-based) to run; default: those with a non-zero code in some stage."""
    links: dict[int, str] = field(default_factory=dict)
    """Robot number → link URL for robots not on the embedded simulator."""
    gains: Gains = field(default_factory=Gains)
    world: WorldConfig | None = None
    placement_radius: float = 1.0
    """Radius (m) of the initial circle; widened when the team does not fit on it."""
    bus_loss: float = 0.0
    bus_delay: float = 0.0
    """Delay of the bus between robots (s), rounded to whole ticks of T: with d ticks a robot
    hears its neighbours' messages of d ticks before last tick's (its own memory is never
    delayed). 0: last tick's, as without a delay."""
    planner: PlannerConfig | None = None
    name: str | None = None
    on_tick: Callable[[TickSnapshot], None] | None = None
    stop: threading.Event | None = None
    link_factory: Callable[[str], RobotLink] = open_link
    log_format: str = "auto"
    """"text": one ASCII file per robot; "team": one `team.npy`; "auto": text up to
    `TEXT_LOG_LIMIT` robots, the team file beyond."""


@dataclass
class RunResult:
    run_dir: Path
    stages_run: int
    sim_time: float
    wall_time: float
    formation_error: float
    """Largest distance of a hand point from its slot about the planner's virtual centre at
    the end (m): tracking and estimate errors together."""
    vc_error: float
    """Largest distance of a robot's virtual-centre estimate from the planner's (m)."""
    stopped_early: bool = False
    stop_reason: str = ""
    """Why the run ended before its duration, in one line ("" when it did not)."""
    link_events: list[tuple[float, int, str]] = field(default_factory=list)
    """(run time s, robot number, "lost" | "regained") in order."""
    signal: int = 0
    """The signal that interrupted the run (SIGINT for Ctrl-C), 0 when none did."""


def enabled_robots(experiment: Experiment, robots: list[int] | None) -> np.ndarray:
    n = experiment.n
    if robots is None:
        used = np.zeros(n, dtype=bool)
        for number in range(1, MAX_STAGES + 1):
            used |= experiment.stage(number).leaders != 0
        return used
    bad = [r for r in robots if not 1 <= r <= n]
    if bad:
        raise ValueError(f"robot numbers must be 1-{n} for this experiment, not {bad}")
    mask = np.zeros(n, dtype=bool)
    mask[np.array(robots, dtype=int) - 1] = True
    return mask


def configuration_warnings(config: RunConfig) -> list[str]:
    """Warnings about each stored stage (connectivity, leaders, parameters), merged over stages.

    The run still starts: the operator may mean to show a controller failing.
    """
    from controllers.validate import validate_stage

    exp = config.experiment
    if exp.n > VALIDATE_LIMIT:
        return [f"stages of {exp.n} robots are not checked (checks run up to {VALIDATE_LIMIT})"]
    enabled = enabled_robots(exp, config.robots)
    gains = config.gains
    by_text: dict[str, list[int]] = {}
    for number, stage in enumerate(exp.stages, start=1):
        codes = np.where(enabled, stage.leaders, 0)
        matrix = stage.matrix.toarray() if sp.issparse(stage.matrix) else stage.matrix
        for text in validate_stage(
            matrix,
            codes,
            stage.shape_m,
            stage.co,
            gamma_T=gains.gamma * gains.T,
            beta=float(gains.extra.get("beta", 1.0)),
        ):
            by_text.setdefault(text, []).append(number)
    return [f"{_stages(numbers)}: {text}" for text, numbers in by_text.items()]


def _stages(numbers: list[int]) -> str:
    if len(numbers) == 1:
        return f"stage {numbers[0]}"
    if numbers == list(range(numbers[0], numbers[-1] + 1)):
        return f"stages {numbers[0]}-{numbers[-1]}"
    return "stages " + ", ".join(map(str, numbers))


@functools.cache
def _git_describe() -> str:
    """The checkout's `git describe`, once per process (~15 ms): the code a process runs
    was loaded at its start, so later edits to the files would not describe it anyway."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=2,
            cwd=Path(__file__).parent,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def write_metadata_whole(folder: Path, metadata: dict) -> str:
    """metadata.json replaced whole (a new file renamed over the old one), so a full disk
    leaves the previous version rather than half of this one; "" or the one-line error."""
    target = folder / METADATA
    temporary = target.with_name(METADATA + ".new")
    try:
        temporary.write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")
        os.replace(temporary, target)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        return f"{target}: cannot write ({exc.strerror})"
    return ""


def _signal_reason(exc: KeyboardInterrupt) -> tuple[int, str]:
    """(signal number, one line) for an interrupted run: SIGINT unless told otherwise."""
    signum = int(getattr(exc, "signum", 0) or signal.SIGINT)
    try:
        name = signal.Signals(signum).name
    except ValueError:
        name = f"signal {signum}"
    return signum, f"interrupted by {name}"


def arena_for(arena: tuple[float, float] | None, placement: np.ndarray, margin: float):
    """`arena` widened, if needed, so that every robot of `placement` starts at least
    `margin` metres inside its walls (None: no walls stays None)."""
    if arena is None or not len(placement):
        return arena
    reach = np.abs(placement[:, :2]).max(axis=0) + margin
    return (max(arena[0], 2.0 * float(reach[0])), max(arena[1], 2.0 * float(reach[1])))


class Runner:
    """One run of an experiment; `run()` blocks until the duration is reached or stopped."""

    def __init__(self, config: RunConfig):
        self.config = config
        exp = config.experiment
        self.n = exp.n
        self.enabled = enabled_robots(exp, config.robots)
        self.rows = np.flatnonzero(self.enabled)
        """0-based indices of the robots that run (one log file each)."""
        self._all_run = len(self.rows) == self.n
        self._team_rows = np.empty((self.n, len(ROBOT_COLUMNS)))
        """Every robot's log line of the tick when not all run; the running robots' rows
        are logged."""
        self._code_pair = np.zeros((self.n, 2))
        self._codes_stage = None
        self._codes_now = np.zeros(0, dtype=int)
        if config.log_format not in LOG_FORMATS:
            raise ValueError(f"log format must be one of {', '.join(LOG_FORMATS)}")
        if not 0.0 <= config.bus_delay < float("inf"):
            raise ValueError(f"bus delay must be a finite number >= 0 s, not {config.bus_delay}")
        self.delay_ticks = round(config.bus_delay / config.gains.T)
        """The bus delay in whole ticks of T."""
        self.team = Team(self.n, config.gains, self.delay_ticks)
        for number in range(1, MAX_STAGES + 1):
            self.team.check_codes(exp.stage(number).leaders)
        planner_cfg = config.planner or PlannerConfig(path=config.path, period=config.gains.T)
        self.planner = Planner(exp, planner_cfg)
        self.bus = Bus(config.bus_loss, config.seed)
        self.realtime = config.realtime or bool(config.links)
        duration = config.duration
        self.duration = MAX_STAGES * planner_cfg.stage_seconds if duration is None else duration
        self.run_dir: Path | None = None
        self.log_format = config.log_format
        if self.log_format == "auto":
            self.log_format = "text" if len(self.rows) <= TEXT_LOG_LIMIT else "team"
        self.placement = team_placement(len(self.rows), config.placement_radius)
        world = config.world or WorldConfig(seed=config.seed)
        arena = arena_for(world.arena, self.placement, 2.0 * ROBOT_SPACING)
        self.world_config = world if arena == world.arena else _replace_arena(world, arena)
        self._metadata: dict = {}

    def _open_logs(self) -> tuple[TeamLogWriter | TeamFileWriter, TeamLogWriter]:
        cfg = self.config
        exp = cfg.experiment
        started = datetime.now()
        self.run_dir = create_run_folder(cfg.logs_dir, cfg.name or exp.name, started)
        (self.run_dir / "experiment.edf").write_text(format_edf(exp))
        self._metadata = {
            "experiment": exp.name,
            "experiment_source": str(exp.source),
            "path": cfg.path,
            "seed": cfg.seed,
            "software": f"gcs {__version__} ({_git_describe()})",
            "start_time": started.isoformat(timespec="seconds"),
            "clock": "realtime" if self.realtime else "lock-step",
            "period_s": cfg.gains.T,
            "duration_s": self.duration,
            "actual_duration_s": None,
            "stopped_early": None,
            "stop_reason": None,
            "link_events": [],
            "robots": [int(r) + 1 for r in self.rows],
            "links": {str(k): v for k, v in cfg.links.items()},
            "gains": {k: v for k, v in vars(cfg.gains).items()},
            "odometry_noise": self.world_config.odometry_noise,
            "arena_m": self.world_config.arena,
            "bus_loss": cfg.bus_loss,
            "bus_delay_s": round(self.delay_ticks * cfg.gains.T, 9),
            "bus_delay_ticks": self.delay_ticks,
            "robot_logs": TEAM_FILE if self.log_format == "team" else "robotN.txt",
        }
        error = write_metadata_whole(self.run_dir, self._metadata)
        if error:
            raise LogWriteError(error)
        comments = [
            f"gcs {__version__} experiment {exp.name} path {cfg.path} seed {cfg.seed}",
            "units: s, m, rad, m/s, rad/s",
        ]
        numbers = [int(r) + 1 for r in self.rows]
        if self.log_format == "team":
            robots = TeamFileWriter(self.run_dir / TEAM_FILE, ROBOT_COLUMNS, numbers)
        else:
            paths = [self.run_dir / f"robot{number}.txt" for number in numbers]
            robots = TeamLogWriter(paths, ROBOT_COLUMNS, comments)
        planner = TeamLogWriter([self.run_dir / "planner.txt"], PLANNER_COLUMNS, comments)
        return robots, planner

    def run(self) -> RunResult:
        cfg = self.config
        links = {number - 1: cfg.link_factory(url) for number, url in cfg.links.items()}
        try:
            fleet = Fleet(self.n, self.enabled, self.placement, self.world_config, links)
        except BaseException:
            for link in links.values():
                link.close()
            raise
        try:
            robot_log, planner_log = self._open_logs()
        except BaseException:
            fleet.close()
            raise
        period = cfg.gains.T
        ticks = int(round(self.duration / period))
        wall_start = time.monotonic()
        deadline = wall_start
        sample: PlannerSample | None = None
        out = None
        done = 0
        reason, signum = "", 0
        lost: set[int] = set()
        events: list[tuple[float, int, str]] = []
        up = np.ones(self.n)
        try:
            for _ in range(ticks):
                if cfg.stop is not None and cfg.stop.is_set():
                    reason = getattr(cfg.stop, "reason", "") or "stopped by the operator"
                    break
                sample = self.planner.sample()
                codes = self._codes(sample.stage)
                pose, vel, true = fleet.observe()
                if links:
                    lost = self._link_changes(fleet, lost, sample.t, events)
                    up[:] = 1.0
                    up[list(lost)] = 0.0
                links_now = self.bus.links(sample.stage.matrix, codes)
                out = self.team.tick(
                    sample.t, links_now, codes, pose, vel, sample.reference, sample.stage_started
                )
                fleet.command(out.v, out.omega)
                block = robot_log.next_block()
                self._robot_rows(block, sample, codes, pose, vel, true, out, up, lost)
                self._planner_row(planner_log.next_block()[0], sample)
                try:
                    robot_log.commit()
                    planner_log.commit()
                except LogWriteError as exc:
                    reason = f"stopped: {exc}"
                    break
                if cfg.on_tick is not None:
                    cfg.on_tick(self._snapshot(sample, codes, pose, true, vel, out, fleet))
                if self.realtime:
                    deadline += period / (1.0 if cfg.links else cfg.time_scale)
                    delay = deadline - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                fleet.advance(period)
                done += 1
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM, SIGHUP: robots stopped, logs whole
            signum, reason = _signal_reason(exc)
        finally:
            try:
                fleet.close()  # zero command, ENABLE 0 and CLOSE to every link
            finally:
                reason = self._close_logs(robot_log, planner_log, reason)
                self._final_metadata(done * period, reason, events)
        result = self._result(sample, out, done * period, time.monotonic() - wall_start, reason)
        result.link_events, result.signal = events, signum
        return result

    def _link_changes(self, fleet: Fleet, lost: set[int], t: float, events: list) -> set[int]:
        """The rows whose link is lost now; each change since `lost` appended to `events`."""
        now = set(fleet.lost_links())
        for row in sorted(now - lost):
            events.append((round(t, 9), row + 1, "lost"))
        for row in sorted(lost - now):
            events.append((round(t, 9), row + 1, "regained"))
        return now

    def _close_logs(self, robots, planner, reason: str) -> str:
        """Every queued row to its file; the stop reason, or why the logs could not close."""
        for log in (robots, planner):
            try:
                log.close()
            except LogWriteError as exc:
                reason = reason or f"stopped: {exc}"
        return reason

    def _final_metadata(self, sim_time: float, reason: str, events: list) -> None:
        assert self.run_dir is not None
        self._metadata.update(
            actual_duration_s=round(sim_time, 9),
            stopped_early=bool(reason),
            stop_reason=reason,
            link_events=[list(e) for e in events],
        )
        write_metadata_whole(self.run_dir, self._metadata)

    def _robot_rows(self, block, sample, codes, pose, vel, true, out, up, lost) -> None:
        """Fill `block` with this tick's lines of the robot logs, one row per running robot
        (ROBOT_COLUMNS), joined by one `concatenate`. A robot whose link is lost has NaN
        pose and velocity and link 0 (its last pose would claim a position it may not hold)."""
        msg = out.next
        team = block if self._all_run else self._team_rows
        team[:, 0] = sample.t
        np.concatenate(
            (
                pose,
                vel,
                out.v[:, None],
                out.omega[:, None],
                msg["hand"],
                self._code_columns(codes, sample.stage_number),
                msg["team"][:, None],
                msg["vc"],
                out.target,
                msg["xi"],
                msg["zeta"],
                true,
                up[:, None],
            ),
            axis=1,
            out=team[:, 1:],
        )
        if lost:
            team[list(lost), 1:6] = np.nan
        if team is not block:
            block[:] = team[self.rows]

    def _code_columns(self, codes: np.ndarray, stage: int) -> np.ndarray:
        """The (code, stage) columns of the robot logs."""
        self._code_pair[:, 0] = codes
        self._code_pair[:, 1] = stage
        return self._code_pair

    def _in_team(self, stage) -> np.ndarray:
        """Robots linked to some other running robot in `stage` (hearing or heard): one
        that left the team (dynamic membership) holds no slot, so it counts in no error."""
        links = sp.csr_array(connected_links(stage.matrix, self._codes(stage)))
        return (links.sum(axis=0) + links.sum(axis=1)) > 0

    def _codes(self, stage) -> np.ndarray:
        """The stage's leader array with robots that do not run set to 0 (kept per stage,
        read-only: the team and the bus recognise it from tick to tick)."""
        if stage is not self._codes_stage:
            codes = np.where(self.enabled, stage.leaders, 0)
            codes.flags.writeable = False
            self._codes_stage, self._codes_now = stage, codes
        return self._codes_now

    def _planner_row(self, row: np.ndarray, sample: PlannerSample) -> None:
        """Fill `row` with this tick's planner log line (PLANNER_COLUMNS)."""
        ref = sample.reference
        row[0], row[1] = sample.t, sample.stage_number
        row[2:5], row[5:8], row[8:12], row[12:16] = ref.vc, ref.vc_rate, ref.shape, ref.oscillator

    def _snapshot(self, sample, codes, pose, true, vel, out, fleet) -> TickSnapshot:
        msg = out.next
        return TickSnapshot(
            t=sample.t,
            stage=sample.stage_number,
            codes=codes.copy(),
            matrix=sample.stage.matrix.copy(),
            pose=pose.copy(),
            true_pose=true.copy(),
            velocity=vel.copy(),
            hand=msg["hand"].copy(),
            target=out.target.copy(),
            vc_estimate=msg["vc"].copy(),
            team=msg["team"].copy(),
            vc=sample.reference.vc.copy(),
            lost_links=[r + 1 for r in fleet.lost_links()],
        )

    def _result(self, sample, out, sim_time, wall_time, reason: str) -> RunResult:
        form_err = vc_err = float("nan")
        if out is not None and sample is not None:
            msg = out.next
            slots = true_slots(out.target, msg["vc"], sample.reference.vc)
            held = np.isfinite(slots).all(axis=1)
            in_team = self._in_team(sample.stage)
            active = np.flatnonzero(held & in_team if (held & in_team).any() else held)
            if active.size:
                errors = np.linalg.norm(msg["hand"][active] - slots[active], axis=1)
                form_err = float(np.max(errors))
            est = msg["vc"][self.enabled & in_team] if in_team.any() else msg["vc"][self.enabled]
            est = est[np.isfinite(est).all(axis=1)]
            if est.size:
                vc_err = float(np.max(np.linalg.norm(est[:, :2] - sample.reference.vc[:2], axis=1)))
        assert self.run_dir is not None
        return RunResult(
            self.run_dir,
            sample.stage_number if sample else 0,
            sim_time,
            wall_time,
            form_err,
            vc_err,
            stopped_early=bool(reason),
            stop_reason=reason,
        )


def _replace_arena(world: WorldConfig, arena: tuple[float, float]) -> WorldConfig:
    import dataclasses

    return dataclasses.replace(world, arena=arena)


def true_slots(target: np.ndarray, estimate: np.ndarray, vc: np.ndarray) -> np.ndarray:
    """Each robot's formation target moved from its own virtual-centre estimate to the
    planner's: the slot it would hold if its estimate were exact. Robots without an
    estimate (the oscillators, which track the reference directly) keep their target."""
    slots = target.copy()
    has = np.isfinite(estimate).all(axis=1) & np.isfinite(target).all(axis=1)
    if has.any():
        d = target[has] - estimate[has, :2]
        turn = vc[2] - estimate[has, 2]
        c, s = np.cos(turn), np.sin(turn)
        slots[has] = vc[:2] + np.column_stack(
            (c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1])
        )
    return slots


def run_experiment(config: RunConfig) -> RunResult:
    return Runner(config).run()
