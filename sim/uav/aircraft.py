"""Fixed-wing guidance model (Beard & McLain ch. 9, variant B) with sensors and battery.

States: north/east (m from home), height above the home field h (m), heading psi, flight-path
angle gamma, airspeed Va, roll phi. The autopilot commands roll, flight-path angle and airspeed:

    phi' = b_phi (phi_c - phi),  gamma' = b_gamma (gamma_c - gamma),  Va' = b_Va (Va_c - Va)
    psi' = g/Va tan(phi)  (coordinated turn),  [n', e'] = Va cos(gamma) [cos psi, sin psi] + wind,
    h' = Va sin(gamma)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.angles import wrap_angle

G = 9.80665
EARTH_R = 6378137.0
P0 = 101325.0

DEFAULT_HOME = (40.2338, -111.6585)  # a Provo-like field
DEFAULT_FIELD_ELEV = 1400.0


def ne_to_latlon(n: float, e: float, home: tuple[float, float]) -> tuple[float, float]:
    lat0, lon0 = home
    lat = lat0 + math.degrees(n / EARTH_R)
    lon = lon0 + math.degrees(e / (EARTH_R * math.cos(math.radians(lat0))))
    return lat, lon


def latlon_to_ne(lat: float, lon: float, home: tuple[float, float]) -> tuple[float, float]:
    lat0, lon0 = home
    n = math.radians(lat - lat0) * EARTH_R
    e = math.radians(lon - lon0) * EARTH_R * math.cos(math.radians(lat0))
    return n, e


def std_pressure(h_msl: float) -> float:
    return P0 * (1.0 - 2.25577e-5 * h_msl) ** 5.25588


def wrap(a: float) -> float:
    """`a` wrapped into (-pi, pi] as a float (the project's one rule, controllers.angles)."""
    return float(wrap_angle(a))


_SOC = np.array([0.0, 0.04, 0.15, 0.23, 0.5, 0.8, 1.0])
_CELL_V = np.array([3.0, 3.09, 3.30, 3.46, 3.74, 3.95, 4.173])


@dataclass
class AirframeParams:
    b_phi: float = 5.0
    b_gamma: float = 2.0
    b_va: float = 1.0
    phi_max: float = math.radians(35)
    gamma_max: float = math.radians(10)
    va_min: float = 9.0
    va_max: float = 20.0
    cells: int = 3
    capacity_ah: float = 2.2
    r_internal: float = 0.05


@dataclass
class Aircraft:
    """One simulated aircraft with its sensors; `step(dt, phi_c, gamma_c, va_c, throttle)`."""

    home: tuple[float, float] = DEFAULT_HOME
    field_elev: float = DEFAULT_FIELD_ELEV
    wind: tuple[float, float] = (0.0, 0.0)
    seed: int = 0
    n: float = 0.0
    e: float = 0.0
    h: float = 0.0
    psi: float = 0.0
    gamma: float = 0.0
    va: float = 0.0
    phi: float = 0.0
    throttle: float = 0.0
    on_ground: bool = True
    params: AirframeParams = field(default_factory=AirframeParams)
    gps_available: bool = True
    sensor_faults: set = field(default_factory=set)
    soc: float = 1.0
    t: float = 0.0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.gps_err = self.rng.normal(0, 2.0, 3)
        self.baro_bias = float(self.rng.uniform(-300, 300))  # weather offset, Pa
        self.diff_bias = 20.0 + float(self.rng.normal(0, 2))
        self.p_ref = std_pressure(self.field_elev)  # not yet zeroed: standard day
        self.diff_offset = 0.0
        self.pressure_zeroed = False
        self.chi = self.psi
        self.vg = 0.0
        self.current = 0.0
        self.airborne_time = 0.0

    # --- dynamics ------------------------------------------------------------------------
    def step(self, dt: float, phi_c: float, gamma_c: float, va_c: float, throttle: float) -> None:
        p = self.params
        self.t += dt
        self.throttle = min(max(throttle, 0.0), 1.0)
        self.current = 0.8 + 14.0 * self.throttle
        self.soc = max(0.0, self.soc - self.current * dt / 3600.0 / p.capacity_ah)
        self._gps_step(dt)
        if self.on_ground:
            self.va = max(0.0, self.va - 4.0 * dt)
            self.phi = self.gamma = 0.0
            self.h = 0.0
            self.vg = self.va
            self.n += self.va * math.cos(self.psi) * dt
            self.e += self.va * math.sin(self.psi) * dt
            return
        self.airborne_time += dt
        phi_c = min(max(phi_c, -p.phi_max), p.phi_max)
        gamma_c = min(max(gamma_c, -p.gamma_max * 1.5), p.gamma_max * 1.5)
        va_c = min(max(va_c, p.va_min), p.va_max)
        self.phi += p.b_phi * (phi_c - self.phi) * dt
        self.gamma += p.b_gamma * (gamma_c - self.gamma) * dt
        self.va += p.b_va * (va_c - self.va) * dt
        va = max(self.va, 1.0)
        self.psi = (self.psi + G / va * math.tan(self.phi) * dt) % (2 * math.pi)
        vn = va * math.cos(self.gamma) * math.cos(self.psi) + self.wind[0]
        ve = va * math.cos(self.gamma) * math.sin(self.psi) + self.wind[1]
        self.n += vn * dt
        self.e += ve * dt
        self.h += va * math.sin(self.gamma) * dt
        self.vg = math.hypot(vn, ve)
        if self.vg > 0.1:
            self.chi = math.atan2(ve, vn) % (2 * math.pi)
        if self.h <= 0.0:
            self.h = 0.0
            self.on_ground = True
            self.phi = self.gamma = 0.0

    def launch(self, va: float = 11.0) -> None:
        """Hand launch: airborne at `va` m/s, wings level."""
        self.on_ground = False
        self.va = va
        self.h = max(self.h, 0.5)

    def _gps_step(self, dt: float) -> None:
        k = 1.0 / 1100.0
        sig = np.array([0.21, 0.21, 0.40]) * math.sqrt(dt)
        self.gps_err = math.exp(-k * dt) * self.gps_err + self.rng.normal(0, 1, 3) * sig

    # --- sensors -------------------------------------------------------------------------
    @property
    def gps_fix(self) -> bool:
        return self.gps_available and "gps" not in self.sensor_faults

    def true_latlon(self) -> tuple[float, float]:
        return ne_to_latlon(self.n, self.e, self.home)

    def gps_latlon(self) -> tuple[float, float]:
        if not self.gps_fix:
            return (float("nan"), float("nan"))
        return ne_to_latlon(self.n + self.gps_err[0], self.e + self.gps_err[1], self.home)

    def gps_alt_msl(self) -> float:
        return self.field_elev + self.h + float(self.gps_err[2])

    def static_pressure(self) -> float:
        if "abs_pressure" in self.sensor_faults:
            return 0.0
        return (
            std_pressure(self.field_elev + self.h)
            + self.baro_bias
            + float(self.rng.normal(0, 10.0))
        )

    def air_density(self) -> float:
        return 1.225 * (std_pressure(self.field_elev + self.h) / P0) ** (1 / 1.235)

    def baro_alt(self) -> float:
        """Altitude above the pressure reference (m): (P_ref - P) / (rho g)."""
        return (self.p_ref - self.static_pressure()) / (self.air_density() * G)

    def diff_pressure(self) -> float:
        if "diff_pressure" in self.sensor_faults:
            return -50.0
        q = 0.5 * self.air_density() * self.va**2
        return q + self.diff_bias + float(self.rng.normal(0, 2.0))

    def measured_airspeed(self) -> float:
        q = self.diff_pressure() - self.diff_offset
        return math.sqrt(2 * max(q, 0.0) / self.air_density())

    def zero_pressure(self) -> None:
        self.p_ref = float(np.mean([self.static_pressure() for _ in range(20)]))
        self.diff_offset = float(np.mean([self.diff_pressure() for _ in range(20)]))
        self.pressure_zeroed = True

    def battery_voltage(self) -> float:
        cell = float(np.interp(self.soc, _SOC, _CELL_V))
        return self.params.cells * cell - self.current * self.params.r_internal

    def sensor_bits(self) -> int:
        """Good/bad bitmask over Sensor bits (range tests plus injected faults)."""
        from drivers.commbox.packets import Sensor

        good = 0
        checks = {
            Sensor.GYROS: "gyros" not in self.sensor_faults,
            Sensor.ACCELEROMETERS: "accelerometers" not in self.sensor_faults,
            Sensor.ABS_PRESSURE: 30000.0 < self.static_pressure() < 110000.0,
            Sensor.DIFF_PRESSURE: -10.0 < self.diff_pressure() - self.diff_offset < 2000.0,
            Sensor.GPS: self.gps_fix,
            Sensor.TEMPERATURE: "temperature" not in self.sensor_faults,
            Sensor.ATTITUDE: "attitude" not in self.sensor_faults,
        }
        for bit, ok in checks.items():
            if ok:
                good |= 1 << int(bit)
        return good
