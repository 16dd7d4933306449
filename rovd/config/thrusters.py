"""Thruster geometry, the static thrust model and the CAN amplifier bus (paper §IV, §V-F).

The paper's static thrust model (§IV) is ``i_c = k_t^-1 * tau``: the thrust of each thruster is
proportional to the current commanded to its current-mode amplifier. Here each thruster may have
a different ``k_t`` forwards and in reverse (propellers are less efficient backwards), so the
model is ``f = k_t_fwd * i`` for ``i >= 0`` and ``f = k_t_rev * i`` for ``i < 0``.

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

from rovd.config.base import Finite, Positive, StrictModel
from rovd.config.pwm import PwmConfig, check_command_path
from rovd.config.vehicle import DofName
from rovd.config.vesc import VescConfig

Vector3 = tuple[Finite, Finite, Finite]
NodeId = Annotated[int, Field(ge=1, le=127, description="CANopen node id 1..127")]


class ThrusterConfig(StrictModel):
    """One thruster and its amplifier.

    name: label for logs; node_id: CANopen node id of the amplifier (or the VESC id);
    position [m] of the thrust line's point in the body frame; direction: unit vector of the
    thrust for a positive current (normalised on load, must not be zero); k_t [N/A] forward;
    k_t_reverse [N/A] for negative current (defaults to k_t, i.e. symmetric); current_limit [A]:
    the largest |i_c| ever commanded; rated_current [A]: the amplifier's rated current (CiA 402
    object 0x6075), the 1000 per-mille reference of the target torque 0x6071.
    """

    name: str
    node_id: NodeId
    position: Vector3
    direction: Vector3
    k_t: Positive
    k_t_reverse: Positive | None = None
    current_limit: Positive
    rated_current: Positive

    @model_validator(mode="after")
    def _check(self) -> ThrusterConfig:
        norm = math.sqrt(sum(c * c for c in self.direction))
        if norm < 1e-9:
            raise ValueError("direction must not be the zero vector")
        object.__setattr__(self, "direction", tuple(c / norm for c in self.direction))
        if self.k_t_reverse is None:
            object.__setattr__(self, "k_t_reverse", self.k_t)
        # 0x6071 is INTEGER16 per mille of the rated current: |target| <= 32767.
        if self.current_limit > self.rated_current * 32.767:
            raise ValueError(
                f"current_limit {self.current_limit} A exceeds what 0x6071 can express "
                f"(32.767 x rated_current = {self.rated_current * 32.767:.1f} A)"
            )
        return self

    @property
    def f_max(self) -> float:
        """Largest forward thrust [N] = k_t * current_limit."""
        return self.k_t * self.current_limit

    @property
    def f_min(self) -> float:
        """Largest reverse thrust [N] as a negative number = -k_t_reverse * current_limit."""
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
