"""Linux sysfs PWM, the files and nothing else (the kernel's ``sysfs-class-pwm`` ABI document).

A chip is a directory ``/sys/class/pwm/pwmchipN`` with ``npwm`` (how many channels), ``export``
and ``unexport`` (write a channel number); an exported channel M is ``pwmchipN/pwmM/`` with
``period`` and ``duty_cycle`` [ns] (``duty_cycle`` ≤ ``period``, else the write fails with
EINVAL), ``enable`` (0 / 1) and ``polarity`` (``normal`` / ``inversed``). Each write is one
``write()`` of the decimal text; a refused value is an ``OSError`` with the kernel's errno, and
when the chip's driver goes (unbound, its I2C device gone) its files vanish or fail (ENODEV,
EIO): every failure is an ``OSError`` for the caller to judge.

:class:`SysfsFiles` is the I/O (one open-write-close per value, as ``echo v > file`` does), kept
apart so that a test can put the kernel's rules in front of a directory of plain files
(:mod:`.emulator`).
"""

from __future__ import annotations

import os

ATTRS = ("period", "duty_cycle", "enable")
"""The files of a channel the backend writes every time it configures one."""


class SysfsFiles:
    """Read and write sysfs attribute files; every failure is an ``OSError``."""

    def read(self, path: str) -> str:
        """The file's text, stripped."""
        fd = os.open(path, os.O_RDONLY)
        try:
            return os.read(fd, 64).decode("ascii", "replace").strip()
        finally:
            os.close(fd)

    def write(self, path: str, text: str) -> None:
        """``text`` in one ``write()`` (sysfs takes a value per write). Never creates a file: a
        missing attribute is a missing device, not a file to make."""
        fd = os.open(path, os.O_WRONLY | os.O_TRUNC)
        try:
            data = text.encode("ascii")
            if os.write(fd, data) != len(data):
                raise OSError(f"short write to {path}")
        finally:
            os.close(fd)


class PwmChip:
    """One sysfs PWM chip at ``path`` (``/sys/class/pwm/pwmchipN``)."""

    def __init__(self, path: str, files: SysfsFiles | None = None):
        self.path = path
        self.files = files if files is not None else SysfsFiles()

    def attr(self, channel: int, name: str) -> str:
        """The path of ``name`` of ``channel``."""
        return os.path.join(self.path, f"pwm{channel}", name)

    def npwm(self) -> int:
        """How many channels the chip has."""
        return int(self.files.read(os.path.join(self.path, "npwm")))

    def exported(self, channel: int) -> bool:
        """The channel's directory exists."""
        return os.path.isdir(os.path.join(self.path, f"pwm{channel}"))

    def export(self, channel: int) -> None:
        """Ask the kernel for the channel's directory."""
        self.files.write(os.path.join(self.path, "export"), str(channel))

    def writable(self, channel: int) -> bool:
        """Every attribute the backend writes is there and writable (udev may set the
        permissions a moment after the export)."""
        return all(os.access(self.attr(channel, a), os.W_OK) for a in ATTRS)

    def read(self, channel: int, name: str) -> str:
        return self.files.read(self.attr(channel, name))

    def read_int(self, channel: int, name: str) -> int:
        """An integer attribute; a non-integer is reported as ``OSError`` like a failed read."""
        text = self.read(channel, name)
        try:
            return int(text)
        except ValueError:
            raise OSError(f"{self.attr(channel, name)}: not an integer: {text!r}") from None

    def write(self, channel: int, name: str, value: int | str) -> None:
        self.files.write(self.attr(channel, name), str(value))
