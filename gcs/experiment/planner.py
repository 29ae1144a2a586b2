"""The path planner (thesis appendix B.2, DriverServer): one sample per tick.

It publishes the stage's communication matrix and leader array, the virtual centre, the
dynamic-formation parameters after the rate limiter of thesis §3.3.2, and the reference
oscillator of chapter 4 computed exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from controllers.angles import wrap_angle
from controllers.base import Reference
from gcs.experiment.edf import MAX_STAGES, STAGE_SECONDS, Experiment, Stage
from gcs.experiment.paths import PathParams, vc_pose


def stage_number(t: float, stage_seconds: float = STAGE_SECONDS) -> int:
    """Stage running at time t: 10 s each, holding the last (ninth) stage."""
    return min(int(math.floor(t / stage_seconds + 1e-9)), MAX_STAGES - 1) + 1


class RateLimiter:
    """Moves a value to each new target in equal increments per sample (thesis §3.3.2).

    For a change Δ at maximum rate r, the time Δ/r is rounded up to n whole samples of T
    and the value moves by ε = Δ/n per sample, so it arrives exactly after n samples.
    """

    def __init__(self, value: float, max_rate: float, period: float):
        self.value, self.max_rate, self.period = float(value), float(max_rate), float(period)
        self.target, self.step_size, self.remaining = self.value, 0.0, 0

    def set_target(self, target: float) -> None:
        target = float(target)
        if target == self.target:
            return
        self.target = target
        delta = target - self.value
        n = max(1, math.ceil(abs(delta) / (self.max_rate * self.period) - 1e-9))
        self.step_size, self.remaining = delta / n, n

    def step(self) -> float:
        if self.remaining > 0:
            self.remaining -= 1
            self.value = self.target if self.remaining == 0 else self.value + self.step_size
        return self.value


class PlannerSample(NamedTuple):
    """Everything the planner publishes for one tick (immutable; a tuple builds in a third
    of a frozen dataclass's time, and one is built every tick)."""

    t: float
    stage_number: int
    stage: Stage
    stage_started: bool
    reference: Reference


@dataclass
class PlannerConfig:
    path: str = "circle"
    path_params: PathParams = field(default_factory=PathParams)
    period: float = 0.1
    max_shape_rate: tuple[float, float, float] = (0.1, 0.1, 0.1)
    """Maximum rates of a, b and shift (m/s)."""
    stage_seconds: float = STAGE_SECONDS


class Planner:
    """Samples the experiment's stages, the path and the oscillator reference tick by tick."""

    def __init__(self, experiment: Experiment, config: PlannerConfig | None = None):
        self.experiment = experiment
        self.config = config or PlannerConfig()
        first = experiment.stage(1)
        a, b, _, shift = first.shape_m
        T = self.config.period
        rates = self.config.max_shape_rate
        self._limiters = [RateLimiter(v, r, T) for v, r in zip((a, b, shift), rates, strict=True)]
        self._k = 0
        self._stage_no = 0
        self._stage = first
        self._poe = 0
        self._shape: np.ndarray | None = None
        self._limiting = False  # a limiter moved last tick: the shape must be rebuilt
        self._theta: float | None = None
        self._osc_start = 0.0
        self._osc_co: tuple[float, ...] | None = None
        self._alpha = np.zeros(2)
        self._osc_still: np.ndarray | None = None

    def sample(self) -> PlannerSample:
        """The sample for the next tick (t = kT), then advance."""
        cfg = self.config
        t = self._k * cfg.period
        number = stage_number(t, cfg.stage_seconds)
        started = number != self._stage_no
        if started:
            self._enter_stage(number, t)
        pose, rate = vc_pose(cfg.path, t, cfg.path_params)
        if self._theta is not None:  # unwrap: the nearest turn to the last heading
            pose[2] = self._theta + float(wrap_angle(pose[2] - self._theta))
        self._theta = float(pose[2])
        osc = self._osc_still
        if osc is None:
            osc = oscillator_state(self._osc_co, t - self._osc_start)
        self._k += 1
        ref = Reference(
            vc=pose,
            vc_rate=rate,
            shape=self._next_shape(),
            oscillator=osc,
            alpha=self._alpha,
            stage=number,
        )
        return PlannerSample(t, number, self._stage, started, ref)

    def _enter_stage(self, number: int, t: float) -> None:
        """A new stage: its shape becomes the limiters' target; new CO values restart the
        reference oscillator (the same values carry it on)."""
        stage = self.experiment.stage(number)
        self._stage_no, self._stage = number, stage
        a, b, self._poe, shift = stage.shape_m
        for limiter, target in zip(self._limiters, (a, b, shift), strict=True):
            limiter.set_target(target)
        self._shape = None
        if stage.co != self._osc_co:
            self._osc_co, self._osc_start = stage.co, t
            self._alpha = _read_only(np.array(stage.co[4:6], dtype=float))
            # No speed and no gain (every stage without oscillators): it stays where it is.
            still = not any(stage.co[2:])
            self._osc_still = _read_only(oscillator_state(stage.co, 0.0)) if still else None

    def _next_shape(self) -> np.ndarray:
        """(a, b, poe, shift) for this tick, then one limiter step. Shared and read-only:
        the same array for as long as no limiter moves (most ticks)."""
        if self._shape is None or self._limiting:
            a, b, shift = (limiter.value for limiter in self._limiters)
            self._shape = _read_only(np.array([a, b, self._poe, shift], dtype=float))
        self._limiting = False
        for limiter in self._limiters:
            if limiter.remaining:
                limiter.step()
                self._limiting = True
        return self._shape


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def oscillator_state(co: tuple[float, ...], t: float) -> np.ndarray:
    """Reference oscillator (ξx0, ξy0, ζx0, ζy0) at time t from its start values (eq. 4.8-4.9).

    Exact solution of ξ̇ = ζ, ζ̇ = -αξ per axis: ξ = cos(√α t)ξ(0) + sin(√α t)/√α ζ(0) (the
    thesis prints 1/α before the sine; 1/√α is the solution), ζ = -√α sin(√α t)ξ(0) +
    cos(√α t)ζ(0). With α = 0 the oscillator degenerates to constant velocity.
    """
    x0, y0, vx0, vy0, ax, ay = co
    out = np.empty(4)
    out[0], out[2] = _axis_state(x0, vx0, ax, t)
    out[1], out[3] = _axis_state(y0, vy0, ay, t)
    return out


def _axis_state(xi: float, zeta: float, alpha: float, t: float) -> tuple[float, float]:
    """(ξ, ζ) at t of ξ̇ = ζ, ζ̇ = −αξ from (ξ, ζ) at 0; α = 0: constant velocity."""
    w = math.sqrt(max(alpha, 0.0))
    if w > 0:
        c, s = math.cos(w * t), math.sin(w * t)
        return c * xi + s / w * zeta, -w * s * xi + c * zeta
    return xi + zeta * t, zeta
