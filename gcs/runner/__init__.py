"""Running experiments: the planner, the agents, the bus, the robots and the logbook."""

from gcs.runner.runner import (
    PLANNER_COLUMNS,
    ROBOT_COLUMNS,
    RunConfig,
    Runner,
    RunResult,
    StopRequest,
    TickSnapshot,
    run_experiment,
)

__all__ = [
    "PLANNER_COLUMNS",
    "ROBOT_COLUMNS",
    "RunConfig",
    "RunResult",
    "Runner",
    "StopRequest",
    "TickSnapshot",
    "run_experiment",
]
