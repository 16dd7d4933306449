"""Bringing a sysfs PWM channel to the backend's pulse shape, in an order the kernel accepts.

The kernel refuses a ``duty_cycle`` above the ``period`` (EINVAL) at every write, so the order of
the two writes depends on which way the period moves; ``polarity`` changes only while the
output is disabled; and a PCA9685 has one prescaler for all 16 channels, so ``pwm-pca9685``
refuses a new period (EBUSY) while another channel is enabled on a different one
(HARDWARE_PROTOCOLS.md §9.4).
"""

from __future__ import annotations

import errno
import os
from collections.abc import Iterable

from .pulse import PulseShape
from .sysfs import PwmChip

_GONE = (errno.ENOENT, errno.ENODEV, errno.EIO, errno.EREMOTEIO, errno.ENXIO)


def free_period(chip: PwmChip, channels: Iterable[int], period_ns: int) -> None:
    """Disable those of ``channels`` whose period is not ``period_ns``, so that the shared
    prescaler may change (a channel that cannot be read is left for :func:`configure_channel`
    to report)."""
    for ch in channels:
        try:
            if chip.read_int(ch, "period") != period_ns:
                chip.write(ch, "enable", 0)
        except OSError:
            continue


def configure_channel(chip: PwmChip, ch: int, shape: PulseShape, polarity: str) -> None:
    """Export ``ch`` if it vanished, set polarity and period, neutral, enable; the period read
    back. Every failure is an ``OSError`` (see :func:`describe`)."""
    if not chip.exported(ch):
        chip.export(ch)
    if os.path.exists(chip.attr(ch, "polarity")) and chip.read(ch, "polarity") != polarity:
        chip.write(ch, "enable", 0)
        chip.write(ch, "polarity", polarity)
    period = chip.read_int(ch, "period")
    if period != shape.period_ns and shape.neutral_ns <= period:
        chip.write(ch, "duty_cycle", shape.neutral_ns)  # shrinking: the pulse first
        chip.write(ch, "period", shape.period_ns)
    elif period != shape.period_ns:
        chip.write(ch, "period", shape.period_ns)  # growing: the period first
    chip.write(ch, "duty_cycle", shape.neutral_ns)
    chip.write(ch, "enable", 1)
    back = chip.read_int(ch, "period")
    if back != shape.period_ns:
        raise OSError(f"period reads back {back} ns, {shape.period_ns} ns written")


def describe(e: OSError) -> str:
    """An OSError in a few words, with what it likely means for a PWM chip."""
    if e.errno is None:
        return str(e)
    text = f"{e.strerror or e} ({errno.errorcode.get(e.errno, 'errno ' + str(e.errno))})"
    if e.errno == errno.EBUSY:
        text += (
            " - a PCA9685 has one period for all its channels: another enabled channel runs "
            "at a different one"
        )
    elif e.errno in _GONE:
        text += " - the chip is gone (driver unbound or an I2C error?)"
    return text
