"""The bench's configuration (``config/hil.toml``): truth, actuators, sensor emulators, faults.

The bench reads the vehicle's own config (``vehicle_config``) for what is physically the same on
both sides (thruster geometry, k_t, amplifier node ids) and keeps its own truth: the plant's
parameters default to that config's model (Table III) and may be set apart to create model error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, ValidationError

from rovd.config import ConfigError, DofModel, DofName, read_toml
from rovd.config.base import Finite, NonNegative, Positive, StrictModel, validation_problems


class PlantConfig(StrictModel):
    """Truth. model: per-DOF parameters overriding the vehicle config's (eq. 3); x0: initial
    world position [x, y, z, psi] [m, m, m, rad]; z is depth, positive down."""

    model: dict[DofName, DofModel] = {}
    x0: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 2.0, 0.0)


class ActuatorConfig(StrictModel):
    """The true thrusters: ``f = k_t * i_e`` from the emulated amplifiers' applied currents, with
    the vehicle config's ``k_t`` forward and ``k_t_reverse * reverse_ratio`` in reverse, and
    ``i_e = sign(i) max(|i| - dead_band_a, 0)`` (the current below which the propeller does not
    turn: shaft-seal and bearing friction); ``lag_s`` [s] a first-order lag of the thrust (the
    propeller's spin-up; 0 = none). With the defaults the truth is the static thrust model of
    §IV, exactly what the daemon allocates with."""

    lag_s: NonNegative = 0.0
    dead_band_a: NonNegative = 0.0
    reverse_ratio: Positive = 1.0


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


class SensorEmus(StrictModel):
    sharps: SharpsEmu = SharpsEmu()
    paro: ParoEmu = ParoEmu()
    ln200: Ln200Emu = Ln200Emu()
    kvh: KvhEmu = KvhEmu()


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
    opposite sign; ``ThrusterTruth.set_reversed``).
    """

    kind: Literal[
        "dropout",
        "garbage",
        "frozen",
        "stall",
        "outlier",
        "offset",
        "amplifier_loss",
        "thruster_reversed",
    ]
    sensor: Literal["sharps", "paro", "ln200", "kvh"] | None = None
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


class HilConfig(StrictModel):
    """Root of ``config/hil.toml``. ``rate_hz``: plant integration and emulator grid [Hz];
    ``seed``: noise seed; ``truth_log``: CSV of the true state (none = off)."""

    vehicle_config: str = "jhurov.toml"
    rate_hz: Annotated[Positive, Field(le=2000)] = 200.0
    seed: int = 1
    truth_log: str | None = None
    plant: PlantConfig = PlantConfig()
    actuators: ActuatorConfig = ActuatorConfig()
    can: CanConfig = CanConfig()
    sensors: SensorEmus = SensorEmus()
    faults: list[Fault] = []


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
