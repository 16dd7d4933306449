"""Thruster geometry, the static thrust model and the CAN amplifier bus (paper §IV, §V-F).

The paper's static thrust model (§IV) is ``i_c = k_t^-1 * tau``: the thrust of each thruster is
proportional to the current commanded to its current-mode amplifier. Here each thruster may have
a different ``k_t`` forwards and in reverse (propellers are less efficient backwards), so the
model is ``f = k_t_fwd * i`` for ``i >= 0`` and ``f = k_t_rev * i`` for ``i < 0``.

A thruster driven by an ESC instead has a measured thrust curve (``[thrusters.unit.curve]``, a
table of thrust against command at one supply voltage, as Blue Robotics publishes for the T200);
what a valid table is, is decided here (:func:`check_curve_table`), what it means (interpolation,
inverse, voltage compensation) in ``rovd.control.thrust_curve``. The linear model is the special
case of the table ``command = [-L, 0, L]``, ``thrust = [-k_t_reverse L, 0, k_t L]``.

Body frame (paper §I-A, Table I): x forward (surge, x1), y starboard (sway, x2), z down (heave,
x3), yaw (x4) positive clockwise seen from above, i.e. about +z. Positions [m] are measured from
the body-frame origin; only the x-y lever arm matters for the four controlled DOFs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from rovd.config.base import Finite, NonNegative, Positive, StrictModel
from rovd.config.pwm import PwmConfig, check_command_path
from rovd.config.vehicle import DofName
from rovd.config.vesc import VescConfig

Vector3 = tuple[Finite, Finite, Finite]
NodeId = Annotated[int, Field(ge=1, le=127, description="CANopen node id 1..127")]

# The T200's thrust at a fixed command against supply voltage, from Blue Robotics' published
# maxima at 12 V and 16 V (HARDWARE_PROTOCOLS.md §9.4): gamma = ln(F16 / F12) / ln(16 / 12),
# forwards and in reverse, averaged in the logarithm (derivation in rovd.control.thrust_curve).
T200_VOLTAGE_EXPONENT = (math.log(5.25 / 3.7) + math.log(4.1 / 2.9)) / (2.0 * math.log(16.0 / 12.0))


def check_curve_table(command: Sequence[float], thrust: Sequence[float]) -> None:
    """The rule of a thrust table: ``command`` strictly increasing; ``thrust`` [N]
    non-decreasing, negative at the first point and positive at the last (the allocator needs
    both directions), 0 at command 0 (neutral: a table point ``(0, 0)`` or zero-thrust points on
    both sides of it), flat only where it is 0 (the dead band) and strictly increasing outside
    it (else its inverse is not a function).

    Raises:
        ValueError: the table breaks one of these, named with the offending points.
    """
    c, f = [float(v) for v in command], [float(v) for v in thrust]
    if len(c) != len(f):
        raise ValueError(f"command has {len(c)} points, thrust {len(f)}: one thrust per command")
    if len(c) < 3:
        raise ValueError("a thrust table needs at least 3 points (reverse, neutral, forward)")
    if not all(math.isfinite(v) for v in c + f):
        raise ValueError("the table's commands and thrusts must be finite")
    for k in range(1, len(c)):
        if c[k] <= c[k - 1]:
            raise ValueError(
                f"command must increase: {c[k - 1]:g} then {c[k]:g} (points {k - 1}, {k})"
            )
        if f[k] < f[k - 1]:
            raise ValueError(
                f"thrust must not decrease with the command: {f[k - 1]:g} N at {c[k - 1]:g}, "
                f"then {f[k]:g} N at {c[k]:g}"
            )
        if f[k] == f[k - 1] and f[k] != 0.0:
            raise ValueError(
                f"thrust is flat at {f[k]:g} N between commands {c[k - 1]:g} and {c[k]:g}: only "
                "the dead band (thrust 0) may be flat, elsewhere the curve must be invertible"
            )
    if not f[0] < 0.0 < f[-1]:
        raise ValueError(
            f"the table must reach reverse and forward thrust (first {f[0]:g} N < 0 < last "
            f"{f[-1]:g} N)"
        )
    below = max((k for k in range(len(c)) if c[k] <= 0.0), default=None)
    above = min((k for k in range(len(c)) if c[k] >= 0.0), default=None)
    if below is None or above is None or f[below] != 0.0 or f[above] != 0.0:
        raise ValueError(
            "thrust must be 0 at command 0 (neutral): put the point (0, 0) in the table, or "
            "zero-thrust points on both sides of 0 (the dead band)"
        )


class ThrustCurveConfig(StrictModel):
    """A thrust table ``[thrusters.unit.curve]``: ``voltage`` [V] the table was measured at;
    ``command`` (increasing; an ESC's throttle in [-1, 1], or amperes for a current amplifier);
    ``thrust`` [N] at each command (:func:`check_curve_table`); ``voltage_exponent`` gamma:
    thrust at a fixed command scales as ``(V / voltage)^gamma`` (default: the T200's, 1.21)."""

    voltage: Positive
    command: list[Finite]
    thrust: list[Finite]
    voltage_exponent: NonNegative = T200_VOLTAGE_EXPONENT

    @model_validator(mode="after")
    def _check(self) -> ThrustCurveConfig:
        check_curve_table(self.command, self.thrust)
        return self

    @property
    def command_limit(self) -> float:
        """The largest |command| of the table (1.0 for a throttle table over [-1, 1])."""
        return max(-self.command[0], self.command[-1])


class ThrusterConfig(StrictModel):
    """One thruster and its amplifier.

    name: label for logs; node_id: CANopen node id of the amplifier (or the VESC id);
    position [m] of the thrust line's point in the body frame; direction: unit vector of the
    thrust for a positive current (normalised on load, must not be zero); k_t [N/A] forward;
    k_t_reverse [N/A] for negative current (defaults to k_t, i.e. symmetric); current_limit [A]:
    the largest |i_c| ever commanded; rated_current [A]: the amplifier's rated current (CiA 402
    object 0x6075), the 1000 per-mille reference of the target torque 0x6071.

    With a ``curve`` the command is the curve's (an ESC's throttle): ``k_t`` and
    ``k_t_reverse`` are not given but set to the curve's secants ``f_max / current_limit`` and
    ``-f_min / current_limit`` (the linear approximation, for code that needs one);
    ``current_limit`` is the table's largest |command| (any of the three given must equal the
    curve's);
    ``rated_current`` defaults to ``current_limit`` (full command = 1000 per mille).
    """

    name: str
    node_id: NodeId
    position: Vector3
    direction: Vector3
    k_t: Positive | None = None
    k_t_reverse: Positive | None = None
    current_limit: Positive | None = None
    rated_current: Positive | None = None
    curve: ThrustCurveConfig | None = None

    @model_validator(mode="after")
    def _check(self) -> ThrusterConfig:
        norm = math.sqrt(sum(c * c for c in self.direction))
        if norm < 1e-9:
            raise ValueError("direction must not be the zero vector")
        object.__setattr__(self, "direction", tuple(c / norm for c in self.direction))
        if self.curve is None:
            for key in ("k_t", "current_limit", "rated_current"):
                if getattr(self, key) is None:
                    raise ValueError(f"{key} is required for a thruster without a curve")
            if self.k_t_reverse is None:
                object.__setattr__(self, "k_t_reverse", self.k_t)
        else:
            self._from_curve(self.curve)
        # 0x6071 is INTEGER16 per mille of the rated current: |target| <= 32767.
        if self.current_limit > self.rated_current * 32.767:
            raise ValueError(
                f"current_limit {self.current_limit} A exceeds what 0x6071 can express "
                f"(32.767 x rated_current = {self.rated_current * 32.767:.1f} A)"
            )
        return self

    def _from_curve(self, curve: ThrustCurveConfig) -> None:
        limit = curve.command_limit
        # The secants through the table's ends: the linear model with the same limits.
        derived = {
            "current_limit": limit,
            "k_t": curve.thrust[-1] / limit,
            "k_t_reverse": -curve.thrust[0] / limit,
        }
        for key, value in derived.items():
            given = getattr(self, key)
            # A dumped config comes back with the derived values: those are the curve's own.
            if given is not None and not math.isclose(given, value, rel_tol=1e-12):
                raise ValueError(
                    f"{key} = {given:g} contradicts the curve ({value:g}): for a thruster with "
                    "a curve it is the curve's (k_t, k_t_reverse its secants f_max / "
                    "current_limit, current_limit its largest |command|); leave it out"
                )
            object.__setattr__(self, key, value)
        if self.rated_current is None:
            object.__setattr__(self, "rated_current", limit)

    @property
    def f_max(self) -> float:
        """Largest forward thrust [N] = k_t * current_limit (a curve's last thrust, at the
        table's voltage)."""
        if self.curve is not None:
            return self.curve.thrust[-1]
        return self.k_t * self.current_limit  # type: ignore[operator]

    @property
    def f_min(self) -> float:
        """Largest reverse thrust [N] as a negative number = -k_t_reverse * current_limit (a
        curve's first thrust, at the table's voltage)."""
        if self.curve is not None:
            return self.curve.thrust[0]
        return -self.k_t_reverse * self.current_limit  # type: ignore[operator]


class CanBusConfig(StrictModel):
    """The CAN bus to the amplifiers and the link-supervision times.

    interface: ``socketcan`` (``can0``/``vcan0`` on a vehicle or Linux bench), ``virtual`` (one
    process, tests) or ``udp_multicast`` (cross-process tests, only inside a private network
    namespace); channel: interface name or, for udp_multicast, the multicast group; bitrate
    [bit/s] (socketcan sets it with ``ip link``, it is informational there);
    heartbeat_period [s]: each amplifier's heartbeat producer time (written to 0x1017), an
    amplifier is reported lost when its last heartbeat is older than 3 periods;
    master_heartbeat_period [s]: the daemon's own heartbeat (node ``master_node_id``), sent from
    the control loop and watched by each amplifier's consumer heartbeat 0x1016;
    command_timeout [s]: each amplifier zeroes its current when no setpoint arrived for this long
    (RPDO deadline, 0x1400 sub 5); startup_timeout [s]: bound on bringing every amplifier to
    Operation Enabled; status_period [s]: TPDO1 (statusword, actual current) event timer asked
    of each drive, status older than 3 periods = stopped; enable_timeout [s]: bound on taking
    every drive into operation once a DOF is enabled (one transition per control tick).
    """

    interface: Literal["socketcan", "virtual", "udp_multicast"] = "socketcan"
    channel: str = "can0"
    bitrate: Annotated[int, Field(gt=0, le=1_000_000)] = 1_000_000
    heartbeat_period: Annotated[Positive, Field(ge=0.001, le=65.535)] = 0.05
    master_node_id: NodeId = 127
    master_heartbeat_period: Annotated[Positive, Field(ge=0.001, le=65.535)] = 0.05
    command_timeout: Annotated[Positive, Field(ge=0.001, le=65.535)] = 0.1
    startup_timeout: Positive = 10.0
    status_period: Annotated[Positive, Field(ge=0.001, le=65.535)] = 0.05
    enable_timeout: Positive = 1.0

    @model_validator(mode="after")
    def _check(self) -> CanBusConfig:
        # CiA 301: a consumer heartbeat time must exceed the producer's (REALTIME_NOTES).
        if self.command_timeout <= self.master_heartbeat_period:
            raise ValueError("command_timeout must exceed master_heartbeat_period")
        return self


class ThrustersConfig(StrictModel):
    """The thrusters, how τ is allocated to them (§V-F) and the amplifier backend.

    saturation: ``scale`` shrinks the whole wrench uniformly so its direction is kept;
    ``priority`` serves the DOFs in the order of ``priority`` (first = most important), each DOF
    scaled only as much as the thrust left over demands. weights: per-thruster weights of the
    weighted pseudo-inverse (larger = used less), default all 1. backend: ``cia402`` or ``vesc``
    (``loopback``: no bus, for lock-step runs; ``pwm``: ESCs on sysfs PWM, ``[thrusters.pwm]``);
    ``[thrusters.vesc]``: the VESC's command, ``current`` or ``duty`` (a throttle).
    """

    backend: Literal["cia402", "vesc", "loopback", "pwm"] = "cia402"
    saturation: Literal["scale", "priority"] = "scale"
    priority: list[DofName] = ["x3", "x4", "x1", "x2"]
    weights: list[Positive] | None = None
    can: CanBusConfig = CanBusConfig()
    pwm: PwmConfig = PwmConfig()
    vesc: VescConfig = VescConfig()
    unit: list[ThrusterConfig] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> ThrustersConfig:
        ids = [t.node_id for t in self.unit]
        if len(set(ids)) != len(ids):
            raise ValueError(f"thruster node ids must be unique (got {ids})")
        if self.can.master_node_id in ids:
            raise ValueError("can.master_node_id collides with a thruster node id")
        if sorted(self.priority) != ["x1", "x2", "x3", "x4"]:
            raise ValueError("priority must list each of x1, x2, x3, x4 exactly once")
        if self.weights is not None and len(self.weights) != len(self.unit):
            raise ValueError(f"weights needs one entry per thruster ({len(self.unit)})")
        check_command_path(self)
        if self.unit:
            rows = [configuration_column(t) for t in self.unit]
            if np.linalg.matrix_rank(np.array(rows).T, tol=1e-9) < 4:
                raise ValueError(
                    "the thruster geometry cannot produce all of surge, sway, heave and yaw "
                    "(configuration matrix rank < 4)"
                )
        return self

    @property
    def command_timeout(self) -> float | None:
        """How long [s] the thrusters keep a command without a new one before they stop: the
        CAN drives' RPDO deadline (the lock-step loopback stands in for them), or the PWM
        neutral guard's (None: the guard is turned off)."""
        if self.backend == "pwm":
            return self.pwm.command_timeout or None
        return self.can.command_timeout


def configuration_column(t: ThrusterConfig) -> tuple[float, float, float, float]:
    """Column of the configuration matrix: body wrench [x1 x2 x3 x4] of 1 N of thrust.

    ``[d_x, d_y, d_z, (r × d)_z]``; the yaw moment is about +z (down), positive clockwise seen
    from above, matching x4 in the paper's Table I.
    """
    (x, y, _z), (dx, dy, dz) = t.position, t.direction
    return (dx, dy, dz, x * dy - y * dx)


def configuration_matrix(units: Sequence[ThrusterConfig]) -> list[list[float]]:
    """The 4 × n matrix ``B`` with ``τ = B f``, as rows x1..x4 (column j: thruster j's
    ``configuration_column``): the thruster geometry's one owner, for the allocator and for
    everyone who needs the force a DOF can get."""
    columns = [configuration_column(t) for t in units]
    return [[c[row] for c in columns] for row in range(4)]
