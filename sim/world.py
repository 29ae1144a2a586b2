"""A pymunk world of AmigoBots: walled arena, box obstacles, collisions, drive limits, odometry.

See ``docs/simulator.md`` for the model.  Hot path (:meth:`World.step`): per physics step one
``pymunk.batch.get_space_bodies`` read, a handful of vectorised numpy operations, one
``pymunk.batch.set_space_bodies`` write and ``Space.step``; no per-robot Python code.

How the drive reaches pymunk: the drive's (v, ω) becomes the body velocity
``v·(cos φ, sin φ)`` and angular velocity ``ω`` through a one-step force and torque
(``F = m·(v_des − v_body)/dt``), so the contact solver can still cancel the part that pushes
into a wall or another robot.  Chipmunk integrates positions before velocities, so the motion
lags the drive by one physics step (20 ms at 50 Hz); φ is the mid-step heading of the step in
which the velocity is used, which makes free-space motion the exact unicycle midpoint rule.

Free flight: when no robot can reach another robot, a wall or an obstacle within a tick
(distances against each robot's bounding radius plus the farthest it can travel), nothing
can touch, so the tick's physics steps are that same midpoint rule summed in closed form over
the steps (cumulative sums, one batch write) instead of one pymunk step each: same motion to
rounding, a fraction of the cost of a four-robot tick. The state it writes is exactly what
pymunk would return, so it stays the cached state and the queries after the tick read
nothing from pymunk. Contacts always go through pymunk.

Small teams: on a few robots a numpy call costs the same whatever its size, so the per-tick
code counts calls: views and constant operands are made once, not per call.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
import pymunk.batch as pb

from sim.amigobot import AMIGO_SH, AmigoBotModel
from sim.sonar import cast_sonar

_READ = (
    pb.BodyFields.ANGLE
    | pb.BodyFields.POSITION
    | pb.BodyFields.VELOCITY
    | pb.BodyFields.ANGULAR_VELOCITY
)
_WRITE = pb.BodyFields.FORCE | pb.BodyFields.TORQUE
_WRITE_STATE = _READ  # free flight writes back the fields it reads


def _check_layouts() -> None:
    r = pb.get_body_layout(_READ)
    w = pb.get_body_layout(_WRITE)
    assert r[pb.BodyFields.ANGLE] == (0, 1) and r[pb.BodyFields.POSITION] == (1, 2)
    assert r[pb.BodyFields.VELOCITY] == (3, 2) and r[pb.BodyFields.ANGULAR_VELOCITY] == (5, 1)
    assert r.float_stride == 6 and w.float_stride == 3
    assert w[pb.BodyFields.FORCE] == (0, 2) and w[pb.BodyFields.TORQUE] == (2, 1)
    assert pb.get_body_layout(_WRITE_STATE).float_stride == 6


_check_layouts()


class _Batch:
    """``pymunk.batch`` get/set with the per-call set-up (cffi struct, iterator address, enum
    lookups) done once.  Same native iterators as ``get_space_bodies``/``set_space_bodies``;
    falls back to those public functions if pymunk's internals differ."""

    def __init__(self, space: pymunk.Space, n_rows: int, setarr: np.ndarray):
        self.space = space
        self.getbuf = pb.Buffer()
        self.setbuf = pb.Buffer()
        self.setbuf.set_float_buf(setarr)
        self.state = np.zeros((n_rows, 6))
        """Rows for :meth:`write_state`, filled in place by the caller."""
        self.statebuf = pb.Buffer()
        self.statebuf.set_float_buf(self.state)
        self.n_rows = n_rows
        self.view: np.ndarray | None = None
        self.fast = False
        try:
            ffi, lib = pb.ffi, pb.lib
            g = ffi.new("pmBatchedData *")
            g.fields = _READ.value
            g.floatArray = self.getbuf._float_arr
            g.intArray = self.getbuf._int_arr
            st = ffi.new("pmBatchedData *")
            st.fields = _WRITE.value
            st.floatArray = self.setbuf._float_arr
            st.intArray = self.setbuf._int_arr
            full = ffi.new("pmBatchedData *")
            full.fields = _WRITE_STATE.value
            full.floatArray = self.statebuf._float_arr
            full.intArray = self.statebuf._int_arr
            self._g, self._s, self._st = g, st, full
            self._starr = self.statebuf._float_arr
            self._gfn = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")
            self._sfn = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
            self._each = lib.cpSpaceEachBody
            self._cp = space._space
            self._farr = self.getbuf._float_arr
            self._iarr = self.getbuf._int_arr
            self._sarr = self.setbuf._float_arr
            self._ptr = None
            self.fast = True
        except (AttributeError, TypeError):  # pragma: no cover - other pymunk versions
            self.fast = False

    def read(self) -> np.ndarray:
        """(rows, 6) angle, x, y, vx, vy, w; a view, overwritten by the next read."""
        if not self.fast:  # pragma: no cover
            self.getbuf.clear()
            pb.get_space_bodies(self.space, _READ, self.getbuf)
            return np.frombuffer(self.getbuf.float_buf()).reshape(-1, 6)
        farr = self._farr
        farr.num = 0
        self._iarr.num = 0
        self._each(self._cp, self._gfn, self._g)
        if self.view is None or farr.arr != self._ptr:
            self._ptr = farr.arr
            self.view = np.frombuffer(self.getbuf.float_buf()).reshape(-1, 6)
        return self.view

    def write(self) -> None:
        if not self.fast:  # pragma: no cover
            pb.set_space_bodies(self.space, _WRITE, self.setbuf)
            return
        sarr = self._sarr
        num = sarr.num
        sarr.num = 0
        self._each(self._cp, self._sfn, self._s)
        sarr.num = num

    def write_state(self) -> None:
        """Set angle, position, velocity and angular velocity of every body from
        ``self.state`` (rows, 6; the layout of :meth:`read`); the angle setter updates the
        body's transform."""
        if not self.fast:  # pragma: no cover
            pb.set_space_bodies(self.space, _WRITE_STATE, self.statebuf)
            return
        arr = self._starr
        num = arr.num
        arr.num = 0
        self._each(self._cp, self._sfn, self._st)
        arr.num = num


#: Wall thickness (m): walls are segments of this radius whose inner face is the arena edge.
WALL_RADIUS = 0.05
#: Contact skin (m) around each robot outline.  Chipmunk finds a contact only once shapes
#: overlap after a step, so without it a robot would sink up to v·dt (15 mm at 0.75 m/s) into
#: a wall before the solver pushes it back.  With it the body stops 8 mm short of a wall
#: (skin − collision slop) and can at most touch it at 0.5 m/s, overshoot ≤ 5 mm at 0.75 m/s.
ROBOT_SKIN = 0.010
#: Stall threshold: a wheel commanded faster than this (m/s) that moves at less than half of
#: its commanded speed is stalled.
STALL_MIN_SPEED = 0.01
#: (v m/s, ω rad/s) a blocked drive keeps pushing with.
STALL_PUSH = np.array([0.05, 0.2])
#: Clearance (m) beyond bounding radius and travel that a free-flight tick requires: covers
#: the collision slop and rounding, so pymunk would not have found a contact either.
FREE_FLIGHT_MARGIN = 0.02
#: Teams up to this size check robot pairs directly; larger ones use a k-d tree.
PAIRWISE_LIMIT = 48


_SQRT2 = math.sqrt(2.0)
#: Operands of the per-tick arithmetic as 0-d arrays: NumPy converts a Python number to an
#: array on every call (~0.3 µs, as much as the operation itself on a few robots); the
#: values, and so every result, are the same.
_ZERO = np.array(0.0)
_HALF = np.array(0.5)
_I = np.array(1j)
#: State columns (angle, x, y, ...) that make a pose (x, y, theta).
_POSE_COLUMNS = np.array([1, 2, 0])


def _complex_columns(rows: np.ndarray, first: int) -> np.ndarray:
    """Columns first, first + 1 of a C-ordered float array as one complex column (a view)."""
    return rows[:, first : first + 2].view(np.complex128)[:, 0]


class _Rows:
    """Column views of the robots' rows (the first n) of a (rows, 6) state array, made once
    so that a free-flight tick does not slice them again."""

    def __init__(self, state: np.ndarray, n: int):
        rows = state[:n]
        self.pose = rows[:, :3]  # angle, x, y
        self.theta, self.omega = rows[:, 0], rows[:, 5]
        self.xy, self.vxy = _complex_columns(rows, 1), _complex_columns(rows, 3)


@functools.cache
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of every pair i < j of n points."""
    return np.triu_indices(n, 1)


def _smallest_distance(points: np.ndarray) -> float:
    """Smallest distance between two of the points (complex x + iy)."""
    if len(points) <= PAIRWISE_LIMIT:
        i, j = _pairs(len(points))
        return float(np.minimum.reduce(np.abs(points[i] - points[j])))
    from scipy.spatial import cKDTree

    xy = np.column_stack((points.real, points.imag))
    return float(cKDTree(xy).query(xy, k=2)[0][:, 1].min())


@dataclass
class WorldConfig:
    arena: tuple[float, float] | None = (5.0, 5.0)  # width, height (m), centred; None = no walls
    physics_rate: float = 50.0  # Hz, fixed pymunk step
    obstacles: tuple[tuple[float, float, float, float], ...] = ()  # (xmin, ymin, xmax, ymax)
    odometry_noise: float = 0.0  # relative odometry error (std per metre / per radian)
    seed: int = 0
    robot_collisions: bool = True  # False: robots pass through each other (MobileSim's ghosts)


_ROBOT_CATEGORY = 0b10


class World:
    """Several AmigoBots in one pymunk space, advanced in fixed physics steps."""

    def __init__(self, config: WorldConfig | None = None):
        self.config = config = config if config is not None else WorldConfig()
        if config.physics_rate <= 0:
            raise ValueError("physics_rate must be > 0")
        self._dt = 1.0 / config.physics_rate
        # dt and 1/dt as 0-d operands (see _ZERO); dt also complex, for complex operands
        self._dt_a, self._inv_dt_a = np.array(self._dt), np.array(1.0 / self._dt)
        self._dt_c = np.array(complex(self._dt))
        self._steps = 0
        self._rng = np.random.default_rng(config.seed)
        self._noise_free = not config.odometry_noise > 0.0

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        space.collision_slop = 0.002
        # Fraction of overlap left after one second: remove ~40 % per 50 Hz step.
        space.collision_bias = 0.6**50
        space.iterations = 10
        self._space = space
        self._static: list[pymunk.Shape] = []
        if config.arena is not None:
            self._add_walls(*config.arena)
        for box in config.obstacles:
            self._add_box(*box)

        self._models: list[AmigoBotModel] = []
        self._bodies: list[pymunk.Body] = []
        self._filters: list[pymunk.ShapeFilter] = []
        z2 = np.zeros((0, 2))
        self._setpoint = z2.copy()
        self._cur = z2.copy()  # drive (v, ω) after limits
        self._maxes = z2.copy()
        self._negmax = z2.copy()  # -self._maxes, the lower clamp of a setpoint
        self._acc = z2.copy()
        self._dec = z2.copy()
        self._vel = z2.copy()  # measured (v, ω)
        self._odo = np.zeros((0, 3))  # integrated odometry (noise on)
        self._off = np.zeros((0, 3))  # odometry = off ∘ true pose (noise off)
        self._odometry_is_true = True  # every row of _off is zero
        self._last: tuple = (z2.copy(), z2.copy(), None)  # measured, applied, stall bits
        self._odo_bias = z2.copy()
        self._track = np.zeros(0)
        self._K = np.zeros((0, 3))
        self._setarr = np.zeros((0, 3))
        self._batch: _Batch | None = None
        self._rows: _Rows | None = None  # views of the robots' rows of self._batch.state
        self._S: np.ndarray | None = None  # see _state
        self._ramps: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}  # see _ramp
        self._reach_max = 0.0  # largest bounding radius of a robot's collision shape (m)
        self._vmax = 0.0  # fastest drive speed of any robot's model (m/s)
        self._gaps: tuple[float, float] | None = None  # see _nothing_can_touch
        self._retry = 0  # ticks before the gaps are worth measuring again
        self._boxes = np.array(config.obstacles, dtype=float).reshape(-1, 4)
        self._index_stale = False  # shape bounding boxes lag a free-flight tick
        self.free_flight = True
        """Allow the closed-form tick when nothing can touch (False: always step pymunk)."""
        self.free_ticks = 0
        """Ticks taken in free flight (for tests and benchmarks)."""

    # -- construction ---------------------------------------------------------------------
    def _add_walls(self, width: float, height: float) -> None:
        r = WALL_RADIUS
        hx, hy = width / 2.0 + r, height / 2.0 + r
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        body = self._space.static_body
        for k in range(4):
            seg = pymunk.Segment(body, corners[k], corners[(k + 1) % 4], r)
            self._static_shape(seg)

    def _add_box(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        if not (xmax > xmin and ymax > ymin):
            box = (xmin, ymin, xmax, ymax)
            raise ValueError(f"obstacle box needs xmax > xmin and ymax > ymin: {box}")
        verts = [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
        self._static_shape(pymunk.Poly(self._space.static_body, verts, radius=0.0))

    def _static_shape(self, shape: pymunk.Shape) -> None:
        shape.friction = 0.3
        shape.elasticity = 0.0
        self._space.add(shape)
        self._static.append(shape)

    def add_robot(self, pose: Sequence[float], model: AmigoBotModel = AMIGO_SH) -> int:
        """Add a robot at ``pose`` (x, y, theta); odometry starts there.  Returns its index."""
        x, y, th = (float(p) for p in pose)
        index = len(self._bodies)
        verts = model.outline()
        moment = pymunk.moment_for_poly(model.mass, verts, radius=ROBOT_SKIN)
        body = pymunk.Body(model.mass, moment)
        body.position = (x, y)
        body.angle = th
        shape = pymunk.Poly(body, verts, radius=ROBOT_SKIN)
        shape.friction = 0.3
        shape.elasticity = 0.0
        filt = pymunk.ShapeFilter(group=index + 1)
        if self.config.robot_collisions:
            shape.filter = filt
        else:
            shape.filter = pymunk.ShapeFilter(
                group=index + 1,
                categories=_ROBOT_CATEGORY,
                mask=pymunk.ShapeFilter.ALL_MASKS() ^ _ROBOT_CATEGORY,
            )
        self._space.add(body, shape)
        self._bodies.append(body)
        self._models.append(model)
        self._filters.append(filt)

        def row(a: np.ndarray, values) -> np.ndarray:
            return np.vstack([a, np.asarray(values, dtype=a.dtype).reshape(1, -1)])

        self._setpoint = row(self._setpoint, (0.0, 0.0))
        self._cur = row(self._cur, (0.0, 0.0))
        self._maxes = row(self._maxes, (model.max_speed, model.max_rot_speed))
        self._negmax = -self._maxes
        self._acc = row(self._acc, (model.accel, model.rot_accel))
        self._dec = row(self._dec, (model.decel, model.rot_decel))
        self._ramps = {}
        self._vel = row(self._vel, (0.0, 0.0))
        self._odo = row(self._odo, (x, y, th))
        self._off = row(self._off, (0.0, 0.0, 0.0))
        self._last = (row(self._last[0], (0.0, 0.0)), row(self._last[1], (0.0, 0.0)), None)
        bias = (
            self._rng.normal(0.0, self.config.odometry_noise, 2)
            if self.config.odometry_noise > 0
            else (0.0, 0.0)
        )
        self._odo_bias = row(self._odo_bias, bias)
        self._track = np.append(self._track, model.track)
        reach = max(math.hypot(*v) for v in verts) + ROBOT_SKIN
        self._reach_max = max(self._reach_max, reach)
        self._vmax = max(self._vmax, model.max_speed)
        self._K = row(self._K, (model.mass / self._dt, model.mass / self._dt, moment / self._dt))
        self._rebuild_buffers()
        return index

    def _rebuild_buffers(self) -> None:
        buf = pb.Buffer()
        pb.get_space_bodies(self._space, pb.BodyFields.BODY_ID, buf)
        ids = list(memoryview(buf.int_buf()).cast("P"))
        n = len(self._bodies)
        if ids[:n] != [b.id for b in self._bodies]:
            raise RuntimeError("pymunk body iteration order differs from robot order")
        self._setarr = np.zeros((len(ids), 3))
        self._batch = _Batch(self._space, len(ids), self._setarr)
        self._rows = _Rows(self._batch.state, n)
        self._S = None
        self._gaps, self._retry = None, 0

    # -- properties -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self._bodies)

    @property
    def time(self) -> float:
        return self._steps * self._dt

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def space(self) -> pymunk.Space:
        """The underlying pymunk space (read-only use, e.g. drawing)."""
        return self._space

    def model(self, index: int) -> AmigoBotModel:
        return self._models[index]

    # -- commands -------------------------------------------------------------------------
    def command(self, index: int, v: float, omega: float) -> None:
        """Velocity setpoint (m/s, rad/s); the drive ramps to it within the robot's limits."""
        self._setpoint[index, 0] = v
        self._setpoint[index, 1] = omega

    def command_all(self, v: np.ndarray, omega: np.ndarray) -> None:
        self._setpoint[:, 0] = v
        self._setpoint[:, 1] = omega

    def stop(self, index: int, emergency: bool = False) -> None:
        """STOP: setpoint 0, normal deceleration.  ESTOP (``emergency``): stop at once."""
        self._setpoint[index] = 0.0
        if emergency:
            self._cur[index] = 0.0
            body = self._bodies[index]
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            self._S = None
            self._gaps = None

    def set_limits(
        self,
        index: int,
        *,
        max_speed: float | None = None,
        max_rot_speed: float | None = None,
        accel: float | None = None,
        decel: float | None = None,
        rot_accel: float | None = None,
        rot_decel: float | None = None,
    ) -> None:
        """Per-robot limits (ARCOS SETV/SETRV/SETA/SETRA).  Values must be >= 0; each is
        clamped to the model's value, which is the absolute maximum.  ``None`` = unchanged."""
        m = self._models[index]
        for value, arr, col, top, what in (
            (max_speed, self._maxes, 0, m.max_speed, "max_speed"),
            (max_rot_speed, self._maxes, 1, m.max_rot_speed, "max_rot_speed"),
            (accel, self._acc, 0, m.accel, "accel"),
            (rot_accel, self._acc, 1, m.rot_accel, "rot_accel"),
            (decel, self._dec, 0, m.decel, "decel"),
            (rot_decel, self._dec, 1, m.rot_decel, "rot_decel"),
        ):
            if value is None:
                continue
            value = float(value)
            if not value >= 0.0:
                raise ValueError(f"{what} must be >= 0, got {value}")
            if what in ("accel", "decel", "rot_accel", "rot_decel") and value == 0.0:
                raise ValueError(f"{what} must be > 0")
            arr[index, col] = min(value, top)
        self._negmax = -self._maxes
        self._ramps = {}

    def limits(self, index: int) -> dict[str, float]:
        """The robot's current limits."""
        return {
            "max_speed": float(self._maxes[index, 0]),
            "max_rot_speed": float(self._maxes[index, 1]),
            "accel": float(self._acc[index, 0]),
            "rot_accel": float(self._acc[index, 1]),
            "decel": float(self._dec[index, 0]),
            "rot_decel": float(self._dec[index, 1]),
        }

    def set_pose(self, index: int, pose: Sequence[float]) -> None:
        """Teleport the TRUE pose (SIM_SET_POSE); odometry is unchanged."""
        x, y, th = (float(p) for p in pose)
        odo = self.odometry()[index] if self._noise_free else None
        body = self._bodies[index]
        body.position = (x, y)
        body.angle = th
        v = float(self._cur[index, 0])
        body.velocity = (v * math.cos(th), v * math.sin(th))
        body.angular_velocity = float(self._cur[index, 1])
        self._space.reindex_shapes_for_body(body)
        self._S = None
        self._gaps, self._retry = None, 0
        if odo is not None:
            self.set_odometry(index, odo)

    def set_odometry(self, index: int, pose: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Reset the dead-reckoned pose (SETO, or SETO with a pose)."""
        pose = [float(p) for p in pose]
        self._odo[index] = pose
        if self._noise_free:
            x, y, th = self.true_poses()[index]
            oth = pose[2] - th
            c, s = math.cos(oth), math.sin(oth)
            self._off[index] = (pose[0] - (c * x - s * y), pose[1] - (s * x + c * y), oth)
            self._odometry_is_true = not self._off.any()

    # -- stepping -------------------------------------------------------------------------
    def _state(self) -> np.ndarray:
        """(rows, 6) every body's angle, x, y, vx, vy, ω, exactly as pymunk would return them.

        Cached in ``_S`` until something touches the bodies (``set_pose``, ``stop``, adding
        a robot): after a pymunk tick it is the tick's last read, after a free-flight tick
        the state that tick wrote (see :meth:`_fly_free`)."""
        if self._S is None:
            self._S = self._batch.read()
        return self._S

    def _ramp(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, acc·t, dec·t) for a tick of m steps: t (m, 1, 1) the time after each step, the
        others (m, N, 2) how far each axis can ramp by then.  Kept until the limits change
        (``set_limits``, ``add_robot``), as most ticks have the same m."""
        ramp = self._ramps.get(m)
        if ramp is None:
            t = (np.arange(1, m + 1) * self._dt)[:, None, None]
            ramp = self._ramps[m] = (t, self._acc * t, self._dec * t)
        return ramp

    def _profile(self, m: int) -> np.ndarray:
        """(m, N, 2) drive (v, ω) after each of the next m steps (closed form of the ramp).

        An axis ramps towards its clamped target at its acceleration, or at its deceleration
        when it slows down; an axis whose target has the opposite sign (``flip``) first
        decelerates to zero, then accelerates: those rows are replaced at the end, so the
        ramp computed for them before does not matter."""
        t, acc_t, dec_t = self._ramp(m)
        cur = self._cur
        tgt = np.minimum(np.maximum(self._setpoint, self._negmax), self._maxes)
        flip = cur * tgt < _ZERO
        slowing = np.abs(tgt) < np.abs(cur)
        rt = np.where(slowing, dec_t, acc_t)
        p = np.minimum(tgt - cur, rt)
        np.maximum(p, np.negative(rt, out=rt), out=p)
        p += cur
        if np.count_nonzero(flip):
            dec, t0 = self._dec, np.abs(cur) / self._dec
            first = cur - np.sign(cur) * dec * t
            second = np.sign(tgt) * np.minimum(np.abs(tgt), self._acc * (t - t0))
            p = np.where(flip, np.where(t < t0, first, second), p)
        return p

    def step(self, duration: float) -> None:
        """Advance by ``round(duration/dt)`` physics steps."""
        m = int(round(duration / self._dt))
        if m <= 0:
            return
        n, dt, space = len(self._bodies), self._dt, self._space
        if n == 0:
            for _ in range(m):
                space.step(dt)
            self._steps += m
            return
        prof = self._profile(m)
        if self.free_flight:
            state = self._state()
            if self._nothing_can_touch(state, prof):
                self._fly_free(state, prof)
                return
        self._pymunk_steps(prof)

    def _pymunk_steps(self, prof: np.ndarray) -> None:
        """The tick as ``len(prof)`` pymunk steps, each driving the bodies to the profile."""
        m = len(prof)
        n, dt, space = len(self._bodies), self._dt, self._space
        self._index_stale = False
        self._gaps = None  # contacts may change speeds: measure afresh before flying free
        vp = list(prof[:, :, 0])
        wp = list(prof[:, :, 1])
        half = list(prof[:, :, 1] * (dt / 2.0))
        before = self._cur
        K = self._K
        F = self._setarr[:n]
        Fx, Fy, Ft = F[:, 0], F[:, 1], F[:, 2]
        batch = self._batch
        read, write = batch.read, batch.write
        cp_step, cp_space = pb.lib.cpSpaceStep, space._space
        tmp = np.empty(n)
        ang = np.empty(n)
        dt_a = self._dt_a
        s = self._state()
        start = s[:n, :3].copy()  # angle, x, y
        prev = start
        th, om, vel = s[:n, 0], s[:n, 5], s[:n, 3:6]
        for j in range(m):
            if j:
                s2 = read()
                if s2 is not s:  # the buffer moved (only on the first read after a rebuild)
                    s = s2
                    th, om, vel = s[:n, 0], s[:n, 5], s[:n, 3:6]
                if j == m - 1:
                    prev = s[:n, :3].copy()
            np.multiply(om, dt_a, out=ang)
            ang += th
            ang += half[j]
            v = vp[j]
            np.cos(ang, out=tmp)
            np.multiply(tmp, v, out=Fx)
            np.sin(ang, out=tmp)
            np.multiply(tmp, v, out=Fy)
            Ft[:] = wp[j]
            F -= vel
            F *= K
            write()
            if j:
                # Space.step minus its Python bookkeeping (no callbacks, adds or removes
                # can be pending here: the first step of the call went through Space.step).
                cp_step(cp_space, dt)
            else:
                space.step(dt)
        self._steps += m
        self._S = s = read()
        end = s[:n, :3].copy()
        self._cur = prof[-1].copy()
        applied = prof[-2] if m > 1 else before
        self._measure(prev, end, applied)
        if not self._noise_free:
            self._odometry(start, end)

    def _nothing_can_touch(self, state: np.ndarray, prof: np.ndarray) -> bool:
        """True when no robot can reach a wall, an obstacle or (with robot collisions on)
        another robot during this tick.

        Like a Verlet skin: the smallest gaps between the robots' bounding circles, and
        between them and the static shapes, are measured now and then, and each tick
        spends them by the farthest a robot can move in it (two robots close a pair gap
        twice as fast). A fresh measurement is taken only when a budget runs out, or after
        a tick that pymunk stepped (contacts may have changed the speeds)."""
        m, dt = len(prof), self._dt
        if self._gaps is not None:  # free flight kept every speed within the drive's
            if self._spend(*self._gaps, m * dt * self._vmax):
                return True
        elif self._retry > 0:
            self._retry -= 1
            return False
        state = state[: len(self._bodies)]
        speed = float(np.maximum.reduce(np.abs(state[:, 3:5]), axis=None)) * _SQRT2
        travel = dt * (max(speed, self._vmax) + (m - 1) * self._vmax)
        return self._spend(*self._measure_gaps(state), travel)

    def _spend(self, pair: float, static: float, travel: float) -> bool:
        """Spend the gaps by this tick's travel; True (and the rest kept) if both remain.
        Otherwise forget them and wait the ticks they need to reopen before measuring
        again: they cannot reopen faster than the robots can move apart."""
        pair -= 2.0 * travel
        static -= travel
        if pair > 0.0 and static > 0.0:
            self._gaps = (pair, static)
            return True
        self._gaps = None
        self._retry = int(max(-pair / (2.0 * travel), -static / travel, 0.0))
        return False

    def _measure_gaps(self, state: np.ndarray) -> tuple[float, float]:
        """(smallest gap between two robots, smallest gap to a wall or obstacle), in metres,
        each robot a circle of the largest bounding radius plus the free-flight margin."""
        r = self._reach_max + FREE_FLIGHT_MARGIN
        x, y = state[:, 1], state[:, 2]
        static = math.inf
        arena = self.config.arena
        if arena is not None:
            far_x, far_y = np.maximum.reduce(np.abs(state[:, 1:3])).tolist()
            static = min(arena[0] / 2.0 - far_x, arena[1] / 2.0 - far_y) - r
        if len(self._boxes):
            b = self._boxes
            dx = np.maximum(np.maximum(b[:, 0] - x[:, None], x[:, None] - b[:, 2]), 0.0)
            dy = np.maximum(np.maximum(b[:, 1] - y[:, None], y[:, None] - b[:, 3]), 0.0)
            static = min(static, float(np.hypot(dx, dy).min()) - r)
        pair = math.inf
        if self.config.robot_collisions and len(x) > 1:
            pair = _smallest_distance(_complex_columns(state, 1)) - 2.0 * r
        return pair, static

    def _fly_free(self, state: np.ndarray, prof: np.ndarray) -> None:
        """The tick's physics steps in closed form (see the module docstring).

        Step j first moves each body with the velocity of step j − 1 (the current one for
        j = 0), then sets its velocity to v_j along the mid-step heading of the next step,
        exactly as ``_pymunk_steps`` drives pymunk. Positions are complex numbers x + iy.

        The result is written to every body from ``self._batch.state`` (the rows of any
        other body as they were read), which then stays the cached state: pymunk returns
        the written values exactly, except that it turns a position of -0.0 into +0.0.  A
        position here is never -0.0: it starts as pymunk's or as a previous tick's, and
        a sum is -0.0 only if both terms are."""
        m, dt, dt_c = len(prof), self._dt_a, self._dt_c
        batch, rows = self._batch, self._rows
        if state is not batch.state:
            batch.state[:] = state
        xy, vxy = rows.xy, rows.vxy
        v, w = prof[:, :, 0], prof[:, :, 1]
        start = None if self._noise_free else rows.pose.copy()
        theta0 = rows.theta + rows.omega * dt  # heading after step 0's position update
        turned = np.add.accumulate(w)  # cumulative sums over the steps
        mid = theta0 + dt * (turned - _HALF * w)  # heading in the middle of each next step
        vel = v * np.exp(_I * mid)
        xy += dt_c * vxy  # step 0 moves with the velocity the tick started with
        if m > 1:
            xy += dt_c * np.add.reduce(vel[:-1])
            np.add(theta0, dt * turned[-2], out=rows.theta)
        else:
            rows.theta[:] = theta0
        vxy[:] = vel[-1]
        rows.omega[:] = w[-1]
        batch.write_state()
        self._S = batch.state
        self._index_stale = True
        self._steps += m
        self.free_ticks += 1
        applied = prof[-2] if m > 1 else self._cur
        self._cur = prof[-1].copy()
        # Nothing touched: the motion measured over the last step is the drive's exactly.
        self._vel[:] = applied
        self._last = (self._vel, applied, None)  # read-only until the next step replaces it
        if start is not None:
            self._odometry(start, rows.pose.copy())

    def _measure(self, prev: np.ndarray, end: np.ndarray, applied: np.ndarray) -> None:
        d = end - prev
        d *= self._inv_dt_a
        mid = end[:, 0] + prev[:, 0]
        mid *= _HALF
        vel = self._vel
        v = d[:, 1] * np.cos(mid)
        v += d[:, 2] * np.sin(mid)
        vel[:, 0] = v
        vel[:, 1] = d[:, 0]
        self._last = (vel.copy(), applied.copy(), None)
        # In free space the motion is exactly the drive's; only contacts make them differ.
        if np.maximum.reduce(np.abs(vel - applied), axis=None) <= 1e-6:
            return
        # A blocked axis cannot keep ramping: the drive falls back to the measured speed (but
        # keeps pushing gently, STALL_PUSH), so backing off or turning away responds at once.
        sa = np.sign(applied)
        got = vel * sa
        blocked = (np.abs(applied) > 1e-3) & (got < 0.5 * np.abs(applied))
        cur = self._cur
        blocked &= np.sign(cur) == sa
        if blocked.any():
            floor = np.maximum(np.maximum(got, 0.0), STALL_PUSH) * sa
            self._cur = np.where(blocked & (np.abs(cur) > np.abs(floor)), floor, cur)

    def _odometry(self, start: np.ndarray, end: np.ndarray) -> None:
        d = end - start
        c0, s0 = np.cos(start[:, 0]), np.sin(start[:, 0])
        fx = c0 * d[:, 1] + s0 * d[:, 2]  # displacement in the start frame
        fy = c0 * d[:, 2] - s0 * d[:, 1]
        dth = d[:, 0]
        sigma = self.config.odometry_noise
        if sigma > 0.0:
            noise = self._rng.standard_normal((len(fx), 2))
            ks = 1.0 + self._odo_bias[:, 0] + sigma * noise[:, 0]
            fx = fx * ks
            fy = fy * ks
            dth = dth * (1.0 + self._odo_bias[:, 1] + sigma * noise[:, 1])
        odo = self._odo
        c, s = np.cos(odo[:, 2]), np.sin(odo[:, 2])
        odo[:, 0] += c * fx - s * fy
        odo[:, 1] += s * fx + c * fy
        odo[:, 2] += dth

    # -- queries --------------------------------------------------------------------------
    def true_poses(self) -> np.ndarray:
        """(N, 3) true x, y, theta (theta continuous, not wrapped)."""
        n = len(self._bodies)
        if n == 0:
            return np.zeros((0, 3))
        return self._state()[:n].take(_POSE_COLUMNS, axis=1)

    def velocities(self) -> np.ndarray:
        """(N, 2) measured v, ω over the last physics step (≈0 when blocked)."""
        return self._vel.copy()

    def setpoints(self) -> np.ndarray:
        """(N, 2) commanded v, ω (before limits)."""
        return self._setpoint.copy()

    def drive(self) -> np.ndarray:
        """(N, 2) the drive's current v, ω (after the ramp and limits, before contacts)."""
        return self._cur.copy()

    def observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(odometry, velocities, true poses): what a controller loop asks every tick, with
        the true poses gathered once for both."""
        true = self.true_poses()
        odo = self._odometry_from(true)
        return (odo.copy() if odo is true else odo), self.velocities(), true

    def odometry(self) -> np.ndarray:
        """(N, 3) dead-reckoned x, y, theta."""
        return self._odometry_from(self.true_poses() if self._noise_free else None)

    def _odometry_from(self, t: np.ndarray | None) -> np.ndarray:
        """Odometry given the true poses ``t`` (unused with noise on); may return ``t``."""
        if not self._noise_free:
            return self._odo.copy()
        if self._odometry_is_true:  # no SETO since the start: odometry = true pose
            return t
        off = self._off
        c, s = np.cos(off[:, 2]), np.sin(off[:, 2])
        out = np.empty_like(t)
        out[:, 0] = c * t[:, 0] - s * t[:, 1] + off[:, 0]
        out[:, 1] = s * t[:, 0] + c * t[:, 1] + off[:, 1]
        out[:, 2] = t[:, 2] + off[:, 2]
        return out

    def wheel_speeds(self) -> np.ndarray:
        """(N, 2) measured left, right wheel speeds (m/s), track ``model.track``."""
        half = self._track * 0.5
        v, w = self._vel[:, 0], self._vel[:, 1]
        return np.stack((v - w * half, v + w * half), 1)

    def stalled(self) -> np.ndarray:
        """(N, 2) bool left/right stall over the last physics step."""
        vel, applied, stall = self._last
        if stall is None:
            half = self._track * 0.5
            av, aw = applied[:, 0], applied[:, 1] * half
            mv, mw = vel[:, 0], vel[:, 1] * half
            cmd = np.stack((av - aw, av + aw), 1)
            meas = np.stack((mv - mw, mv + mw), 1)
            mag = np.abs(cmd)
            stall = (mag > STALL_MIN_SPEED) & (meas * np.sign(cmd) < 0.5 * mag)
            self._last = (vel, applied, stall)
        return stall.copy()

    def sonar(self, index: int) -> np.ndarray:
        """(8,) sonar ranges (m) of robot ``index``."""
        if self._index_stale:  # free flight moved the bodies without re-indexing shapes
            for b in self._bodies:
                self._space.reindex_shapes_for_body(b)
            self._index_stale = False
        body = self._bodies[index]
        pose = (body.position.x, body.position.y, body.angle)
        return cast_sonar(self._space, pose, self._models[index], self._filters[index])

    def sonar_all(self) -> np.ndarray:
        """(N, 8) sonar ranges of every robot."""
        if not self._bodies:
            return np.zeros((0, 8))
        return np.stack([self.sonar(i) for i in range(len(self._bodies))])
