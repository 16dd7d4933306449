"""ESCs on Linux sysfs PWM behind the thruster-backend seam (HARDWARE_PROTOCOLS.md §9.4, §5.3).

The setpoint of each thruster is a throttle u ∈ [−1, 1] (a thrust-curve thruster's command);
:class:`~.pulse.PulseShape` makes it a pulse width, written to the thruster's channel's
``duty_cycle`` every tick. The lifecycle, the setpoint checks and the clip to ``current_limit``
are :class:`~rovd.drivers.can.base.ThrusterBackend`'s (the one owner of those rules; this backend
has no bus, as the loopback has none); here is what PWM adds.

Neutral on every path that does not command: construction writes nothing; :meth:`start`
exports and configures every channel (period, neutral, enabled: the ESC arms and stays still);
``send(..., enable=False)`` (off, e-stop, fault: the daemon's core then commands nothing),
a fault seen on any channel, :meth:`zero`, :meth:`stop` and ``atexit`` write neutral; and the
neutral guard (:mod:`.guard`), a separate process, writes neutral when rovd's process ends in a
way no code of it survives (SIGKILL, a crash). Outputs stay enabled at neutral after stop: a
T200's ESC with no pulse also stops, but it disarms, and neutral is what keeps it armed and
still. A PWM output keeps its pulse if the loop stalls (an ESC has no command timeout): the
guard stands in for one, writing neutral when no setpoint came for ``command_timeout``.

Supervision, as far as the hardware allows: a PWM output reports nothing back, no current, no
speed, no heartbeat. What can be checked is checked every tick: each write, then a read-back of
``duty_cycle`` (within ``tolerance_ns``) and ``enable``; a write that fails, a read-back that
differs, an output found disabled and the chip gone (its files vanish or fail: driver unbound,
I2C error) are each a fault naming the channel, held until the operator's reset
(:meth:`reinit`), and neutral goes to every channel while one is held. No heartbeat means no
unit can be *lost* (:meth:`lost` is empty) and ``heartbeat_age`` is ``inf``; whether the
thrusters push at all only the daemon's thrust check can tell (it is the only feedback).
"""

from __future__ import annotations

import asyncio
import atexit
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from rovd.drivers.can.base import (
    AmplifierParams,
    AmplifierStatus,
    BackendParams,
    StartupError,
    ThrusterBackend,
)

from . import guard
from .pulse import PulseShape
from .setup import configure_channel, describe, free_period
from .sysfs import PwmChip, SysfsFiles

FEEDBACK = (
    "none from the hardware: a PWM output reports no current, speed or heartbeat; each write "
    "is read back (duty_cycle, enable) and the thrust check is the only sign of thrust"
)
"""What status says about the feedback this backend has (it never claims more)."""


class PwmParams(Protocol):
    """The PWM chip and pulse shape (duck-typed: rovd's PwmConfig fits)."""

    chip: str
    channels: Sequence[int]
    period_ns: int
    neutral_us: float
    range_us: float
    polarity: str
    startup_timeout: float
    command_timeout: float  # [s], 0: none

    @property
    def tolerance_ns(self) -> int: ...


class PwmBackend(ThrusterBackend):
    """One sysfs PWM chip; thruster ``k`` (``units[k]``) on channel ``pwm.channels[k]``.

    ``files``: the sysfs I/O (a test passes the emulated kernel's); ``guard``: start the
    neutral guard process (see the module docstring).

    Raises:
        ValueError: channel count differs from the units', a unit's ``current_limit`` is above
            1 (a throttle is a fraction), or the pulse shape does not fit its period.
    """

    unit_noun = "ESC"

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        pwm: PwmParams,
        *,
        clock: Callable[[], float] = time.monotonic,
        files: SysfsFiles | None = None,
        guard: bool = True,
    ):
        super().__init__(units, None, clock=clock)
        if len(pwm.channels) != len(units):
            raise ValueError(
                f"{len(units)} thrusters need as many PWM channels, not {pwm.channels}"
            )
        over = [u.node_id for u in units if u.current_limit > 1.0]
        if over:
            raise ValueError(f"ESC {over}: a throttle is in [-1, 1]; current_limit must be <= 1")
        self.params = pwm
        self.shape = PulseShape.of(pwm)
        self.tolerance_ns = int(pwm.tolerance_ns)
        self.chip = PwmChip(pwm.chip, files)
        self.channel = dict(zip(self.nodes, pwm.channels, strict=True))
        self._pulse = dict.fromkeys(self.nodes, self.shape.neutral_ns)  # [ns] last written
        self._enabled: dict[int, bool | None] = dict.fromkeys(self.nodes, None)
        self._checked: dict[int, float] = {}  # node -> clock time of its last good read-back
        self._faults: dict[int, str] = {}  # node -> first reason, held until reinit()
        self._error_code: dict[int, int] = {}
        self._want_guard = guard
        self._guard: subprocess.Popen[bytes] | None = None
        self._io = False  # True from start until release: the chip may be written

    @classmethod
    def from_config(cls, cfg: BackendParams, **kwargs: Any) -> PwmBackend:
        """The backend for rovd's ThrustersConfig: ``cfg.unit`` on ``cfg.pwm``."""
        return cls(cfg.unit, cfg.pwm, **kwargs)  # type: ignore[attr-defined]

    # -- lifecycle --------------------------------------------------------------------------

    async def _start(self) -> None:
        """Export every channel (waiting ≤ ``startup_timeout`` for its files), set the period
        and polarity, neutral, enable, and check it all by read-back; then the guard.

        Raises:
            StartupError: naming the chip or channel and what failed.
        """
        try:
            npwm = self.chip.npwm()
        except (OSError, ValueError) as e:
            raise StartupError(f"PWM chip {self.chip.path}: not readable ({e})") from e
        bad = [c for c in self.channel.values() if not 0 <= c < npwm]
        if bad:
            raise StartupError(f"PWM chip {self.chip.path} has {npwm} channels: no channel {bad}")
        self._io = True
        for node, ch in self.channel.items():
            if not self.chip.exported(ch):
                try:
                    self.chip.export(ch)
                except OSError as e:
                    raise StartupError(self._name(node, f"export failed: {e}")) from e
        deadline = time.monotonic() + self.params.startup_timeout
        while not all(self.chip.writable(ch) for ch in self.channel.values()):
            if time.monotonic() > deadline:
                slow = [c for c in self.channel.values() if not self.chip.writable(c)]
                raise StartupError(
                    f"PWM channels {slow} of {self.chip.path}: files not writable after "
                    f"{self.params.startup_timeout:g} s (permissions: a udev rule for its group?)"
                )
            await asyncio.sleep(0.005)
        free_period(self.chip, self.channel.values(), self.shape.period_ns)
        for node in self.nodes:
            why = self._configure(node)
            if why is not None:
                raise StartupError(self._name(node, why))
        if self._want_guard:
            self._start_guard()
        atexit.register(self.close)

    def _release(self) -> None:
        """Neutral on every channel (left enabled: the ESCs stay armed and still), then the
        guard ends (its own neutral once more); the chip is not written after this."""
        self.zero()
        self._io = False
        atexit.unregister(self.close)
        g, self._guard = self._guard, None
        if g is not None:
            try:
                if g.stdin is not None:
                    g.stdin.close()
                g.wait(timeout=2.0)
            except Exception:
                self.count("guard_exit")

    # -- the tick ---------------------------------------------------------------------------

    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        """One pulse per channel: the clipped throttle's, or neutral for all if the loop
        commands nothing or a fault is held. Each write read back. Returns the throttles sent."""
        if enable and self._faults:
            self.count("unhealthy_zeroed")
        if not enable or self._faults:
            currents = self._zeros
        self._feed_guard()
        out = []
        for node, u in zip(self.nodes, currents, strict=True):
            u = max(-1.0, min(1.0, self.clip(node, u)))
            self._put(node, self.shape.pulse_ns(u))
            out.append(u)
        return out

    def zero(self) -> None:
        """Neutral on every channel now (never raises; no-op before start and after stop)."""
        for node in self.nodes:
            self._put(node, self.shape.neutral_ns)

    def _put(self, node: int, pulse_ns: int) -> None:
        """Write ``pulse_ns`` to the node's channel and read it back; a failure is a fault."""
        if not self._io:
            return
        ch = self.channel[node]
        self._pulse[node] = pulse_ns
        try:
            self.chip.write(ch, "duty_cycle", pulse_ns)
        except OSError as e:
            self._fault(node, f"writing duty_cycle {pulse_ns} ns failed: {describe(e)}", e)
            return
        try:
            back = self.chip.read_int(ch, "duty_cycle")
            on = self.chip.read(ch, "enable")
        except OSError as e:
            self._fault(node, f"read-back failed: {describe(e)}", e)
            return
        self._enabled[node] = on == "1"
        if abs(back - pulse_ns) > self.tolerance_ns:
            self._fault(node, f"duty_cycle reads back {back} ns, {pulse_ns} ns written")
        elif on != "1":
            self._fault(node, f"output disabled (enable reads {on!r}): no pulse reaches the ESC")
        else:
            self._checked[node] = self._clock()

    # -- supervision ------------------------------------------------------------------------

    def lost(self, now: float) -> list[int]:
        """None: a PWM output has no heartbeat to lose (see the module docstring)."""
        return []

    def faults(self, now: float, lateness: float = 0.0) -> list[str]:
        """The held faults, each naming the channel; the guard's end while running is one."""
        out = [self._faults[n] for n in self.nodes if n in self._faults]
        g = self._guard
        if g is not None and g.poll() is not None:
            out.append(f"PWM neutral guard exited ({g.returncode}): no neutral if rovd is killed")
        return out

    def reinit(self) -> None:
        """The operator's reset: forget the held faults and configure each channel again
        (export if it vanished, period, neutral, enable); what fails is held again."""
        if not self._io:
            return
        self._faults.clear()
        free_period(self.chip, self.channel.values(), self.shape.period_ns)
        for node in self.nodes:
            why = self._configure(node)
            if why is not None:
                self._fault(node, why)

    def status(self) -> list[AmplifierStatus]:
        """Per ESC what the output shows: NEUTRAL / COMMANDING / FAULT; ``current`` NaN and
        ``heartbeat_age`` inf (there are none), ``status_age`` the age of the last good
        read-back; ``error_code`` the errno of its last failed write or read (0 if none)."""
        now = self._clock()
        out = []
        for n in self.nodes:
            if n in self._faults:
                state = "FAULT"
            elif not self._io:
                state = "STOPPED" if self._closed else "NOT STARTED"
            else:
                state = "NEUTRAL" if self._pulse[n] == self.shape.neutral_ns else "COMMANDING"
            t = self._checked.get(n)
            out.append(
                AmplifierStatus(
                    node=n,
                    statusword=0,
                    state=state,
                    current=math.nan,
                    heartbeat_age=math.inf,
                    lost=False,
                    fault=n in self._faults,
                    nmt="n/a",
                    error_code=self._error_code.get(n, 0),
                    status_age=math.inf if t is None else now - t,
                )
            )
        return out

    def diagnostics(self) -> dict[str, object]:
        """Counters, the feedback there is, and per ESC its channel, pulse and enable."""
        g = self._guard
        return {
            **super().diagnostics(),
            "feedback": FEEDBACK,
            "chip": self.chip.path,
            "period_ns": self.shape.period_ns,
            "guard": None if g is None else ("running" if g.poll() is None else g.returncode),
            "channels": {
                n: {
                    "channel": self.channel[n],
                    "pulse_us": self._pulse[n] / 1000.0,
                    "enable": self._enabled[n],
                    "fault": self._faults.get(n),
                }
                for n in self.nodes
            },
        }

    # -- configuration ----------------------------------------------------------------------

    def _configure(self, node: int) -> str | None:
        """Bring the node's channel to our period, polarity, neutral and enabled, and check it;
        None when all went through, else what failed."""
        try:
            configure_channel(self.chip, self.channel[node], self.shape, self.params.polarity)
        except OSError as e:
            self._error_code[node] = e.errno or 0
            return f"configuring failed: {describe(e)}"
        self._put(node, self.shape.neutral_ns)
        return self._faults.get(node)

    def _start_guard(self) -> None:
        paths = [self.chip.attr(ch, "duty_cycle") for ch in self.channel.values()]
        timeout = float(self.params.command_timeout)
        neutral = str(self.shape.neutral_ns)
        cmd = [sys.executable, "-I", "-S", guard.__file__, repr(timeout), neutral, *paths]
        try:
            self._guard = subprocess.Popen(cmd, stdin=subprocess.PIPE, start_new_session=True)
        except OSError as e:
            raise StartupError(f"PWM neutral guard did not start: {e}") from e
        assert self._guard.stdin is not None
        os.set_blocking(self._guard.stdin.fileno(), False)  # the loop never waits on it

    def _feed_guard(self) -> None:
        """One byte to the guard: a setpoint came (its command timeout starts over)."""
        g = self._guard
        if g is None or g.stdin is None:
            return
        try:
            os.write(g.stdin.fileno(), b".")
        except OSError:  # full (the guard is not reading) or broken (gone): faults() says so
            self.count("guard_pipe")

    def _fault(self, node: int, why: str, exc: OSError | None = None) -> None:
        self.count("io_error" if exc is not None else "readback_mismatch")
        if exc is not None:
            self._error_code[node] = exc.errno or 0
        self._faults.setdefault(node, self._name(node, why))

    def _name(self, node: int, why: str) -> str:
        return f"ESC {node} (PWM channel {self.channel[node]} of {self.chip.path}): {why}"
