"""``[thrusters.pwm]``: ESCs driven by Linux sysfs PWM (HARDWARE_PROTOCOLS.md §9.4, §5.3).

A throttle command u ∈ [−1, 1] becomes the pulse width ``neutral_us + u · range_us`` (defaults
1500 ± 400 µs, the Blue Robotics T200's 1100–1900 µs), repeated every ``period_ns``.

chip: the PWM chip's sysfs directory (the Navigator's PCA9685 under the kernel's
``pwm-pca9685`` driver is one ``/sys/class/pwm/pwmchipN``); channels: the chip's output per
thruster, in the order of ``[[thrusters.unit]]``; period_ns [ns]: the pulse period, one for
every channel of a PCA9685 (its prescaler is shared). Default 2.5 ms (400 Hz): the T200's ESC
takes up to 400 Hz, the PCA9685's 12-bit counter then resolves 0.61 µs (0.15 % of the ±400 µs
range, against 4.9 µs = 1.2 % at 20 ms), and a new command waits at most 2.5 ms for the next
period. A chip that also drives analog servos (a camera tilt on the Navigator) needs 20 ms
(50 Hz): set ``period_ns = 20_000_000``. neutral_us / range_us [µs]: the ESC's stop pulse and
the offset of full throttle; polarity: the chip's output polarity (``normal`` for an ESC);
readback_tolerance_ns [ns]: how far a read-back duty cycle may differ from what was written
(default: one step of a 12-bit counter over the period; the kernel's sysfs reports what it
accepted, a driver that reads its registers back rounds to its steps); startup_timeout [s]: how
long an exported channel's files may take to appear (udev sets their permissions);
command_timeout [s]: the neutral guard process writes neutral when no setpoint came for this
long (a stalled or hung loop), as a CAN drive's ``thrusters.can.command_timeout`` zeroes its
current (an ESC has no timeout of its own); 0: only when rovd's process ends.

The dead band around neutral belongs to the thrust curve (the allocator's inverse jumps it);
this table maps a throttle to a pulse and nothing more.
"""

from __future__ import annotations

from typing import Annotated, Literal, Protocol

from pydantic import Field, model_validator

from rovd.config.base import NonNegative, Positive, StrictModel

Channel = Annotated[int, Field(ge=0, le=255, description="PWM channel of the chip")]


class PwmConfig(StrictModel):
    """The PWM chip and pulse shape (see the module docstring). Times in ns and µs as named."""

    chip: str = "/sys/class/pwm/pwmchip0"
    channels: list[Channel] = Field(default_factory=list)
    period_ns: Annotated[int, Field(ge=100_000, le=1_000_000_000)] = 2_500_000
    neutral_us: Positive = 1500.0
    range_us: Positive = 400.0
    polarity: Literal["normal", "inversed"] = "normal"
    readback_tolerance_ns: Annotated[int, Field(ge=0)] | None = None
    startup_timeout: Positive = 2.0
    command_timeout: NonNegative = 0.1

    @model_validator(mode="after")
    def _check(self) -> PwmConfig:
        if len(set(self.channels)) != len(self.channels):
            raise ValueError(f"thrusters.pwm.channels must be unique (got {self.channels})")
        lo_us, hi_us = self.neutral_us - self.range_us, self.neutral_us + self.range_us
        if lo_us <= 0.0 or hi_us * 1000.0 > self.period_ns:
            raise ValueError(
                f"pulses {lo_us:g}..{hi_us:g} µs (neutral_us ± range_us) must lie inside "
                f"the period (0, {self.period_ns / 1000.0:g} µs]"
            )
        return self

    @property
    def tolerance_ns(self) -> int:
        """[ns] the read-back tolerance in force (see ``readback_tolerance_ns``)."""
        if self.readback_tolerance_ns is not None:
            return self.readback_tolerance_ns
        return -(-self.period_ns // 4096)  # one step of a 12-bit counter, rounded up


class _Unit(Protocol):
    name: str
    current_limit: float


class _Thrusters(Protocol):
    backend: str
    unit: list[_Unit]
    pwm: PwmConfig
    vesc: object  # VescConfig: its ``command``


def check_command_path(cfg: _Thrusters) -> None:
    """A throttle backend (``pwm``, or ``vesc`` with ``command = "duty"``) takes setpoints in
    [−1, 1]: every unit's ``current_limit`` at most 1; ``pwm`` has one channel per thruster.

    Raises:
        ValueError: naming the field and the thrusters at fault.
    """
    throttle = cfg.backend == "pwm" or (
        cfg.backend == "vesc" and getattr(cfg.vesc, "command", "current") == "duty"
    )
    if not throttle:
        return
    over = [u.name for u in cfg.unit if u.current_limit > 1.0]
    if over:
        raise ValueError(
            f"thrusters {over}: backend {cfg.backend!r} takes a throttle in [-1, 1], so "
            "current_limit (the largest |command|) must be at most 1"
        )
    if cfg.backend == "pwm" and len(cfg.pwm.channels) != len(cfg.unit):
        raise ValueError(
            f"thrusters.pwm.channels needs one channel per thruster ({len(cfg.unit)}), "
            f"got {len(cfg.pwm.channels)}"
        )
