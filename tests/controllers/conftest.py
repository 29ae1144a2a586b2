"""A tiny lock-step loop over controller families with ideal unicycle robots.

It follows the runner's contract: every tick the robots publish their own odometry (`pose`,
`hand`, `velocity`), each family steps its rows from last tick's messages, and the robots then
integrate (v, ω) exactly for one period (a unicycle with constant inputs moves on an arc).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from controllers.base import Gains, Messages, Reference, TickInput, TickOutput, Topology
from controllers.handpoint import hand_point
from controllers.registry import message_fields


@dataclass
class History:
    t: np.ndarray
    pose: np.ndarray
    hand: np.ndarray
    target: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    fields: dict[str, np.ndarray]


def make_reference(
    vc=(0.0, 0.0, 0.0),
    vc_rate=(0.0, 0.0, 0.0),
    shape=(1.0, 1.0, 3.0, 0.0),
    oscillator=(1.5, 0.0, 0.0, 0.1),
    alpha=(0.0044, 0.0044),
    stage=1,
) -> Reference:
    return Reference(
        np.asarray(vc, float),
        np.asarray(vc_rate, float),
        np.asarray(shape, float),
        np.asarray(oscillator, float),
        np.asarray(alpha, float),
        stage,
    )


def unicycle(pose: np.ndarray, v: np.ndarray, omega: np.ndarray, T: float) -> np.ndarray:
    x, y, th = pose.T
    small = np.abs(omega) < 1e-9
    w = np.where(small, 1.0, omega)
    th1 = th + omega * T
    dx = np.where(small, v * T * np.cos(th), v / w * (np.sin(th1) - np.sin(th)))
    dy = np.where(small, v * T * np.sin(th), -v / w * (np.cos(th1) - np.cos(th)))
    return np.column_stack((x + dx, y + dy, th1))


def run_lockstep(
    families,
    codes,
    matrix,
    reference,
    steps: int,
    pose0: np.ndarray,
    gains: Gains | None = None,
    record=("vc", "team"),
    prev_init=None,
) -> History:
    """`codes`, `matrix`, `reference` are values or callables of the tick k."""
    gains = gains or Gains()
    pose = np.array(pose0, dtype=float)
    n = len(pose)
    specs = message_fields(families)
    prev = Messages.allocate(n, specs)
    if prev_init:
        for name, value in prev_init.items():
            prev[name] = value
    get = lambda x, k: x(k) if callable(x) else x  # noqa: E731
    hist = {k: [] for k in ("pose", "hand", "target", "v", "omega")}
    rec = {name: [] for name in record}
    last_a = None
    for k in range(steps):
        codes_k = np.asarray(get(codes, k), dtype=int)
        a_k = np.asarray(get(matrix, k), dtype=float)
        started = last_a is None or not np.array_equal(a_k, last_a)
        last_a = a_k
        inp = TickInput(
            k,
            k * gains.T,
            Topology(a_k),
            codes_k,
            pose.copy(),
            np.zeros((n, 2)),
            prev,
            gains,
            get(reference, k),
            started,
        )
        out = TickOutput.idle(n, prev)
        out.next["pose"] = pose
        out.next["hand"] = hand_point(pose, gains.hand_distance)
        for fam in families:
            rows = np.flatnonzero(np.isin(codes_k, tuple(fam.codes)))
            if rows.size:
                fam.step(rows, inp, out)
        hist["pose"].append(pose.copy())
        hist["hand"].append(hand_point(pose, gains.hand_distance))
        hist["target"].append(out.target.copy())
        hist["v"].append(out.v.copy())
        hist["omega"].append(out.omega.copy())
        for name in record:
            rec[name].append(out.next[name].copy())
        out.next["velocity"] = np.column_stack((out.v, out.omega))
        pose = unicycle(pose, out.v, out.omega, gains.T)
        prev = out.next
    return History(
        np.arange(steps) * gains.T,
        *(np.array(hist[k]) for k in ("pose", "hand", "target", "v", "omega")),
        {k: np.array(v) for k, v in rec.items()},
    )


@pytest.fixture
def lockstep():
    return run_lockstep


@pytest.fixture
def make_ref():
    return make_reference
