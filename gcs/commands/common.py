"""What the command modules share: the one place where option values are checked.

Every numeric option is parsed by a `Real` or `Whole` (finite, in its documented range) so
that a bad value gets one message and exit status 2 where it is parsed; robot lists, robot
links, arenas, boxes and folders have their parsers here too. `Interrupted` is what the
signal handlers of `gcs.cli` raise.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
from dataclasses import dataclass
from pathlib import Path

from drivers.urls import parse_robot_link_url
from gcs.experiment.edf import EdfError, Experiment, example_names, example_path, read_edf
from gcs.experiment.settings import MAX_COORDINATE, MAX_SIDE, MIN_SIDE


class UsageError(Exception):
    """Bad input named for the user; printed as one line and exit status 2."""


class Interrupted(KeyboardInterrupt):
    """SIGINT, SIGTERM or SIGHUP: the same clean stop as Ctrl-C; exit status 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


class StopSignals:
    """The handler `gcs.cli` installs for SIGINT, SIGTERM and SIGHUP: it raises Interrupted
    once; a second signal during the cleanup is only noted (a second Ctrl-C must not cut a
    log in half); a third ends the process at once. The first decides the exit status."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.count = 0

    def __call__(self, signum: int, frame) -> None:
        self.count += 1
        if self.received is None:
            self.received = signum
            raise Interrupted(signum)
        # os.write: a print here could re-enter a print the main thread is in the middle of
        name = signal.Signals(signum).name
        if self.count >= 3:
            os.write(2, f"gcs: {name} again: stopping now, without cleaning up\n".encode())
            os._exit(128 + self.received)
        os.write(2, f"gcs: {name}: still stopping cleanly (a third one stops at once)\n".encode())


stop_signals = StopSignals()
"""The process's one handler (signals reach only the main thread)."""


def received_signal() -> int | None:
    """The stop signal this process received, if any."""
    return stop_signals.received


@dataclass(frozen=True)
class Real:
    """An argparse type: a finite number in [lo, hi] (an open end excludes the bound)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    @property
    def __name__(self) -> str:  # argparse names the type in some of its own messages
        return "number"

    def describe(self) -> str:
        low = f"{'>' if self.lo_open else '>='} {self.lo:g}"
        high = f"{'<' if self.hi_open else '<='} {self.hi:g}"
        unit = f" {self.unit}" if self.unit else ""
        return f"a finite number {low} and {high}{unit}"

    def __call__(self, text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        below = value <= self.lo if self.lo_open else value < self.lo
        above = value >= self.hi if self.hi_open else value > self.hi
        if not math.isfinite(value) or below or above:
            raise argparse.ArgumentTypeError(f"expected {self.describe()}, found {text!r}")
        return value


@dataclass(frozen=True)
class Whole:
    """An argparse type: a whole number in [lo, hi]."""

    lo: int
    hi: int
    what: str = "a whole number"

    @property
    def __name__(self) -> str:
        return "whole number"

    def __call__(self, text: str) -> int:
        digits = text.strip().removeprefix("-").removeprefix("+")
        # ASCII digits only: int() would also take '1_000' and other scripts' digits
        value = int(text.strip()) if digits.isascii() and digits.isdigit() else None
        if value is None or not self.lo <= value <= self.hi:
            raise argparse.ArgumentTypeError(
                f"expected {self.what} from {self.lo} to {self.hi}, found {text!r}"
            )
        return value


# The ranges of the options, one definition each (README "Commands" states them).
SEED = Whole(0, 2**32 - 1, "a seed")
DURATION = Real(0.0, 1e6, "s", lo_open=True)
"""Run length: up to about 11.6 days, simulated or on the wall clock."""
PROBABILITY = Real(0.0, 1.0)
BUS_LOSS = Real(0.0, 1.0, hi_open=True)
BUS_DELAY = Real(0.0, 60.0, "s")
"""Bus delay: 600 ticks of history at most (the bus keeps every tick's messages)."""
ODOMETRY_NOISE = Real(0.0, 1.0)
"""Relative odometry error: 1 is an error as large as the motion."""
ARENA_SIDE = Real(MIN_SIDE, MAX_SIDE, "m")
COORDINATE = Real(-MAX_COORDINATE, MAX_COORDINATE, "m")
LENGTH = Real(0.0, 1e3, "m")
PORT = Whole(1, 65535, "a TCP port")
MAX_ROBOTS = 100_000
"""Robot numbers in a --robots list run 1..MAX_ROBOTS before the experiment's size is known."""
MAX_NAME = 100
"""Characters of a run name (the folder name adds a date stamp)."""


def load_experiment(name: str) -> Experiment:
    """An experiment from a file path, or a shipped example by name (e.g. 'chapter2')."""
    path = Path(name)
    if name in example_names() and not os.path.lexists(name):
        path = example_path(name)
    try:
        return read_edf(path)
    except EdfError as exc:
        raise UsageError(str(exc)) from None


def robot_ranges(text: str) -> list[tuple[int, int]]:
    """argparse type of --robots: '1,2,4' or '1-3,5' → [(1, 1), (2, 2), (4, 4)], unexpanded
    (a range is checked against the experiment's size before it is expanded)."""
    ranges: list[tuple[int, int]] = []
    number = Whole(1, MAX_ROBOTS, "a robot number")
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            first = number(lo)
            last = number(hi) if dash else first
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"expected robot numbers from 1 like 1,2,4 or 1-3, found {text!r}"
            ) from None
        if last < first:
            raise argparse.ArgumentTypeError(f"the range {part.strip()!r} runs backwards")
        ranges.append((first, last))
    return ranges


def select_robots(ranges: list[tuple[int, int]], experiment: Experiment) -> list[int]:
    """The robot numbers of --robots, each one of the experiment's 1..N."""
    n = experiment.n
    beyond = [last for _, last in ranges if last > n]
    if beyond:
        raise UsageError(
            f"--robots: {experiment.source} has robots 1-{n}; there is no robot {max(beyond)}"
        )
    return sorted({r for first, last in ranges for r in range(first, last + 1)})


def robot_link(text: str) -> tuple[int, str]:
    """argparse type of --robot: '2=tcp://127.0.0.1:8102' → (2, 'tcp://127.0.0.1:8102').
    A bare /dev/ path is a serial port, as in `gcs uav`."""
    number, sep, url = text.partition("=")
    robot = Whole(1, MAX_ROBOTS, "a robot number")
    url = url.strip()
    if not sep or not url:
        raise argparse.ArgumentTypeError(
            f"expected N=URL (e.g. 1=tcp://127.0.0.1:8101 or 1=serial:///dev/ttyUSB0), "
            f"found {text!r}"
        )
    try:
        parse_robot_link_url(url)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return robot(number), url


def robot_links(items: list[tuple[int, str]] | None, experiment: Experiment) -> dict[int, str]:
    """--robot values → {robot number: URL}, each robot of the experiment and given once."""
    links: dict[int, str] = {}
    for number, url in items or []:
        if number > experiment.n:
            raise UsageError(f"--robot {number}: {experiment.source} has robots 1-{experiment.n}")
        if number in links:
            raise UsageError(f"--robot {number}: given twice")
        links[number] = url
    return links


def arena(text: str) -> tuple[float, float] | None:
    """argparse type of --arena: '5x5' → (5.0, 5.0); 'none' → None (no walls)."""
    if text.strip().lower() == "none":
        return None
    parts = text.lower().split("x")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(
            f"expected WxH in metres (e.g. 5x5) or none, found {text!r}"
        )
    try:
        return ARENA_SIDE(parts[0]), ARENA_SIDE(parts[1])
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected WxH, each side {ARENA_SIDE.describe()}, or none; found {text!r}"
        ) from None


def box(text: str) -> tuple[float, float, float, float]:
    """argparse type of --obstacle: 'x0,y0,x1,y1' → (xmin, ymin, xmax, ymax), in metres."""
    parts = text.split(",")
    try:
        if len(parts) != 4:
            raise argparse.ArgumentTypeError("")
        x0, y0, x1, y1 = (COORDINATE(p) for p in parts)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected X0,Y0,X1,Y1, each {COORDINATE.describe()}, found {text!r}"
        ) from None
    if x0 == x1 or y0 == y1:
        raise argparse.ArgumentTypeError(f"the box {text!r} has no area")
    return min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)


def run_name(text: str) -> str:
    """argparse type of --name: a run folder name of at most MAX_NAME characters."""
    if not text.strip() or len(text) > MAX_NAME:
        raise argparse.ArgumentTypeError(f"expected a name of 1 to {MAX_NAME} characters")
    return text


def _check_path_length(path: Path) -> None:
    name_max = 255
    for part in path.parts:
        if len(os.fsencode(part)) > name_max:
            raise argparse.ArgumentTypeError(
                f"{str(path)[:60]}...: a folder name is longer than {name_max} bytes"
            )
    if len(os.fsencode(str(path))) > 4000:
        raise argparse.ArgumentTypeError(f"{str(path)[:60]}...: the path is too long")


def logs_dir(text: str) -> Path:
    """argparse type of --logs where runs are written: a folder (made when the run starts)
    under a writable one, not a file."""
    path = Path(text)
    _check_path_length(path)
    existing = path
    while not existing.exists() and existing != existing.parent:
        if existing.is_symlink():  # a dangling link: mkdir would fail on it
            break
        existing = existing.parent
    if not existing.exists():
        existing = Path.cwd() if not path.is_absolute() else Path("/")
    if not existing.is_dir():
        raise argparse.ArgumentTypeError(f"{existing}: not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{existing}: the folder is not writable")
    return path


def logs_to_read(text: str) -> Path:
    """argparse type of --logs where runs are read: a folder or nothing there yet."""
    path = Path(text)
    _check_path_length(path)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: not a folder")
    return path


def robot_link_text(text: str) -> str:
    """argparse type of a --robot kept as its text (the console parses it itself)."""
    robot_link(text)
    return text


def logs_dir_text(text: str) -> str:
    """argparse type of a --logs kept as its text."""
    return str(logs_dir(text))
