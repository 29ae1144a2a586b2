"""The Zenoh key space of one run: everything under `gcs/<run>/` (docs/protocols/agents.md)."""

from __future__ import annotations

import re

ROOT = "gcs"
_RUN = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def check_run(run: str) -> str:
    """`run` if it is a valid run name (one key chunk: letters, digits, _ . -), else ValueError."""
    if not _RUN.match(run):
        raise ValueError(f"run name {run!r}: 1-64 letters, digits, '_', '.' or '-'")
    return run


def schedule(run: str) -> str:
    return f"{ROOT}/{run}/schedule"


def reference(run: str) -> str:
    return f"{ROOT}/{run}/reference"


def message(run: str, robot: int | str) -> str:
    return f"{ROOT}/{run}/agent/{robot}/msg"


def status(run: str, robot: int | str) -> str:
    return f"{ROOT}/{run}/agent/{robot}/status"


def robot_of(key: str) -> int:
    """The robot number in an agent key (`gcs/<run>/agent/<N>/...`)."""
    return int(str(key).split("/")[3])
