"""The contract between the runner and every leader-array controller.

A controller *family* serves one or more leader-array codes for the whole team in one call:
the runner gathers the rows whose code the family owns and calls `step(rows, inp, out)`.
Every per-robot quantity is a numpy array with one row per robot (robot i is row i - 1), so
one call serves a team of any size and, in a distributed agent, one robot's row.

Visibility is part of the contract, because it is the science of the testbed:

- robot i may read row j of `inp.delivered` (the messages the bus delivers this tick: last
  tick's, or older ones when the bus delays them) only where `inp.A[i, j] == 1`, and its own
  row of `inp.prev` (last tick's published messages: its own memory, never delayed); the
  sums of `Topology` are the sanctioned way to read neighbours;
- only leaders (codes in `LEADER_CODES`) may read the path planner: `inp.reference(rows)`
  raises `VisibilityError` for any other row.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from controllers.angles import wrap_angle
from controllers.handpoint import hand_point

T_DEFAULT = 0.1
"""Controller period of the testbed (s): every AmigoBot cycle is 100 ms."""

LEADER_CODES = frozenset({3, 7, 9, 11, 14, 16})
"""Codes whose robots receive the path planner's data (table B.1)."""

IS_LEADER = np.isin(np.arange(17), tuple(LEADER_CODES))
"""IS_LEADER[code]: whether a code is a leader code (a table look-up, cheaper than `np.isin`)."""

CODE_NAMES = {
    0: "no connection",
    1: "simple follower",
    2: "intelligent follower",
    3: "leader",
    4: "velocity consensus",
    5: "simple attitude",
    6: "attitude 1 follower",
    7: "attitude 1 leader",
    8: "attitude 2 follower",
    9: "attitude 2 leader",
    10: "attitude 3 follower",
    11: "attitude 3 leader",
    12: "dynamic formation simple follower",
    13: "dynamic formation intelligent follower",
    14: "dynamic formation leader",
    15: "coupled oscillator follower",
    16: "coupled oscillator leader",
}
"""Leader-array codes of thesis table B.1."""

DENSE_BELOW = 128
"""Teams up to this size multiply by the dense matrix."""


class VisibilityError(RuntimeError):
    """A controller tried to read data its robot is not allowed to see."""


def finite_rows(values: np.ndarray) -> np.ndarray:
    """Rows of `values` (one per robot, any trailing shape) whose every component is finite:
    a NaN row is a field the robot has not published yet."""
    flat = values.reshape(len(values), math.prod(values.shape[1:]))  # also for no rows
    return np.isfinite(flat).all(axis=1)


def at(values: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """values[rows] for sorted robot indices `rows`: the array itself (not a copy, not to be
    written) when the rows are every robot, the usual case, which then gathers nothing."""
    return values if len(rows) == len(values) else values[rows]


class Reference(NamedTuple):
    """What the path planner publishes to leaders for one tick."""

    vc: np.ndarray
    """Virtual centre pose (x, y, theta) in m, m, rad; theta unwrapped (continuous)."""
    vc_rate: np.ndarray
    """Its time derivative (m/s, m/s, rad/s)."""
    shape: np.ndarray
    """Dynamic-formation parameters after the rate limiter: a (m), b (m), poe, shift (m)."""
    oscillator: np.ndarray
    """Reference oscillator state xi_x0, xi_y0, zeta_x0, zeta_y0 (m, m, m/s, m/s)."""
    alpha: np.ndarray
    """Oscillator gains alpha_x, alpha_y (s^-2)."""
    stage: int
    """Stage number, 1..9."""


@dataclass(frozen=True)
class FieldSpec:
    """One published message field: trailing shape (per robot) and initial value."""

    shape: tuple[int | str, ...] = ()
    """Trailing dimensions; the string "N" stands for the team size."""
    fill: float = np.nan


class Messages:
    """The team's published messages: one array per field, one row per robot.

    A field nobody has written is a read-only broadcast of its initial value (no memory,
    so a 10 000-robot team carries the N x N existence fields only if it runs codes 12-14).
    Next tick's messages start as last tick's (`copy`); a family writes its rows with
    `write`, which takes a private copy of the field the first time. `publish` makes every
    array read-only: what a robot sent cannot change under the robots that read it.
    """

    def __init__(self, arrays: dict[str, np.ndarray]):
        self._arrays = arrays
        self._published = False

    @classmethod
    def allocate(cls, n: int, specs: dict[str, FieldSpec]) -> Messages:
        arrays = {}
        for name, spec in specs.items():
            dims = tuple(n if d == "N" else int(d) for d in spec.shape)
            arrays[name] = np.broadcast_to(np.float64(spec.fill), (n, *dims))
        return cls(arrays)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._arrays[name]

    def __contains__(self, name: str) -> bool:
        return name in self._arrays

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        """The whole field, copied from `value`."""
        old = self._arrays[name]
        new = np.array(value, dtype=float)
        if new.shape != old.shape:
            new = np.array(np.broadcast_to(new, old.shape))
        self._arrays[name] = new

    def write(self, name: str, rows: np.ndarray, values: np.ndarray) -> None:
        """`self[name][rows] = values`, copying the field first if it is last tick's."""
        array = self._arrays[name]
        if len(rows) == len(array):  # every robot: `values` becomes the field
            self[name] = values
            return
        if not array.flags.writeable:
            array = self._arrays[name] = np.array(array, dtype=float)
        array[rows] = values

    def publish(self) -> None:
        """Make these messages read-only: they are what the robots sent this tick."""
        if not self._published:
            for array in self._arrays.values():
                array.flags.writeable = False
            self._published = True

    def copy(self) -> Messages:
        """Next tick's messages, equal to these until written; publishes these."""
        self.publish()
        return Messages(dict(self._arrays))


@dataclass
class Gains:
    """Controller gains and geometry; the thesis kept these out of the experiment file."""

    T: float = T_DEFAULT
    """Controller period (s)."""
    hand_distance: float = 0.15
    """L: distance from the wheel axle centre to the hand point (m)."""
    formation_radius: float = 1.0
    """Radius of the fixed circular formation of codes 1-11 (m)."""
    gamma: float = 5.0
    """Consensus gain on the virtual-centre estimate (1/s)."""
    k_track: float = 1.0
    """Hand-point tracking gain k_f (1/s)."""
    max_speed: float = 0.5
    """Command saturation of v (m/s); the simulator applies the robot's own limits too."""
    max_rot_speed: float = 0.87
    """Command saturation of omega (rad/s)."""
    extra: dict[str, float] = field(default_factory=dict)
    """Family-specific gains by name (documented in docs/controllers.md)."""


class Topology:
    """The messages delivered in one tick as a graph: a_ij = 1 when robot i hears robot j.

    Dense or sparse input (`scipy.sparse.csr_array` for large teams); stored as CSR, so
    every neighbour sum costs O(edges). The bus builds one per communication matrix.
    """

    def __init__(self, matrix: np.ndarray | sp.spmatrix | sp.sparray):
        a = sp.csr_array(matrix, dtype=float, copy=True)
        a.eliminate_zeros()  # a stored 0 is no link
        a.data[:] = 1.0
        self.A = a
        self.n = a.shape[0]
        degree = np.diff(a.indptr)
        self.degree = degree.astype(float)
        """η_i: how many robots each robot hears."""
        self.edges = (np.repeat(np.arange(self.n), degree), a.indices.astype(np.intp))
        """(i, j) index arrays of every delivered message j → i."""
        self._product = a.toarray() if self.n <= DENSE_BELOW else a
        """A for products: dense for small teams, where a sparse product's overhead dominates."""

    def sum(self, values: np.ndarray) -> np.ndarray:
        """Σ_j a_ij values_j for every robot i (values: one row per robot, any shape)."""
        total = self._product @ values.reshape(len(values), -1)
        return total.reshape(values.shape)

    def heard(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Σ_j a_ij values_j, Σ_j a_ij) over the neighbours j whose row is finite (NaN:
        nothing published yet), for every robot i."""
        if np.isfinite(values).all():  # the usual case: every neighbour counts
            return self.sum(values), self.degree
        ok = finite_rows(values)
        known = np.where(ok.reshape((-1,) + (1,) * (values.ndim - 1)), values, 0.0)
        return self.sum(known), self.sum(ok.astype(float))

    def angle_sum(self, theta: np.ndarray, own: np.ndarray) -> np.ndarray:
        """Σ_j a_ij wrap(θ_j − θ_i) (rad) for every robot i, over the messages (O(edges)):
        θ (N,) as published, own (N,) each robot's own θ_i; a NaN θ_j (nothing published)
        or θ_i adds nothing."""
        i, j = self.edges
        d = wrap_angle(theta[j] - own[i])
        return np.bincount(i, weights=np.where(np.isnan(d), 0.0, d), minlength=self.n)


@dataclass
class TickInput:
    """Everything a controller may use for one tick, with visibility enforced."""

    k: int
    t: float
    topology: Topology
    """Delivered messages of this tick: topology.A[i, j] = 1 when robot i heard robot j."""
    codes: np.ndarray
    pose: np.ndarray
    """Each robot's own pose (x, y, theta) from its odometry (m, m, rad), shape (N, 3)."""
    velocity: np.ndarray
    """Each robot's own measured (v, omega) (m/s, rad/s), shape (N, 2)."""
    prev: Messages
    """Last tick's published messages: a robot reads its own row here (its own memory)."""
    gains: Gains
    _reference: Reference
    stage_started: bool = False
    """True on the first tick of a stage (after the matrix, codes or parameters changed)."""
    delivered: Messages | None = None
    """The messages the bus delivers this tick, read for every neighbour: `prev` (the
    default) or, with a bus delay of d ticks, those published d ticks before `prev`."""
    hand: np.ndarray = field(init=False, repr=False, compare=False)
    """Each robot's own hand point (N, 2) in m, from its own pose."""

    def __post_init__(self) -> None:
        if not isinstance(self.topology, Topology):  # a plain matrix (tests, one-off calls)
            self.topology = Topology(self.topology)
        if self.delivered is None:
            self.delivered = self.prev
        self.hand = hand_point(self.pose, self.gains.hand_distance)

    @property
    def n(self) -> int:
        return len(self.codes)

    @property
    def A(self) -> sp.csr_array:
        """Communication matrix of the tick: A[i, j] = 1 when robot i receives from robot j."""
        return self.topology.A

    @property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        return self.topology.edges

    def reference(self, rows: np.ndarray) -> Reference:
        """The planner's data, for leader rows only."""
        rows = np.arange(self.n)[rows]
        bad = rows[~IS_LEADER[self.codes[rows]]]
        if bad.size:
            raise VisibilityError(
                f"robots {', '.join(str(r + 1) for r in bad)} are not leaders and may not "
                "read the path planner"
            )
        return self._reference


@dataclass
class TickOutput:
    """What the controllers produce for one tick; rows not written stay idle (0, 0)."""

    v: np.ndarray
    """Linear speed command of each robot (m/s)."""
    omega: np.ndarray
    """Turn rate command of each robot (rad/s)."""
    target: np.ndarray
    """Formation target of each robot's hand point (x, y) in m, NaN where none."""
    next: Messages

    def drive(self, rows: np.ndarray, command: tuple[np.ndarray, np.ndarray], target=None) -> None:
        """Write the commands (v, ω) of `rows` and, when given, their targets."""
        if len(rows) == len(self.v):  # every robot: the arrays become the output's
            self.v, self.omega = command
            if target is not None:
                self.target = target
            return
        self.v[rows], self.omega[rows] = command
        if target is not None:
            self.target[rows] = target

    @classmethod
    def idle(cls, n: int, prev: Messages) -> TickOutput:
        """Every robot idle, next messages equal to `prev` (which this publishes)."""
        return cls(np.zeros(n), np.zeros(n), np.full((n, 2), np.nan), prev.copy())


class ControllerFamily(ABC):
    """Controllers for a set of leader-array codes, vectorised over the robots that use them."""

    codes: frozenset[int]
    fields: dict[str, FieldSpec] = {}
    """Message fields this family publishes beyond the common ones."""

    @abstractmethod
    def step(self, rows: np.ndarray, inp: TickInput, out: TickOutput) -> None:
        """Compute commands and next messages for `rows` (0-based robot indices)."""


COMMON_FIELDS: dict[str, FieldSpec] = {
    "pose": FieldSpec((3,)),
    "hand": FieldSpec((2,)),
    "velocity": FieldSpec((2,), 0.0),
    "vc": FieldSpec((3,)),
    "vc_prev": FieldSpec((3,)),
    "team": FieldSpec((), np.nan),
}
"""Fields every robot publishes every tick (filled by the runner and the controllers)."""
