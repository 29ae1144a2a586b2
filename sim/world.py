"""A pymunk world of AmigoBots: walled arena, box obstacles, collisions, drive limits, odometry.

See ``docs/simulator.md`` for the model.  Each physics step reads every body's state with one
``pymunk.batch.get_space_bodies`` call, drives the bodies with a few vectorised numpy
operations and one ``pymunk.batch.set_space_bodies`` call, then calls ``Space.step``: no
per-robot Python code, pymunk's public API only.

How the drive reaches pymunk: the drive's (v, ω) becomes the body velocity
``v·(cos φ, sin φ)`` and angular velocity ``ω`` through a one-step force and torque
(``F = m·(v_des − v_body)/dt``), so the contact solver can still cancel the part that pushes
into a wall or another robot.  Chipmunk integrates positions before velocities, so the motion
lags the drive by one physics step (20 ms at 50 Hz); φ is the mid-step heading of the step in
which the velocity is used, which makes free-space motion the exact unicycle midpoint rule.
"""

from __future__ import annotations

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
_READ_WIDTH = pb.get_body_layout(_READ).float_stride
"""Floats per body of a read: angle, x, y, vx, vy, ω (in that order, see `_columns`)."""


def _columns() -> tuple[int, int, int, int]:
    """(angle, position, velocity, angular velocity) offsets of a read row, from pymunk."""
    layout = pb.get_body_layout(_READ)
    return tuple(
        layout[f][0]
        for f in (
            pb.BodyFields.ANGLE,
            pb.BodyFields.POSITION,
            pb.BodyFields.VELOCITY,
            pb.BodyFields.ANGULAR_VELOCITY,
        )
    )


if _columns() != (0, 1, 3, 5) or pb.get_body_layout(_WRITE).float_stride != 3:
    raise ImportError("pymunk.batch lays out body fields differently from what sim.world reads")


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
#: Teams of at least this many robots find contacts with a spatial hash, smaller ones with
#: pymunk's default bounding-box tree (which small runs, such as the examples, were made with:
#: the two order contacts differently, so contact-heavy runs differ).
HASH_FROM = 100
#: Cell size (m) of the spatial hash that finds touching shapes: about a body's diameter.
HASH_CELL = 0.5
#: Hash cells per robot (Chipmunk's guide: about ten times the number of objects).
HASH_CELLS_PER_BODY = 10
#: (v m/s, ω rad/s) a blocked drive keeps pushing with.
STALL_PUSH = np.array([0.05, 0.2])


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
        self._acc = z2.copy()
        self._dec = z2.copy()
        self._vel = z2.copy()  # measured (v, ω)
        self._odo = np.zeros((0, 3))  # integrated odometry (noise on)
        self._off = np.zeros((0, 3))  # odometry = off ∘ true pose (noise off)
        self._last: tuple = (z2.copy(), z2.copy(), None)  # measured, applied, stall bits
        self._odo_bias = z2.copy()
        self._track = np.zeros(0)
        self._K = np.zeros((0, 3))  # mass/dt, mass/dt, moment/dt: force per velocity error
        self._force = np.zeros((0, 3))  # fx, fy, torque of every body, written each step
        self._read_buf = pb.Buffer()
        self._write_buf = pb.Buffer()
        self._S: np.ndarray | None = None  # see _state
        self._new: list[tuple] = []  # robots added since the last _sync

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

        bias = (
            self._rng.normal(0.0, self.config.odometry_noise, 2)
            if self.config.odometry_noise > 0
            else (0.0, 0.0)
        )
        self._new.append((x, y, th, model, moment, *bias))
        self._S = None
        return index

    def _sync(self) -> None:
        """Give the robots added since the last call their rows of the per-robot arrays, in
        one go (a row at a time would make adding N robots cost N²)."""
        if not self._new:
            return
        new, self._new = self._new, []
        x, y, th, models, moments, bx, by = zip(*new, strict=True)
        zero2 = np.zeros((len(new), 2))

        def grow(a: np.ndarray, rows) -> np.ndarray:
            return np.concatenate((a, np.asarray(rows, dtype=float).reshape(len(new), -1)))

        self._setpoint = grow(self._setpoint, zero2)
        self._cur = grow(self._cur, zero2)
        self._maxes = grow(self._maxes, [(m.max_speed, m.max_rot_speed) for m in models])
        self._acc = grow(self._acc, [(m.accel, m.rot_accel) for m in models])
        self._dec = grow(self._dec, [(m.decel, m.rot_decel) for m in models])
        self._vel = grow(self._vel, zero2)
        self._odo = grow(self._odo, np.column_stack((x, y, th)))
        self._off = grow(self._off, np.zeros((len(new), 3)))
        self._last = (grow(self._last[0], zero2), grow(self._last[1], zero2), None)
        self._odo_bias = grow(self._odo_bias, np.column_stack((bx, by)))
        self._track = grow(self._track[:, None], [m.track for m in models])[:, 0]
        mass = np.array([m.mass for m in models]) / self._dt
        self._K = grow(self._K, np.column_stack((mass, mass, np.array(moments) / self._dt)))
        ids = self._body_ids()  # the robots first, then pymunk's own static body
        if ids[: len(self._bodies)] != [b.id for b in self._bodies]:
            raise RuntimeError("pymunk body iteration order differs from robot order")
        self._force = np.zeros((len(ids), 3))  # the rows of other bodies stay 0
        self._write_buf.set_float_buf(self._force)
        if len(self._bodies) >= HASH_FROM:
            # Bodies of one size: a spatial hash of cells about one body across finds the
            # pairs that may touch in time linear in N (at 10 000 robots a quarter of the
            # bounding-box tree's time).
            self._space.use_spatial_hash(HASH_CELL, HASH_CELLS_PER_BODY * len(self._bodies))

    def _body_ids(self) -> list[int]:
        """Ids of the space's bodies in the order pymunk.batch reads and writes them."""
        buf = pb.Buffer()
        pb.get_space_bodies(self._space, pb.BodyFields.BODY_ID, buf)
        return list(memoryview(buf.int_buf()).cast("P"))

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
        self._sync()
        self._setpoint[index, 0] = v
        self._setpoint[index, 1] = omega

    def command_all(self, v: np.ndarray, omega: np.ndarray) -> None:
        self._sync()
        self._setpoint[:, 0] = v
        self._setpoint[:, 1] = omega

    def stop(self, index: int, emergency: bool = False) -> None:
        """STOP: setpoint 0, normal deceleration.  ESTOP (``emergency``): stop at once."""
        self._sync()
        self._setpoint[index] = 0.0
        if emergency:
            self._cur[index] = 0.0
            body = self._bodies[index]
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            self._S = None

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
        self._sync()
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

    def limits(self, index: int) -> dict[str, float]:
        """The robot's current limits."""
        self._sync()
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
        self._sync()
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
        if odo is not None:
            self.set_odometry(index, odo)

    def set_odometry(self, index: int, pose: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Reset the dead-reckoned pose (SETO, or SETO with a pose)."""
        self._sync()
        pose = [float(p) for p in pose]
        self._odo[index] = pose
        if self._noise_free:
            x, y, th = self.true_poses()[index]
            oth = pose[2] - th
            c, s = math.cos(oth), math.sin(oth)
            self._off[index] = (pose[0] - (c * x - s * y), pose[1] - (s * x + c * y), oth)

    # -- stepping -------------------------------------------------------------------------
    def _read(self) -> np.ndarray:
        """(N, 6) every robot's angle, x, y, vx, vy, ω, read from pymunk now (a new array)."""
        return self._peek().copy()

    def _peek(self) -> np.ndarray:
        """`_read` as a view of the read buffer, valid until the next read."""
        buf = self._read_buf
        buf.clear()
        pb.get_space_bodies(self._space, _READ, buf)
        rows = np.frombuffer(buf.float_buf()).reshape(-1, _READ_WIDTH)
        return rows[: len(self._bodies)]

    def _state(self) -> np.ndarray:
        """The last `_read`, kept until something moves the bodies (a step, `set_pose`,
        `stop`, adding a robot)."""
        self._sync()
        if self._S is None:
            self._S = self._read()
        return self._S

    def _profile(self, m: int) -> np.ndarray:
        """(m, N, 2) drive (v, ω) after each of the next m steps (closed form of the ramp).

        An axis ramps towards its clamped target at its acceleration, or at its deceleration
        when it slows down; an axis whose target has the opposite sign (``flip``) first
        decelerates to zero, then accelerates: those rows are replaced at the end, so the
        ramp computed for them before does not matter."""
        t = (np.arange(1, m + 1) * self._dt)[:, None, None]
        cur = self._cur
        tgt = np.minimum(np.maximum(self._setpoint, -self._maxes), self._maxes)
        flip = cur * tgt < 0.0
        rt = np.where(np.abs(tgt) < np.abs(cur), self._dec, self._acc) * t
        p = cur + np.minimum(np.maximum(tgt - cur, -rt), rt)
        if flip.any():
            dec, t0 = self._dec, np.abs(cur) / self._dec
            first = cur - np.sign(cur) * dec * t
            second = np.sign(tgt) * np.minimum(np.abs(tgt), self._acc * (t - t0))
            p = np.where(flip, np.where(t < t0, first, second), p)
        return p

    def step(self, duration: float) -> None:
        """Advance by ``round(duration/dt)`` physics steps."""
        self._sync()
        m = int(round(duration / self._dt))
        if m <= 0:
            return
        dt, space = self._dt, self._space
        if not self._bodies:
            for _ in range(m):
                space.step(dt)
            self._steps += m
            return
        prof = self._profile(m)
        before = self._cur
        force, K = self._force[: len(self._bodies)], self._K
        drive = prof[:, :, [0, 0, 1]]  # per step (v, v, ω): times (cos φ, sin φ, 1) below
        half_turn = prof[:, :, 1] * (dt / 2.0)
        trig = np.ones_like(force)
        s = start = self._state()
        prev = start
        for j in range(m):
            if j:
                s = self._peek()
            if j == m - 1:
                prev = s[:, :3].copy()
            heading = s[:, 5] * dt
            heading += s[:, 0]
            heading += half_turn[j]  # mid-step heading
            np.cos(heading, out=trig[:, 0])
            np.sin(heading, out=trig[:, 1])
            np.multiply(trig, drive[j], out=force)
            force -= s[:, 3:6]
            force *= K
            pb.set_space_bodies(space, _WRITE, self._write_buf)
            space.step(dt)
        self._steps += m
        self._S = end = self._read()
        self._cur = prof[-1].copy()
        self._measure(prev[:, :3], end[:, :3], prof[-2] if m > 1 else before)
        if not self._noise_free:
            self._odometry(start[:, :3], end[:, :3])

    def _measure(self, prev: np.ndarray, end: np.ndarray, applied: np.ndarray) -> None:
        d = end - prev
        d *= 1.0 / self._dt
        mid = end[:, 0] + prev[:, 0]
        mid *= 0.5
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
        self._sync()
        n = len(self._bodies)
        if n == 0:
            return np.zeros((0, 3))
        return self._state()[:, [1, 2, 0]]

    def velocities(self) -> np.ndarray:
        """(N, 2) measured v, ω over the last physics step (≈0 when blocked)."""
        self._sync()
        return self._vel.copy()

    def setpoints(self) -> np.ndarray:
        """(N, 2) commanded v, ω (before limits)."""
        self._sync()
        return self._setpoint.copy()

    def drive(self) -> np.ndarray:
        """(N, 2) the drive's current v, ω (after the ramp and limits, before contacts)."""
        self._sync()
        return self._cur.copy()

    def observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(odometry, velocities, true poses): what a controller loop asks every tick, with
        the true poses gathered once for both."""
        true = self.true_poses()
        odo = self._odometry_from(true)
        return (odo.copy() if odo is true else odo), self.velocities(), true

    def odometry(self) -> np.ndarray:
        """(N, 3) dead-reckoned x, y, theta."""
        self._sync()
        return self._odometry_from(self.true_poses() if self._noise_free else None)

    def _odometry_from(self, t: np.ndarray | None) -> np.ndarray:
        """Odometry given the true poses ``t`` (unused with noise on); may return ``t``."""
        if not self._noise_free:
            return self._odo.copy()
        if not self._off.any():  # no SETO since the start: odometry = true pose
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
        self._sync()
        half = self._track * 0.5
        v, w = self._vel[:, 0], self._vel[:, 1]
        return np.stack((v - w * half, v + w * half), 1)

    def stalled(self) -> np.ndarray:
        """(N, 2) bool left/right stall over the last physics step."""
        self._sync()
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
        self._sync()
        body = self._bodies[index]
        pose = (body.position.x, body.position.y, body.angle)
        return cast_sonar(self._space, pose, self._models[index], self._filters[index])

    def sonar_all(self) -> np.ndarray:
        """(N, 8) sonar ranges of every robot."""
        if not self._bodies:
            return np.zeros((0, 8))
        return np.stack([self.sonar(i) for i in range(len(self._bodies))])
