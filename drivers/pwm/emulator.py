"""An emulated sysfs PWM chip: a directory of plain files behind the kernel's rules.

For tests and benches without the hardware. :class:`EmulatedPwmChip` lays out
``<root>/pwmchipN`` like the kernel (``npwm``, ``export``, ``unexport``) and its
:attr:`~EmulatedPwmChip.files` is a :class:`~.sysfs.SysfsFiles` that applies the kernel's rules
(``Documentation/ABI/testing/sysfs-class-pwm``, ``drivers/pwm/core.c``) before writing the
plain file, so that the backend's own file I/O runs unchanged underneath:

- ``export`` M creates ``pwmM/`` (``period``, ``duty_cycle``, ``enable``, ``polarity``);
  EBUSY if it exists, EINVAL (the kernel: ENODEV) for M ≥ ``npwm``; ``unexport`` removes it;
- ``duty_cycle`` must be ≤ ``period`` and ``period`` ≥ ``duty_cycle`` (else EINVAL); ``enable``
  takes 0 or 1 and needs a period; ``polarity`` takes ``normal``/``inversed``, only while
  disabled (EBUSY); anything but a decimal number where one is due is EINVAL;
- a PCA9685 (``shared_period``, the default) has one prescaler for all 16 channels: a new period
  while another channel is enabled on a different one is EBUSY (``pwm-pca9685``).

Faults to inject: :meth:`~EmulatedPwmChip.fail` (the next writes of an attribute raise an errno,
as an I2C error does), :meth:`~EmulatedPwmChip.stick` (writes of ``duty_cycle`` are accepted
but the output keeps another value: the read-back differs) and
:meth:`~EmulatedPwmChip.unbind` (the driver goes: the chip's directory vanishes).
A process that writes the files directly (the neutral guard) sees plain files.
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

from .sysfs import SysfsFiles

_ATTRS = {"period": "0", "duty_cycle": "0", "enable": "0", "polarity": "normal"}


def _oserror(code: int, path: str) -> OSError:
    return OSError(code, os.strerror(code), path)


class _KernelRules(SysfsFiles):
    """The kernel's checks in front of plain files (see the module docstring)."""

    def __init__(self, chip: EmulatedPwmChip):
        self.chip = chip

    def write(self, path: str, text: str) -> None:
        c = self.chip
        p = Path(path)
        code = c.failing.get((p.parent.name, p.name))
        if code is not None:
            raise _oserror(code, path)
        if p.parent == c.path and p.name in ("export", "unexport"):
            self._export(p, text)
            return
        if p.parent.parent == c.path and p.name in _ATTRS and not self._attr(p, text):
            return
        super().write(path, text)

    def _export(self, p: Path, text: str) -> None:
        if not text.strip().isdigit() or int(text) >= self.chip.npwm:
            raise _oserror(errno.EINVAL, str(p))
        d = self.chip.path / f"pwm{int(text)}"
        if p.name == "unexport":
            if not d.is_dir():
                raise _oserror(errno.EINVAL, str(p))
            shutil.rmtree(d)
            return
        if d.exists():
            raise _oserror(errno.EBUSY, str(p))
        d.mkdir()
        for name, value in _ATTRS.items():
            (d / name).write_text(self.chip.initial.get(name, value) + "\n")

    def _attr(self, p: Path, text: str) -> bool:
        """Raise the kernel's errno for a refused value; False: taken but not applied."""
        d, value = p.parent, text.strip()
        if p.name == "polarity":
            if value not in ("normal", "inversed"):
                raise _oserror(errno.EINVAL, str(p))
            if _read(d / "enable") == "1":
                raise _oserror(errno.EBUSY, str(p))
            return True
        if not value.isdigit():
            raise _oserror(errno.EINVAL, str(p))
        n = int(value)
        if p.name == "enable" and (n not in (0, 1) or (n == 1 and int(_read(d / "period")) == 0)):
            raise _oserror(errno.EINVAL, str(p))
        if p.name == "duty_cycle" and n > int(_read(d / "period")):
            raise _oserror(errno.EINVAL, str(p))
        if p.name == "period":
            if n == 0 or n < int(_read(d / "duty_cycle")):
                raise _oserror(errno.EINVAL, str(p))
            if self.chip.shared_period and any(
                o != d and _read(o / "enable") == "1" and int(_read(o / "period")) != n
                for o in self.chip.path.glob("pwm[0-9]*")
            ):
                raise _oserror(errno.EBUSY, str(p))
        stuck = self.chip.stuck.get(d.name)
        if stuck is not None and p.name == "duty_cycle":
            # the write is taken, the output does not follow: the file shows the stuck value
            (d / "duty_cycle").write_text(f"{stuck}\n")
            return False
        return True


class EmulatedPwmChip:
    """A PWM chip ``pwmchip<index>`` with ``npwm`` channels under ``root``.

    ``initial``: the attribute values a newly exported channel shows (a PCA9685 after reset
    runs its prescaler's default of 200 Hz: ``period`` 5 ms). ``exported``: channels exported
    already (as a previous run leaves them).
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        *,
        index: int = 0,
        npwm: int = 16,
        shared_period: bool = True,
        initial: dict[str, str] | None = None,
        exported: tuple[int, ...] = (),
    ):
        self.path = Path(root) / f"pwmchip{index}"
        self.npwm = npwm
        self.shared_period = shared_period
        self.initial = {"period": "5000000", **(initial or {})}
        self.failing: dict[tuple[str, str], int] = {}
        self.stuck: dict[str, int] = {}
        self.path.mkdir(parents=True)
        (self.path / "npwm").write_text(f"{npwm}\n")
        for name in ("export", "unexport"):
            (self.path / name).write_text("")
        self.files: SysfsFiles = _KernelRules(self)
        for ch in exported:
            self.files.write(str(self.path / "export"), str(ch))

    def value(self, channel: int, name: str) -> str:
        """What the channel's attribute file holds now (``duty_cycle`` in ns, ...)."""
        return _read(self.path / f"pwm{channel}" / name)

    def pulse_us(self, channel: int) -> float:
        """The channel's pulse width now [µs]."""
        return int(self.value(channel, "duty_cycle")) / 1000.0

    def fail(self, channel: int | None, name: str, code: int = errno.EIO) -> None:
        """Writes of ``name`` (of ``pwm<channel>``, or of the chip's own file for None) fail
        with ``code`` until :meth:`heal`."""
        self.failing[(f"pwm{channel}" if channel is not None else self.path.name, name)] = code

    def stick(self, channel: int, duty_ns: int) -> None:
        """Writes of the channel's ``duty_cycle`` are taken but it keeps ``duty_ns``."""
        self.stuck[f"pwm{channel}"] = duty_ns

    def heal(self) -> None:
        """No more injected failures."""
        self.failing.clear()
        self.stuck.clear()

    def unbind(self) -> None:
        """The driver goes (unbound, its I2C device lost): the chip's directory vanishes."""
        shutil.rmtree(self.path)


def _read(path: Path) -> str:
    return path.read_text().strip()
