"""Checks of an experiment against the simulator it runs in, warned before a run starts.

Two mistakes make a run end far from its slots with no error anywhere: a formation larger
than the walls leave room for (the robots are pinned to them), and robots that collide
told to hold one point (the coupled oscillators all track the same reference).
"""

from __future__ import annotations

import numpy as np

from controllers.validate import DYNAMIC, OSCILLATOR
from gcs.experiment.edf import MAX_STAGES, STAGE_SECONDS, Experiment
from gcs.experiment.paths import vc_pose

ROBOT_REACH = 0.2
"""Half the length of an AmigoBot with a margin (m): how far its body reaches past its slot."""


def _running(experiment: Experiment, robots: list[int] | None, number: int) -> np.ndarray:
    codes = experiment.stage(number).leaders.copy()
    if robots is not None:
        keep = np.zeros(len(codes), dtype=bool)
        keep[np.asarray(robots, dtype=int) - 1] = True
        codes[~keep] = 0
    return codes


def _path_reach(path: str, t0: float, t1: float) -> tuple[float, float]:
    """Largest |x| and |y| (m) of the virtual centre on `path` between t0 and t1."""
    poses = np.array([vc_pose(path, t)[0] for t in np.arange(t0, t1 + 0.5, 0.5)])
    return float(np.abs(poses[:, 0]).max()), float(np.abs(poses[:, 1]).max())


def fit_warnings(
    experiment: Experiment, robots: list[int] | None, path: str, arena: tuple[float, float] | None
) -> list[str]:
    """A warning naming the stages whose dynamic formation reaches past the arena's walls."""
    if arena is None:
        return []
    half_w, half_h = arena[0] / 2, arena[1] / 2
    stages, worst = [], 0.0
    for number in range(1, MAX_STAGES + 1):
        stage = experiment.stage(number)
        if not np.isin(_running(experiment, robots, number), tuple(DYNAMIC)).any():
            continue
        a, b, _, _ = stage.shape_m
        reach = max(a, b) + ROBOT_REACH
        t0 = (number - 1) * STAGE_SECONDS
        x, y = _path_reach(path, t0, t0 + STAGE_SECONDS)
        if x + reach > half_w or y + reach > half_h:
            stages.append(number)
            worst = max(worst, x + reach, y + reach)
    if not stages:
        return []
    where = f"stage {stages[0]}" if len(stages) == 1 else "stages " + ", ".join(map(str, stages))
    return [
        f"{where}: the formation on the {path} path reaches {worst:.1f} m from the arena's "
        f"centre, past its {arena[0]:g} m x {arena[1]:g} m walls: the robots will be pinned "
        "to them (a larger arena: SIM 'arena W H' in the file or --arena WxH)"
    ]


def shared_point_warnings(
    experiment: Experiment, robots: list[int] | None, ghost: bool
) -> list[str]:
    """A warning when two or more coupled oscillators, which all track one reference point,
    run with collisions on."""
    if ghost:
        return []
    stages = [
        number
        for number in range(1, MAX_STAGES + 1)
        if np.isin(_running(experiment, robots, number), tuple(OSCILLATOR)).sum() >= 2
    ]
    if not stages:
        return []
    where = f"stage {stages[0]}" if len(stages) == 1 else "stages " + ", ".join(map(str, stages))
    return [
        f"{where}: the coupled oscillators (codes 15-16) all track one reference point and "
        "collide on the way: they cannot reach it (ghost mode: SIM 'ghost 1' in the file or "
        "--ghost)"
    ]


def run_warnings(
    experiment: Experiment,
    robots: list[int] | None,
    path: str,
    arena: tuple[float, float] | None,
    ghost: bool,
) -> list[str]:
    """Every warning of this module for one run's settings."""
    return fit_warnings(experiment, robots, path, arena) + shared_point_warnings(
        experiment, robots, ghost
    )
