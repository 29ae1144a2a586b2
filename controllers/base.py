"""The contract between the runner and every leader-array controller.

A controller *family* serves one or more leader-array codes for the whole team in one call:
the runner gathers the rows whose code the family owns and calls `step(rows, inp, out)`.
All per-robot quantities are numpy arrays with one row per robot (robot i is row i - 1).

Visibility is part of the contract, because it is the science of the testbed:

- robot i may read row j of `inp.delivered` (the messages the bus delivers this tick: last
  tick's, or older ones when the bus delays them) only where `inp.A[i, j] == 1`, and its own
  row of `inp.prev` (last tick's published messages: its own memory, never delayed);
  `heard` / `neighbour_sum` / `neighbour_mean` are the sanctioned way to read neighbours;
- only leaders (codes in `LEADER_CODES`) may read the path planner: `inp.reference(rows)`
  raises `VisibilityError` for any other row.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Generic, NamedTuple, TypeVar

import numpy as np
import scipy.sparse as sp

from controllers.handpoint import Heading, hand_point

_V = TypeVar("_V")

DENSE_LIMIT = 128
"""Teams up to this size multiply by a dense matrix (faster than sparse when small)."""

T_DEFAULT = 0.1
"""Controller period of the testbed (s): every AmigoBot cycle is 100 ms."""

LEADER_CODES = frozenset({3, 7, 9, 11, 14, 16})
"""Codes whose robots receive the path planner's data (table B.1)."""

_IS_LEADER = np.zeros(17, dtype=bool)
_IS_LEADER[list(LEADER_CODES)] = True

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


_MISSING = object()
"""What a memo holds for a key not computed yet."""


class VisibilityError(RuntimeError):
    """A controller tried to read data its robot is not allowed to see."""


_PI = np.array(np.pi)
_TWO_PI = np.array(2.0 * np.pi)
"""π and 2π as 0-d arrays: a ufunc on a few elements takes about 0.3 µs with an array
operand and about 0.45 µs with a Python float (converted every call)."""


def wrap_angle(a: np.ndarray | float, out: np.ndarray | None = None) -> np.ndarray:
    """Angle(s) wrapped into (-pi, pi]; into `out` when given (which may be `a` itself)."""
    if out is None:
        return _PI - np.mod(_PI - np.asarray(a, dtype=float), _TWO_PI)
    np.subtract(_PI, a, out=out)
    np.mod(out, _TWO_PI, out=out)
    return np.subtract(_PI, out, out=out)


Index = np.ndarray | slice
"""Rows of a per-robot array: an index array, a boolean mask or a slice."""

EVERY = slice(None)
"""The index of every row. Indexing by a slice is a view (~0.1 µs on a few rows) where an
index array or a mask gathers a copy (~0.7 µs): on teams of a few robots, numpy's per-call
cost is the controllers' cost, so the common case (every row) avoids the gathers."""


def as_index(rows: np.ndarray, n: int | None = None) -> Index:
    """`rows` as a slice when they are a contiguous increasing run (EVERY when they are all
    of the `n` robots), else unchanged.

    Worth it where the result is kept (per set of rows, not per tick): it costs a few calls.
    """
    rows = np.asarray(rows)
    if rows.ndim == 1 and rows.size and (np.diff(rows) == 1).all():
        start, stop = int(rows[0]), int(rows[-1]) + 1
        return EVERY if (start, stop) == (0, n) else slice(start, stop)
    return rows


def all_true(mask: np.ndarray) -> bool:
    """Every element of a boolean array is True (cheaper than `mask.all()` on small arrays)."""
    return np.count_nonzero(mask) == mask.size


def all_finite(values: np.ndarray) -> bool:
    """Every element of `values` is finite."""
    return all_true(np.isfinite(values))


def where_all(mask: np.ndarray) -> Index:
    """`mask` as an index: EVERY when it selects every row (the usual case, a view)."""
    return EVERY if all_true(mask) else mask


@lru_cache(maxsize=64)
def every_row(n: int) -> np.ndarray:
    """An all-true mask of `n` rows, read-only: one array shared by every tick that needs it
    (a tick may build its topology afresh, as with a lossy bus)."""
    mask = np.ones(n, dtype=bool)
    mask.flags.writeable = False
    return mask


def finite_rows(values: np.ndarray) -> np.ndarray:
    """Rows of `values` (one per robot, any trailing shape) whose every component is finite."""
    return np.isfinite(values).reshape(len(values), -1).all(axis=1)


class Heard(NamedTuple):
    """Last tick's field of every robot as its neighbours heard it (`TickInput.heard`)."""

    all_finite: bool
    """Every robot has published a finite value (the usual case: no masking needed)."""
    finite: np.ndarray
    """Robots whose value is finite in every component (NaN: nothing published yet)."""
    total: np.ndarray
    """Σ_j a_ij x_j over the neighbours j with a finite value, for every robot i."""
    count: np.ndarray
    """How many neighbours those are, for every robot i."""


class Reference(NamedTuple):
    """What the path planner publishes to leaders for one tick (immutable; built every
    tick, and a tuple builds in a third of a frozen dataclass's time)."""

    vc: np.ndarray
    """Virtual centre pose (x, y, theta); theta unwrapped (continuous)."""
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
    """The team's published messages: a named array per field, one row per robot.

    Copies are copy-on-write, because a tick rewrites a few of many fields (consensus robots
    never touch the N x N existence arrays): `copy()` shares every array and publishes the
    original, and the copy takes its own array of a field the first time the field is
    indexed, which every write does (`msg[name][rows] = x`, `msg[name] = x`). So a copy reads
    as last tick's messages wherever it was not written, as a full copy would.

    A write of a whole field can also hand it an array without a copy (`adopt`): one made
    for the field, or one published already (then shared like the others).

    Published messages are read-only (`publish()`): what a robot sent cannot change under
    the robots that read it, and a write to last tick's messages fails instead of leaking
    into this tick's shared arrays.
    """

    def __init__(self, arrays: dict[str, np.ndarray]):
        self._arrays = arrays
        self._shared: set[str] = set()
        """Fields whose array is still the original's (copied on first indexing)."""
        self._own = list(arrays)
        """Fields whose array is this instance's (made read-only when published)."""
        self._published = False

    @classmethod
    def allocate(cls, n: int, specs: dict[str, FieldSpec]) -> Messages:
        arrays = {}
        for name, spec in specs.items():
            dims = tuple(n if d == "N" else int(d) for d in spec.shape)
            arrays[name] = np.full((n, *dims), spec.fill, dtype=float)
        return cls(arrays)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self._shared:  # the caller may write into it: take our own copy first
            self._take(name, self._arrays[name].copy())
        return self._arrays[name]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        if name in self._shared:  # overwritten whole: a copy of the value, not the original
            old = self._arrays[name]
            new = np.array(value, dtype=old.dtype)
            if new.shape == old.shape:
                self._take(name, new)
                return
            self._take(name, np.empty_like(old))
        self._arrays[name][...] = value

    def adopt(self, name: str, array: np.ndarray) -> None:
        """`self[name] = array` without the copy: the caller hands `array` over and writes it
        no more. A writable one (made for the field) is made read-only when these messages
        are published; a read-only one (published already) stays shared, copied if indexed."""
        if self._published:
            raise ValueError("published messages are read-only")
        arrays, shared = self._arrays, self._shared
        old = arrays[name]
        if array.shape != old.shape or array.dtype != old.dtype:
            raise ValueError(f"field {name!r} takes {old.shape} {old.dtype}, not {array.shape}")
        if array.flags.writeable:
            if name in shared:
                shared.discard(name)
                self._own.append(name)
        elif name not in shared:
            shared.add(name)
            self._own.remove(name)
        arrays[name] = array

    def set_rows(self, name: str, rows: Index, values: np.ndarray, adopt: bool = False) -> None:
        """`self[name][rows] = values`; for every row (EVERY) without first copying the
        field's last values, and with `adopt` not copying `values` either (see `adopt`)."""
        if rows is not EVERY:
            self[name][rows] = values
        elif adopt:
            self.adopt(name, values)
        else:
            self[name] = values

    def _take(self, name: str, array: np.ndarray) -> None:
        self._shared.discard(name)
        self._own.append(name)
        self._arrays[name] = array

    def __contains__(self, name: str) -> bool:
        return name in self._arrays

    def publish(self) -> None:
        """Make these messages read-only: they are what the robots sent this tick."""
        if self._published:
            return
        self._published = True
        for name in self._own:  # shared arrays were published with the original
            self._arrays[name].setflags(write=False)
        self._shared.clear()

    def copy(self) -> Messages:
        """Next tick's messages, equal to these until written; publishes these."""
        self.publish()
        copy = Messages.__new__(Messages)  # every field shared: no __init__ bookkeeping
        copy._arrays, copy._shared, copy._own = dict(self._arrays), set(self._arrays), []
        copy._published = False
        return copy


@dataclass
class Gains:
    """Controller gains and geometry; the thesis kept these out of the experiment file."""

    T: float = T_DEFAULT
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
    """The messages delivered in a tick (a_ij = 1: i hears j) with derived forms cached.

    The bus builds one per communication matrix, so the derived forms are computed once per
    stage rather than once per tick.
    """

    def __init__(self, matrix: np.ndarray | sp.spmatrix | sp.sparray):
        self.A = sp.csr_array(matrix, dtype=float)
        self.n = self.A.shape[0]
        coo = self.A.tocoo()
        self.edges = (coo.row.astype(np.intp), coo.col.astype(np.intp))
        """(i, j) index arrays of every delivered message j → i."""
        self.degree = np.bincount(self.edges[0], minlength=self.n).astype(float)
        self.degree.flags.writeable = False  # shared (`Heard.count`)
        self.operator = self.A.toarray() if self.n <= DENSE_LIMIT else self.A
        """A as the fastest operator for products: dense for small teams, sparse beyond."""
        self._memo: dict = {}

    def once(self, key: Hashable, compute: Callable[[], _V]) -> _V:
        """`compute()` the first time `key` is asked for on this topology, the same value
        after: a family's per-stage forms of the matrix (a gain over the degrees, say), as the
        bus keeps one topology per matrix. Shared: callers must not modify it."""
        value = self._memo.get(key, _MISSING)  # a miss costs no exception (once a tick)
        if value is _MISSING:
            value = self._memo[key] = compute()
        return value

    @cached_property
    def everyone_hears(self) -> bool:
        """Every robot receives from at least one robot."""
        return bool((self.degree > 0).all())

    @cached_property
    def neighbour_slots(self) -> tuple[tuple[Index, np.ndarray], ...]:
        """For k = 0, 1, … up to the largest degree: (the robots that hear more than k
        robots, EVERY when all do; the k-th robot each of them hears). For reductions over
        the neighbours that no product gives (a maximum), one whole-array pass per k."""
        indptr, indices = self.A.indptr, self.A.indices
        degree = np.diff(indptr)
        everyone = int(degree.min(initial=0))
        slots = []
        for k in range(int(degree.max(initial=0))):
            hearing = EVERY if k < everyone else np.flatnonzero(degree > k)
            slots.append((hearing, indices[indptr[:-1][hearing] + k]))
        return tuple(slots)


@dataclass
class TickInput:
    """Everything a controller may use for one tick, with visibility enforced.

    Quantities that several laws need are computed once a tick here (`heading`, `hand`,
    `heard`, `once`): on a few robots a numpy call costs about a microsecond, whatever its
    size, so computing a thing twice costs as much as the arithmetic.
    """

    k: int
    t: float
    topology: Topology
    """Delivered messages of this tick: topology.A[i, j] = 1 when robot i heard robot j."""
    codes: np.ndarray
    pose: np.ndarray
    """Each robot's own pose (x, y, theta) from its odometry, shape (N, 3)."""
    velocity: np.ndarray
    """Each robot's own measured (v, omega), shape (N, 2)."""
    prev: Messages
    """Last tick's published messages: a robot reads its own row here (its own memory)."""
    gains: Gains
    _reference: Reference
    stage_started: bool = False
    """True on the first tick of a stage (after the matrix, codes or parameters changed)."""
    delivered: Messages | None = None
    """The messages the bus delivers this tick, read for every neighbour: `prev` (the
    default) or, with a bus delay of d ticks, those published d ticks before `prev`."""
    heading: Heading = field(init=False, repr=False, compare=False)
    """cos θ and sin θ of each robot's own heading: its hand point and its command use both."""
    hand: np.ndarray = field(init=False, repr=False, compare=False)
    """Each robot's own hand point (N, 2), from its own pose (published by the team: the
    very array, read-only)."""
    _memo: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.topology, Topology):  # a plain matrix (tests, one-off calls)
            self.topology = Topology(self.topology)
        if self.delivered is None:
            self.delivered = self.prev
        theta = self.pose[:, 2]
        self.heading = (np.cos(theta), np.sin(theta))
        self.hand = hand_point(self.pose, self.gains.hand_distance, self.heading)
        self.hand.setflags(write=False)  # shared with the messages that publish it

    def with_gains(self, gains: Gains) -> TickInput:
        """This tick with other gains (a code's own γ, say), sharing what was computed once
        this tick: headings, hand points and the `heard` / `once` cache. None of those depend
        on the gains but the hand points, so the hand distance must stay. (`dataclasses.replace`
        would build a new input: headings and hand points again, and an empty cache.)"""
        if gains.hand_distance != self.gains.hand_distance:
            raise ValueError("with_gains keeps the hand points: the hand distance must stay")
        twin = copy.copy(self)  # shallow: the very same arrays and cache
        twin.gains = gains
        return twin

    def once(self, key: Hashable, compute: Callable[[], _V]) -> _V:
        """`compute()` the first time `key` is asked for in this tick, the same value after.

        For quantities derived from this tick's inputs that several laws or families use
        (the neighbour sums of a field, say): computed once, whoever asks first. The value
        is shared: callers must not modify it. It must not depend on the gains (`with_gains`
        shares the cache).
        """
        value = self._memo.get(key, _MISSING)  # a miss costs no exception (once a tick)
        if value is _MISSING:
            value = self._memo[key] = compute()
        return value

    def heard(self, name: str) -> Heard:
        """Field `name` (N, k) of the delivered messages as the neighbours heard it: which
        robots published a finite value, and the sum and number of those each robot heard.
        Computed once a tick, whoever asks first; shared, so not to be modified."""
        key = ("heard", name)
        heard = self._memo.get(key)  # `once`, without its calls: several callers a tick
        if heard is None:
            heard = self._memo[key] = self.heard_of(self.delivered[name])
        return heard

    def own_known(self, name: str) -> tuple[bool, np.ndarray]:
        """(every robot's own last `name` is finite, which robots' are), from `prev` (own
        memory, never delayed). Without a delay these are `heard(name)`'s, computed once."""
        if self.delivered is self.prev:
            heard = self.heard(name)
            return heard.all_finite, heard.finite

        def compute() -> tuple[bool, np.ndarray]:
            ok = finite_rows(self.prev[name])
            return all_true(ok), ok

        return self.once(("own_known", name), compute)

    def heard_of(self, values: np.ndarray) -> Heard:
        """`heard` for any values (one row per robot, any trailing shape) derived from the
        delivered messages, such as two fields side by side that count only together: the
        robots whose every component is finite, and what each robot heard of them, in one
        product. Not cached (wrap it in `once` to share it)."""
        n = len(values)
        flat = values if values.ndim == 2 else values.reshape(n, -1)
        ok = np.isfinite(flat)
        if np.count_nonzero(ok) == ok.size:  # usual: each robot counts every robot it hears
            total = self.topology.operator.dot(flat)
            total = total if flat is values else total.reshape(values.shape)
            return Heard(True, every_row(n), total, self.topology.degree)
        k = flat.shape[1]
        finite = ok.all(axis=1)
        # One product for the sums and the count: the values beside a column of flags.
        both = np.empty((n, k + 1))
        both[:, :k] = np.where(finite[:, None], flat, 0.0)
        both[:, k] = finite
        both = self.topology.operator.dot(both)
        total = both[:, :k] if flat is values else both[:, :k].reshape(values.shape)
        return Heard(False, finite, total, both[:, k])

    @property
    def n(self) -> int:
        return len(self.codes)

    def reference(self, rows: Index) -> Reference:
        """The planner's data, for leader rows only."""
        if not isinstance(rows, slice):
            rows = np.asarray(rows)
        leader = _IS_LEADER[self.codes[rows]]
        if not all_true(leader):
            bad = np.arange(self.n)[rows][~leader]
            raise VisibilityError(
                f"robots {', '.join(str(r + 1) for r in bad)} are not leaders and may not "
                "read the path planner"
            )
        return self._reference

    @property
    def A(self) -> sp.csr_array:
        """Communication matrix of the tick: A[i, j] = 1 when robot i receives from robot j."""
        return self.topology.A

    @property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        return self.topology.edges

    def degree(self, rows: np.ndarray) -> np.ndarray:
        """Number of neighbours each row receives from."""
        return self.topology.degree[rows]

    def neighbour_sum_of(self, rows: Index, values: np.ndarray) -> np.ndarray:
        """Σ_j a_ij values[j] for each row i (values: one row per robot, any trailing shape)."""
        flat = values.reshape(len(values), -1)
        out = self.topology.operator.dot(flat)[rows]
        return out.reshape((len(out), *values.shape[1:]))

    def neighbour_sum(self, rows: np.ndarray, name: str) -> np.ndarray:
        """Sum over j with a_ij = 1 of the delivered field `name`, for each row i."""
        return self.neighbour_sum_of(rows, self.delivered[name])

    def neighbour_mean(self, rows: np.ndarray, name: str) -> np.ndarray:
        """Mean of the neighbours' field; NaN rows where a robot has no neighbour."""
        deg = self.degree(rows)
        total = self.neighbour_sum(rows, name)
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / deg.reshape((-1,) + (1,) * (total.ndim - 1))

    def neighbour_angle_sum(
        self, rows: Index, theta: np.ndarray, own: np.ndarray, all_finite: bool = False
    ) -> np.ndarray:
        """Σ_j a_ij wrap(θ_j − θ_i) over neighbours with a finite θ_j, own[k] = θ of rows[k].

        Summed over the delivered messages (the edges), not the N x N pairs: the cost grows
        with the links, whatever the team size. `all_finite`: the caller knows every θ_j is
        finite (the check is skipped).
        """
        valid = None
        if not all_finite:
            valid = np.isfinite(theta)
            if all_true(valid):  # then masking changes nothing: skip it
                valid = None
            else:
                theta = np.where(valid, theta, 0.0)
        if rows is not EVERY:
            full_own = np.zeros(self.n)
            full_own[rows] = own
            own = full_own
        i, j = self.edges
        d = wrap_angle(theta[j] - own[i])
        if valid is not None:
            d *= valid[j]
        return np.bincount(i, weights=d, minlength=self.n)[rows]


@lru_cache(maxsize=64)
def _no_targets(n: int) -> np.ndarray:
    """(n, 2) NaNs, read-only: copied for each tick's targets (cheaper than filling)."""
    targets = np.full((n, 2), np.nan)
    targets.flags.writeable = False
    return targets


@dataclass
class TickOutput:
    """What the controllers produce for one tick; rows not written stay idle (0, 0)."""

    v: np.ndarray
    omega: np.ndarray
    target: np.ndarray
    """Formation target of each robot's hand point (x, y), NaN where none."""
    next: Messages

    def drive(
        self, rows: Index, command: tuple[np.ndarray, np.ndarray], target: np.ndarray | None = None
    ) -> None:
        """Write the commands (v, ω) of `rows` and, when given, their targets. For every
        row (EVERY) the arrays become this output's as they are, without a copy: the caller
        hands them over (made for this, not written after)."""
        v, omega = command
        if rows is EVERY:
            self.v, self.omega = v, omega
            if target is not None:
                self.target = target
            return
        self.v[rows], self.omega[rows] = v, omega
        if target is not None:
            self.target[rows] = target

    @classmethod
    def idle(cls, n: int, prev: Messages) -> TickOutput:
        """Every robot idle, next messages equal to `prev` (which this publishes)."""
        return cls(np.zeros(n), np.zeros(n), _no_targets(n).copy(), prev.copy())


class PlanCache(Generic[_V]):
    """A family's plan for its rows (row groups, slots, masks: what holds while the rows,
    codes and gains do), kept while its key holds, so that a tick rebuilds none of it."""

    def __init__(self) -> None:
        self._key: Hashable = None
        self._value: _V | None = None

    def get(self, key: Hashable, build: Callable[[], _V]) -> _V:
        """The plan for `key`: the kept one, or `build()` when the key changed."""
        if self._value is None or key != self._key:
            self._key, self._value = key, build()
        return self._value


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
