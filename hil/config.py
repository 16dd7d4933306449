"""The bench's configuration (``config/hil.toml``): truth, actuators, sensor emulators, faults.

The bench reads the vehicle's own config (``vehicle_config``) for what is physically the same on
both sides (thruster geometry, k_t, amplifier node ids) and keeps its own truth: the plant's
parameters default to that config's model (Table III) and may be set apart to create model error.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, model_validator

from rovd.config import ConfigError, DofModel, DofName, read_toml
from rovd.config.base import Finite, NonNegative, Positive, StrictModel, validation_problems


class PlantConfig(StrictModel):
    """Truth. model: per-DOF parameters overriding the vehicle config's (eq. 3); x0: initial
    world position [x, y, z, psi] [m, m, m, rad]; z is depth, positive down; seabed_depth_m
    [m, positive down]: a flat seabed, the DVL's altitude is its depth minus the vehicle's
    (none: no seabed in reach, a DVL never locks)."""

    model: dict[DofName, DofModel] = {}
    x0: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 2.0, 0.0)
    seabed_depth_m: Positive | None = None


class T200Truth(StrictModel):
    """The true thrust of an ESC thruster (``hil.plant.CurveThrusterTruth``): a table built as
    ``f = F s^shape_exponent``, ``s = (|u| - dead_band) / (1 - dead_band)`` for a throttle
    ``u`` in [-1, 1] (F = ``forward_kgf`` or ``reverse_kgf`` x g at ``voltage`` [V]), zero
    inside the dead band, ``points_per_side`` points each way, scaled with the supply as
    ``(V / voltage)^voltage_exponent``; ``max_current_a`` [A]: the current at full forward
    thrust at ``voltage`` (a thruster's current grows as its thrust^1.5, momentum theory)."""

    forward_kgf: Positive = 5.25
    reverse_kgf: Positive = 4.1
    dead_band: Annotated[float, Field(ge=0.0, lt=0.5)] = 0.0625
    shape_exponent: Annotated[float, Field(ge=1.0, le=3.0)] = 2.0
    voltage: Positive = 16.0
    voltage_exponent: Annotated[float, Field(ge=0.0, le=3.0)] = 1.216
    points_per_side: Annotated[int, Field(ge=2, le=1000)] = 40
    max_current_a: Positive = 24.0


class BatteryConfig(StrictModel):
    """The vehicle's battery (``hil.battery.Battery``): ``cells`` in series, each with the open
    circuit voltage ``ocv_per_cell`` [V] at the states of charge ``soc_points`` (increasing,
    0..1); ``capacity_ah`` [A h]; ``r_internal_ohm`` [ohm] of the pack and its wiring;
    ``hotel_current_a`` [A] drawn by the electronics whatever the thrusters do; ``soc0`` the
    charge at the bench's start."""

    cells: Annotated[int, Field(ge=1, le=20)] = 4
    soc_points: list[Annotated[float, Field(ge=0.0, le=1.0)]] = [0.0, 0.1, 0.2, 0.5, 0.9, 1.0]
    ocv_per_cell: list[Positive] = [3.0, 3.6, 3.7, 3.82, 4.06, 4.2]
    capacity_ah: Positive = 18.0
    r_internal_ohm: NonNegative = 0.04
    hotel_current_a: NonNegative = 1.5
    soc0: Annotated[float, Field(gt=0.0, le=1.0)] = 0.9

    @model_validator(mode="after")
    def _table(self) -> BatteryConfig:
        if len(self.soc_points) != len(self.ocv_per_cell) or len(self.soc_points) < 2:
            raise ValueError("soc_points and ocv_per_cell need the same length, at least 2")
        if any(b <= a for a, b in zip(self.soc_points, self.soc_points[1:], strict=False)):
            raise ValueError("soc_points must increase")
        if any(b < a for a, b in zip(self.ocv_per_cell, self.ocv_per_cell[1:], strict=False)):
            raise ValueError("ocv_per_cell must not fall as the charge rises")
        return self


class ActuatorConfig(StrictModel):
    """The true thrusters: ``f = k_t * i_e`` from the emulated amplifiers' applied currents, with
    the vehicle config's ``k_t`` forward and ``k_t_reverse * reverse_ratio`` in reverse, and
    ``i_e = sign(i) max(|i| - dead_band_a, 0)`` (the current below which the propeller does not
    turn: shaft-seal and bearing friction); ``lag_s`` [s] a first-order lag of the thrust (the
    propeller's spin-up; 0 = none). With the defaults the truth is the static thrust model of
    §IV, exactly what the daemon allocates with.

    ``t200``: ESC thrusters (a vehicle whose thrusters have curves): the throttle through the
    bench's own T200 table at the battery's true voltage (``battery``: none = the table's
    voltage, constant); ``dead_band_a`` and ``reverse_ratio`` are the current-mode model's."""

    lag_s: NonNegative = 0.0
    dead_band_a: NonNegative = 0.0
    reverse_ratio: Positive = 1.0
    t200: T200Truth | None = None
    battery: BatteryConfig | None = None


class CanConfig(StrictModel):
    """The bus the amplifier emulators sit on; written into the daemon's overlay.
    ``tick_s`` [s]: the emulated drives' timer resolution (heartbeat, status PDO, command
    timeout); their thread wakes this often."""

    interface: Literal["virtual", "udp_multicast", "socketcan"] = "udp_multicast"
    channel: str = "239.74.163.2"
    tick_s: Annotated[Positive, Field(le=0.1)] = 0.001


class SharpsEmu(StrictModel):
    """SHARPS $PSIMSSB at ``rate_hz`` [Hz] with Gaussian noise ``sigma_m`` [m] (Table V: 5 mm);
    each fix is sent ``latency_s`` [s] after the moment it measures (0 = at once)."""

    rate_hz: Positive = 10.0
    sigma_m: NonNegative = 0.005
    latency_s: NonNegative = 0.0


class ParoEmu(StrictModel):
    """Digiquartz at ``rate_hz`` [Hz] (P4); noise ``sigma_ppm_fs`` of ``full_scale_m`` [m]
    (Table V: 10 ppm of 700 m = 7 mm)."""

    rate_hz: Positive = 8.0
    sigma_ppm_fs: NonNegative = 10.0
    full_scale_m: Positive = 700.0
    water_density: Positive = 998.0
    gravity: Positive = 9.80665
    atmosphere_pa: Positive = 101_325.0


class Ln200Emu(StrictModel):
    """LN-200 converter frames at ``rate_hz`` [Hz], heading noise ``sigma_deg`` [deg] (Table V:
    0.01 deg) and a systematic drift ``drift_deg_per_min``."""

    rate_hz: Positive = 20.0
    sigma_deg: NonNegative = 0.01
    drift_deg_per_min: Finite = 0.5


class KvhEmu(StrictModel):
    """KVH heading ($HCHDT) and attitude (%) at ``rate_hz``; noise [deg] (Table V: 1 and 0.1)."""

    rate_hz: Positive = 20.0
    heading_sigma_deg: NonNegative = 1.0
    attitude_sigma_deg: NonNegative = 0.1


class DvlEmu(StrictModel):
    """Water Linked DVL-A50 ``wrz`` velocity reports (``hil.emulators.dvl``): body velocity
    over the seabed with noise ``sigma_m_s`` [m/s] per axis, at a rate falling linearly from
    ``rate_near_hz`` at ``near_altitude_m`` to ``rate_far_hz`` at ``far_altitude_m`` [m];
    bottom lock (``valid = y``) up to ``max_altitude_m``; each report sent ``latency_s`` [s]
    after its time of validity; ``altitude_sigma_m`` [m] on the altitude."""

    rate_near_hz: Positive = 15.0
    rate_far_hz: Positive = 5.0
    near_altitude_m: Positive = 1.0
    far_altitude_m: Positive = 20.0
    max_altitude_m: Positive = 50.0
    sigma_m_s: NonNegative = 0.01
    altitude_sigma_m: NonNegative = 0.01
    latency_s: NonNegative = 0.03

    @model_validator(mode="after")
    def _ordered(self) -> DvlEmu:
        if not self.near_altitude_m < self.far_altitude_m:
            raise ValueError("near_altitude_m must be below far_altitude_m")
        return self


class UsblEmu(StrictModel):
    """USBL fixes as NMEA GGA (``hil.emulators.usbl``) at ``rate_hz`` [Hz]: the position of the
    fix's moment with noise ``sigma_m + range_fraction x slant range`` [m] per axis (the range
    from the transceiver at ``transceiver_depth_m`` [m] below the origin), sent a latency
    drawn uniformly in [``latency_min_s``, ``latency_max_s``] [s] later; latitude/longitude
    about the origin ``origin_lat_deg``, ``origin_lon_deg`` (the vehicle config's USBL origin,
    the local tangent plane of ``rovd.drivers.geodesy``); the depth as GGA altitude when
    ``report_depth``."""

    rate_hz: Positive = 1.0
    sigma_m: NonNegative = 0.1
    range_fraction: Annotated[float, Field(ge=0.0, le=0.2)] = 0.01
    latency_min_s: NonNegative = 0.3
    latency_max_s: NonNegative = 0.8
    transceiver_depth_m: NonNegative = 1.0
    origin_lat_deg: Annotated[float, Field(ge=-89.0, le=89.0)] = 57.05
    origin_lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)] = 9.92
    report_depth: bool = True

    @model_validator(mode="after")
    def _ordered(self) -> UsblEmu:
        if not self.latency_min_s <= self.latency_max_s:
            raise ValueError("latency_min_s must not exceed latency_max_s")
        if self.latency_max_s >= 1.0 / self.rate_hz:
            raise ValueError("latency_max_s must be below one fix period (fixes stay in order)")
        return self


class AhrsEmu(StrictModel):
    """VectorNav VN-100 ``$VNYMR`` (``hil.emulators.ahrs``) at ``rate_hz`` [Hz]: heading noise
    ``heading_sigma_deg``, pitch/roll ``attitude_sigma_deg`` [deg], gyro noise
    ``gyro_sigma_rad_s`` [rad/s] per frame."""

    rate_hz: Positive = 40.0
    heading_sigma_deg: NonNegative = 0.1
    attitude_sigma_deg: NonNegative = 0.05
    gyro_sigma_rad_s: NonNegative = 2.7e-4


class PowerEmu(StrictModel):
    """The supply voltage as the ADC's sysfs file (``hil.emulators.power``), rewritten at
    ``rate_hz`` [Hz] with the battery's terminal voltage plus noise ``sigma_v`` [V], as the
    code of an ADC of ``scale_mv`` [mV per code] behind a ``divider`` [V/V] (the vehicle
    config's power sensor must say the same)."""

    rate_hz: Positive = 10.0
    sigma_v: NonNegative = 0.01
    scale_mv: Positive = 0.125
    divider: Positive = 11.0


class SensorEmus(StrictModel):
    sharps: SharpsEmu = SharpsEmu()
    paro: ParoEmu = ParoEmu()
    ln200: Ln200Emu = Ln200Emu()
    kvh: KvhEmu = KvhEmu()
    # The second vehicle's: none unless its bench emulates them (``HilConfig.emulate``); the
    # defaults of each are config/hil-bluerov2-heavy.toml's values.
    dvl: DvlEmu | None = None
    usbl: UsblEmu | None = None
    ahrs: AhrsEmu | None = None
    power: PowerEmu | None = None


EmulatedSensor = Literal["sharps", "paro", "ln200", "kvh", "dvl", "usbl", "ahrs", "power"]


class Fault(StrictModel):
    """A fault from ``start_s`` [s after bench start] for ``duration_s`` [s] (none = for good).

    kind: ``dropout`` (sensor silent), ``garbage`` (random bytes mixed into the stream at
    ``rate_hz``), ``frozen`` (the last frame at the fault's start repeated bit for bit; the
    LN-200 converter goes on counting with zero delta angles), ``stall`` (frames held back, then
    sent in one burst when the fault ends), ``outlier`` (acoustic fixes off by ``magnitude`` [m]
    with probability ``probability``), ``offset`` (a constant ``offset`` added to what the sensor
    reports: KVH and LN-200 heading [deg], SHARPS coordinate ``axis`` [m], Paroscientific depth
    [m]: a magnetic deviation, a compass mounted the wrong way round, an acoustic multipath
    path; the instrument is otherwise healthy), ``amplifier_loss`` (node ``node`` silent and
    deaf), ``thruster_reversed`` (node ``node``'s rotor turns against its current, motor phases
    swapped: the amplifier drives and reports the commanded current, the thrust has the
    opposite sign; ``ThrusterTruth.set_reversed``), ``bottom_lock`` (the DVL loses the seabed:
    it goes on reporting, ``valid = n``, as the A50 does over a drop-off or in a sediment
    cloud). On the USBL an ``outlier`` fix is off by ``magnitude`` [m] in a random horizontal
    direction (a multipath reply); an ``offset`` of the AHRS is its heading [deg], of the
    USBL its coordinate ``axis`` [m].
    """

    kind: Literal[
        "dropout",
        "garbage",
        "frozen",
        "stall",
        "outlier",
        "offset",
        "bottom_lock",
        "amplifier_loss",
        "thruster_reversed",
    ]
    sensor: EmulatedSensor | None = None
    node: int | None = None
    start_s: NonNegative = 0.0
    duration_s: Positive | None = None
    magnitude: Positive = 0.5
    offset: Finite = 0.0
    axis: Literal["x", "y", "z"] = "x"
    probability: Annotated[float, Field(ge=0.0, le=1.0)] = 0.1
    rate_hz: Positive = 5.0

    def active(self, t: float) -> bool:
        return t >= self.start_s and (self.duration_s is None or t < self.start_s + self.duration_s)


_FAULT = re.compile(
    r"^(?P<kind>dropout|garbage|frozen|stall|outlier|offset|bottom_lock|amplifier_loss"
    r"|thruster_reversed)"
    r":(?P<target>\w+)(?:\.(?P<axis>[xyz]))?@(?P<start>[0-9.]+)(?:\+(?P<dur>[0-9.]+))?"
    r"(?:=(?P<value>[-+]?[0-9.]+(?:e[-+]?[0-9]+)?))?$"
)


def parse_fault(spec: str) -> dict[str, Any]:
    """``KIND:TARGET[.AXIS]@START[+DURATION][=OFFSET]``, e.g. ``dropout:sharps@10+5``,
    ``amplifier_loss:3@20``, ``bottom_lock:dvl@30+10``, ``thruster_reversed:3@10`` (node 3's
    thrust against its current from 10 s on), ``offset:kvh@20+10=30`` (deg),
    ``offset:sharps.x@20+3=0.8`` (m), ``outlier:usbl@45+5=5`` (a burst: every fix 5 m off
    for 5 s; without ``=`` an outlier fault is the default ``magnitude`` at the default
    ``probability``)."""
    m = _FAULT.match(spec.strip())
    takes_value = m is not None and m["kind"] in ("offset", "outlier")
    if (
        m is None
        or (m["kind"] == "offset" and m["value"] is None)
        or (m["value"] is not None and not takes_value)
    ):
        raise ValueError(
            f"bad --fault {spec!r}: use KIND:TARGET@START[+DURATION], KIND one of dropout, "
            "garbage, frozen, stall, outlier, bottom_lock, amplifier_loss, thruster_reversed; "
            "TARGET a sensor "
            "or an amplifier node id; or offset:SENSOR[.AXIS]@START[+DURATION]=OFFSET (deg for a "
            "heading, m); outlier:SENSOR@START+DURATION=MAGNITUDE (m, every fix)"
        )
    fault: dict[str, Any] = {"kind": m["kind"], "start_s": float(m["start"])}
    if m["dur"]:
        fault["duration_s"] = float(m["dur"])
    if m["value"] is not None and m["kind"] == "outlier":
        if float(m["value"]) <= 0.0:
            raise ValueError(f"bad --fault {spec!r}: an outlier's magnitude must be > 0 m")
        fault |= {"magnitude": float(m["value"]), "probability": 1.0}
    elif m["value"] is not None:
        fault["offset"] = float(m["value"])
    if m["axis"]:
        fault["axis"] = m["axis"]
    if m["kind"] in ("amplifier_loss", "thruster_reversed"):
        fault["node"] = int(m["target"])
    else:
        fault["sensor"] = m["target"]
    return fault


class HilConfig(StrictModel):
    """Root of ``config/hil.toml``. ``rate_hz``: plant integration and emulator grid [Hz];
    ``seed``: noise seed; ``truth_log``: CSV of the true state (none = off); ``emulate``: the
    sensors the bench emulates, in this order (the order their noise is drawn in)."""

    vehicle_config: str = "jhurov.toml"
    rate_hz: Annotated[Positive, Field(le=2000)] = 200.0
    seed: int = 1
    truth_log: str | None = None
    plant: PlantConfig = PlantConfig()
    actuators: ActuatorConfig = ActuatorConfig()
    can: CanConfig = CanConfig()
    sensors: SensorEmus = SensorEmus()
    emulate: list[EmulatedSensor] = ["sharps", "paro", "ln200", "kvh"]
    faults: list[Fault] = []

    @model_validator(mode="after")
    def _check(self) -> HilConfig:
        if len(set(self.emulate)) != len(self.emulate):
            raise ValueError(f"emulate lists a sensor twice: {self.emulate}")
        for name in self.emulate:
            if getattr(self.sensors, name) is None:
                raise ValueError(f"emulate lists {name!r}: its [sensors.{name}] is missing")
        for f in self.faults:
            if f.sensor is not None and f.sensor not in self.emulate:
                raise ValueError(
                    f"a {f.kind} fault on {f.sensor!r}, which the bench does not emulate"
                )
            if f.kind == "bottom_lock" and f.sensor != "dvl":
                raise ValueError(
                    "a bottom_lock fault is the DVL's (bottom_lock:dvl@START+DURATION)"
                )
        return self


def load_hil_config(path: str | Path | None, extra: dict | None = None) -> tuple[HilConfig, Path]:
    """Validate ``path`` (plus ``extra`` keys merged on top); returns it and the vehicle config
    path it names (relative to the bench file). With no ``path``: $ROV_HIL_CONFIG,
    /etc/rovd/hil.toml, then the packaged bench example.

    Raises:
        ConfigError: naming the file and field.
    """
    from rovd.config import deep_merge
    from rovd.config.locate import BENCH, find_config

    p = find_config(path, BENCH)
    raw = deep_merge(read_toml(p), extra or {})
    try:
        cfg = HilConfig.model_validate(raw)
    except ValidationError as e:
        raise ConfigError(str(p), validation_problems(e)) from None
    return cfg, (p.parent / cfg.vehicle_config)


def config_paths(bench: str | Path | None, vehicle: str | Path | None = None) -> tuple[Path, Path]:
    """The bench's config found by the one lookup (``rovd.config.locate``: ``bench`` if given,
    else $ROV_HIL_CONFIG, /etc/rovd/hil.toml, the packaged example) and the vehicle's:
    ``vehicle`` if given, else the one the bench's names. Absolute, so that the bench and daemon
    processes a runner starts find them from any working directory.

    Raises:
        ConfigError: the bench's config is missing or refused (only read when ``vehicle`` is
            None).
    """
    from rovd.config.locate import BENCH, find_config

    bench_path = find_config(bench, BENCH)
    if vehicle is None:
        vehicle = load_hil_config(bench_path)[1]
    return bench_path.resolve(), Path(vehicle).resolve()
