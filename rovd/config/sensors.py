"""The serial sensors of paper Table V: port, line speed, staleness and protocol options.

Each ``[sensors.<name>]`` table configures one driver in ``drivers/``; ``driver_kwargs()`` is
what the driver's constructor takes. ``stale_after_s`` and ``frozen_after_s`` (and the KVH's
``frozen_motion``) are not the driver's: they are the sensor's freshness rule, applied in one
place (``rovd/estimation/freshness.py``) for the estimator's validity flags, the daemon's stale
list and its status. The defaults here are the one default table.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from rovd.config.base import Finite, Positive, StrictModel

_RULE_FIELDS = ("stale_after_s", "frozen_after_s", "frozen_motion")

Baud = Annotated[int, Field(gt=0, le=4_000_000, description="line speed [baud]")]


class SensorPort(StrictModel):
    """Common settings: ``port`` (pyserial URL: a device, ``/dev/pts/N``, ``loop://``,
    ``socket://host:port``), ``baudrate`` [baud], ``stale_after_s`` [s] (no accepted frame for
    this long = stale, the DOFs it feeds are invalid), ``frozen_after_s`` [s] (the watched values
    bit-identical for this long = frozen, hence stale; none = no time bound), ``reconnect_delay_s``
    [s] between attempts to reopen a lost port, ``enabled`` (the daemon opens it)."""

    port: str
    baudrate: Baud
    stale_after_s: Positive
    frozen_after_s: Positive | None
    reconnect_delay_s: Positive = 0.5
    enabled: bool = True

    def driver_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the driver class: everything but ``port``, ``enabled`` and the
        freshness rule, which is rovd's, not the driver's."""
        return self.model_dump(exclude={"port", "enabled", *_RULE_FIELDS})

    def freshness_rule(self) -> dict[str, float | None]:
        """This sensor's freshness rule as keyword arguments of
        ``rovd.estimation.freshness.FreshnessRule``."""
        return {
            "stale_after_s": self.stale_after_s,
            "frozen_after_s": self.frozen_after_s,
            "frozen_motion": getattr(self, "frozen_motion", None),
        }


def _ordered_range(r: tuple[float, float], what: str) -> None:
    if r[0] >= r[1]:
        raise ValueError(f"{what} must be (min, max) with min < max")


class SharpsSensor(SensorPort):
    """SHARPS ``$PSIMSSB`` position (10 Hz): ``require_checksum``; ``accept_fix_types`` letters
    of field 7 (M measured, F filtered, P predicted); ``max_abs_xy_m`` [m] and
    ``depth_range_m`` (min, max) [m] range checks."""

    port: str = "/dev/ttyS0"
    baudrate: Baud = 9600
    stale_after_s: Positive = 0.5  # 5 missed 10 Hz fixes
    # 5 mm noise written to 1 mm: a fix repeats all three coordinates by chance with p ~ 2e-4,
    # three repeats in a row ~ 1e-11: frozen at the fourth identical fix
    frozen_after_s: Positive | None = 0.35
    require_checksum: bool = True
    accept_fix_types: Annotated[str, Field(pattern=r"^[MFP]{1,3}$")] = "MF"
    max_abs_xy_m: Positive = 10_000.0
    depth_range_m: tuple[Finite, Finite] = (-20.0, 12_000.0)

    @model_validator(mode="after")
    def _check(self) -> SharpsSensor:
        _ordered_range(self.depth_range_m, "depth_range_m")
        return self


class ParoSensor(SensorPort):
    """Paroscientific Digiquartz (8 Hz, P4): unit ``address`` 1–98, ``host`` 0–98, pressure
    ``unit`` (UN code 1–8; 2 = hPa), ``water_density`` [kg/m³], ``gravity`` [m/s²],
    ``atmosphere_pa`` [Pa] (tare), ``depth_range_m`` (min, max) [m], ``integration`` (PR value
    written at start-up, none = leave the unit's), ``reply_timeout_s`` [s],
    ``max_depth_rate_m_s`` [m/s] (a reply implying a faster depth change is refused: the
    protocol has no checksum; none = off)."""

    port: str = "/dev/ttyS1"
    baudrate: Baud = 9600
    stale_after_s: Positive = 0.375  # 3 missed 8 Hz samples
    # replies to 1e-4 hPa (~1 um of water), far below the sensor's noise: 5 equal samples
    frozen_after_s: Positive | None = 0.5
    address: Annotated[int, Field(ge=1, le=98)] = 1
    host: Annotated[int, Field(ge=0, le=98)] = 0
    unit: Annotated[int, Field(ge=1, le=8)] = 2
    water_density: Annotated[Finite, Field(ge=900.0, le=1100.0)] = 1025.0
    gravity: Annotated[Finite, Field(ge=9.7, le=9.9)] = 9.80665
    atmosphere_pa: Annotated[Finite, Field(ge=50_000.0, le=120_000.0)] = 101_325.0
    depth_range_m: tuple[Finite, Finite] = (-10.0, 1000.0)
    integration: Annotated[int, Field(ge=1, le=65535)] | None = None
    reply_timeout_s: Positive = 1.0
    max_depth_rate_m_s: Positive | None = 5.0

    @model_validator(mode="after")
    def _check(self) -> ParoSensor:
        _ordered_range(self.depth_range_m, "depth_range_m")
        return self


class KvhSensor(SensorPort):
    """KVH gyro-compass (20 Hz): ``sentences`` accepted NMEA heading types, ``attitude``
    accepts ``%pitch,roll,azimuth`` frames, ``max_turn_rate`` [rad/s] (a heading implying a
    faster turn is refused; none = off), ``frozen_motion`` [rad] (the heading unchanged while
    the LN-200 heading turned this far = frozen; none = off)."""

    port: str = "/dev/ttyS2"
    baudrate: Baud = 9600
    stale_after_s: Positive = 0.25  # 5 missed 20 Hz frames
    # a damped 0.1 deg output may hold still at rest: a long time bound (40 frames), and the
    # motion rule (unchanged while the gyro heading turned 2 deg, twenty output steps)
    frozen_after_s: Positive | None = 2.0
    frozen_motion: Positive | None = 0.035
    sentences: tuple[Literal["HDT", "HDM", "HDG"], ...] = ("HDT", "HDM")
    attitude: bool = True
    max_turn_rate: Positive | None = 1.0472  # 60 deg/s


class Ln200Sensor(SensorPort):
    """LN-200 through the converter frame of ``drivers/ln200.py`` (20 Hz):
    ``initial_heading`` [rad], ``heading_sign`` (+1 or −1), ``max_bridge_frames``."""

    port: str = "/dev/ttyS3"
    baudrate: Baud = 115200
    stale_after_s: Positive = 0.25
    # Earth rate and angle random walk move the summed angle every frame: 10 equal headings
    frozen_after_s: Positive | None = 0.5
    initial_heading: Finite = 0.0
    heading_sign: Literal[1, -1] = 1
    max_bridge_frames: Annotated[int, Field(ge=0, le=100)] = 5


_TCP = re.compile(r"tcp://([^:/\s]+)(?::(\d{1,5}))?/?")


class DvlSensor(SensorPort):
    """Water Linked DVL-A50/A125 (``drivers/dvl.py``): ``port`` a pyserial URL (the serial
    protocol, 115200 8N1) or ``tcp://host[:port]`` (the JSON stream, port 16171 by default);
    ``max_speed_m_s`` [m/s] (a valid velocity component beyond it is refused),
    ``max_altitude_m`` [m], ``check_version`` (ask ``wcv`` at start-up on a serial line; a
    protocol other than 2.x is refused), ``version_timeout_s`` [s] to wait for the reply,
    ``silence_reconnect_s`` [s] (over TCP, a link silent this long is reopened; none = never).
    Off unless the vehicle carries one."""

    port: str = "tcp://192.168.194.95:16171"
    baudrate: Baud = 115200
    stale_after_s: Positive = 1.0  # the A50 reports at 2-26 Hz by altitude: 2 missed at 2 Hz
    frozen_after_s: Positive | None = 2.0
    enabled: bool = False
    max_speed_m_s: Annotated[Finite, Field(gt=0.0, le=50.0)] = 5.0
    max_altitude_m: Annotated[Finite, Field(gt=0.0, le=10_000.0)] = 1000.0
    check_version: bool = True
    version_timeout_s: Annotated[Finite, Field(gt=0.0, le=30.0)] = 1.0
    silence_reconnect_s: Annotated[Finite, Field(gt=0.0, le=600.0)] | None = 5.0

    @model_validator(mode="after")
    def _check(self) -> DvlSensor:
        if self.port.startswith("tcp://"):
            m = _TCP.fullmatch(self.port)
            if m is None or (m.group(2) is not None and not 0 < int(m.group(2)) < 65536):
                raise ValueError(f"port: {self.port!r} is not tcp://host[:port]")
        return self


class UsblSensor(SensorPort):
    """USBL position as NMEA ``GGA`` from the topside (``drivers/usbl.py``): ``origin_lat``,
    ``origin_lon`` [deg] (WGS-84) and ``origin_alt`` [m] of the local NED frame the fixes are
    converted to (required when the sensor is enabled), ``max_range_m`` [m] (a fix farther from
    the origin is refused), ``require_checksum``. Off unless the vehicle carries one."""

    port: str = "/dev/ttyUSB1"
    baudrate: Baud = 4800
    stale_after_s: Positive = 5.0  # 1 Hz fixes, acoustic: several may be lost in a row
    frozen_after_s: Positive | None = 5.0
    enabled: bool = False
    origin_lat: Annotated[Finite, Field(ge=-90.0, le=90.0)] | None = None
    origin_lon: Annotated[Finite, Field(ge=-180.0, le=360.0)] | None = None
    origin_alt: Annotated[Finite, Field(ge=-11_000.0, le=10_000.0)] = 0.0
    max_range_m: Annotated[Finite, Field(gt=0.0, le=100_000.0)] = 10_000.0
    require_checksum: bool = True

    @model_validator(mode="after")
    def _check(self) -> UsblSensor:
        for name in ("origin_lat", "origin_lon"):
            if self.enabled and getattr(self, name) is None:
                raise ValueError(f"{name}: required when the USBL is enabled (the local origin)")
        if (self.origin_lat is None) != (self.origin_lon is None):
            missing = "origin_lat" if self.origin_lat is None else "origin_lon"
            raise ValueError(f"{missing}: origin_lat and origin_lon are set together")
        return self


class AhrsSensor(SensorPort):
    """VectorNav VN-100 ``$VNYMR`` (``drivers/ahrs.py``): heading, attitude and body rates;
    ``max_rate`` [rad/s] (a body rate beyond it is refused; the gyros measure ±2000 °/s). Off
    unless the vehicle carries one."""

    port: str = "/dev/ttyUSB2"
    baudrate: Baud = 115200
    stale_after_s: Positive = 0.125  # 5 missed 40 Hz frames
    frozen_after_s: Positive | None = 0.5
    enabled: bool = False
    max_rate: Annotated[Finite, Field(gt=0.0, le=100.0)] = 34.9  # 2000 deg/s


class PowerSensor(SensorPort):
    """The supply (battery) voltage (``drivers/power.py``), for the thrust curves' voltage
    compensation. Off unless the vehicle's thrusters have curves.

    ``port``: the IIO channel's ``in_voltageN_raw`` file; ``divider`` [V/V] of the power-sense
    board (Blue Robotics' Power Sense Module: 11.0); ``scale_mv`` [mV per code] (none: the
    ``in_voltageN_scale`` file beside the raw one); ``rate_hz`` polls per second;
    ``min_volts``/``max_volts`` [V]: the plausible range, a reading outside is refused;
    ``fallback_volts`` [V]: the supply the allocator assumes while no fresh reading arrives
    (none: each curve's table voltage). Set it to the battery's end-of-discharge voltage: below
    the true supply the allocator understates its authority (saturation flagged early, the
    adaptation frozen, up to ``(V / fallback)^γ`` more thrust than asked), the safe side; the
    table's voltage overstates it once the battery has drained below it.
    """

    port: str = "/sys/bus/iio/devices/iio:device0/in_voltage0_raw"
    baudrate: Baud = 9600  # unused: the ADC is read through sysfs
    stale_after_s: Positive = 1.0  # 10 missed polls at 10 Hz
    frozen_after_s: Positive | None = None  # a resting battery's voltage may well stand still
    enabled: bool = False
    divider: Positive = 11.0
    scale_mv: Positive | None = None
    rate_hz: Annotated[Positive, Field(le=1000.0)] = 10.0
    # a T200 runs on 6-20 V; below 5 V the sense line is open, 36 V is about a 3.3 V ADC x 11
    min_volts: Positive = 5.0
    max_volts: Positive = 36.0
    fallback_volts: Positive | None = None

    @model_validator(mode="after")
    def _check(self) -> PowerSensor:
        _ordered_range((self.min_volts, self.max_volts), "(min_volts, max_volts)")
        if self.fallback_volts is not None and not (
            self.min_volts <= self.fallback_volts <= self.max_volts
        ):
            raise ValueError("fallback_volts must lie within [min_volts, max_volts]")
        return self

    def driver_kwargs(self) -> dict[str, Any]:
        """The driver's options: the port's, without the allocator's fallback voltage."""
        kwargs = super().driver_kwargs()
        del kwargs["fallback_volts"]
        return kwargs


class SensorsConfig(StrictModel):
    """Every sensor rovd has a driver for (``rovd.SENSORS``); ``[sensors.<name>]`` overrides the
    defaults. The four of Table V are on by default (the JHUROV), the others off."""

    sharps: SharpsSensor = SharpsSensor()
    paro: ParoSensor = ParoSensor()
    kvh: KvhSensor = KvhSensor()
    ln200: Ln200Sensor = Ln200Sensor()
    dvl: DvlSensor = DvlSensor()
    usbl: UsblSensor = UsblSensor()
    ahrs: AhrsSensor = AhrsSensor()
    power: PowerSensor = PowerSensor()

    def get(self, name: str) -> SensorPort:
        """The settings of sensor ``name``; KeyError lists the known names."""
        if name not in type(self).model_fields:
            raise KeyError(f"unknown sensor {name!r}; known: {', '.join(type(self).model_fields)}")
        return getattr(self, name)

    def stale_after(self) -> dict[str, float]:
        """Sensor name → staleness timeout [s]."""
        return {n: getattr(self, n).stale_after_s for n in type(self).model_fields}

    def freshness_rules(self) -> dict[str, dict[str, float | None]]:
        """Sensor name → freshness rule (keyword arguments of ``FreshnessRule``)."""
        return {n: getattr(self, n).freshness_rule() for n in type(self).model_fields}
