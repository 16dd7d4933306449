"""Clocks for the control loop: absolute-deadline wall clock (timerfd) and a lock-step clock.

The loop asks a clock for the next tick and gets ``Tick(index, deadline, now, missed)``. Time is
``time.monotonic()`` seconds (CLOCK_MONOTONIC, shared by every process on the machine, so the
bench and the daemon can compare stamps).

Why timerfd: asyncio rounds every selector timeout up to a whole millisecond, so any loop built
on ``asyncio.sleep`` wakes 0-1 ms late and, with relative sleeps, drifts. A periodic timerfd armed
on CLOCK_MONOTONIC with an absolute first expiry wakes on the grid ``t0 + k*period`` and counts
expirations the process slept through (REALTIME_NOTES.md).

Why wake early: on a VM (and on any core that idles), the wake-up itself is late by the time
the core takes to leave its idle state and the event loop to reach the tick, 0.1-0.4 ms here;
arming the timer ``wake_early`` before each grid point and spinning the rest of the way makes
the tick start on the grid whenever the wake-up is late by less than that, at the price of at
most ``wake_early`` of CPU per tick.
"""

from __future__ import annotations

import asyncio
import ctypes
import ctypes.util
import os
import struct
import time
from dataclasses import dataclass

CLOCK_MONOTONIC = 1
TFD_TIMER_ABSTIME = 1
TFD_NONBLOCK = os.O_NONBLOCK
TFD_CLOEXEC = os.O_CLOEXEC


@dataclass(frozen=True, slots=True)
class Tick:
    """One wake-up: ``index`` on the grid, its ``deadline`` and the actual wake time ``now`` [s].

    ``missed`` counts whole periods that passed without a wake-up before this one (overrun).
    """

    index: int
    deadline: float
    now: float
    missed: int

    @property
    def lateness(self) -> float:
        return self.now - self.deadline


class _timespec(ctypes.Structure):
    _fields_ = (("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long))


class _itimerspec(ctypes.Structure):
    _fields_ = (("it_interval", _timespec), ("it_value", _timespec))


_libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def _timerfd_create() -> int:
    fd = _libc.timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)
    if fd < 0:
        err = ctypes.get_errno()
        raise OSError(err, f"timerfd_create: {os.strerror(err)}")
    return fd


def _ts_ns(ns: int) -> _timespec:
    return _timespec(ns // 1_000_000_000, ns % 1_000_000_000)


def _timerfd_settime_abs(fd: int, first_ns: int, period_ns: int) -> None:
    spec = _itimerspec(_ts_ns(period_ns), _ts_ns(first_ns))
    if _libc.timerfd_settime(fd, TFD_TIMER_ABSTIME, ctypes.byref(spec), None) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"timerfd_settime: {os.strerror(err)}")


class TimerfdClock:
    """Periodic absolute wake-ups on ``start + k*period`` through a timerfd in the asyncio loop.

    Drift-free by construction: the kernel keeps the grid; a late wake-up does not shift later
    deadlines. When several expirations are read at once, the ticks in between are *skipped*
    (not replayed) and reported as ``missed``: the loop's policy for a very late tick.

    ``wake_early`` [s], below half a period: the timer fires that long before each grid point
    and :meth:`next_tick` spins on the clock until the grid point itself (module docstring). A
    loop that was blocked until less than ``wake_early`` before the next grid point therefore
    skips the tick it was late for (counted in ``missed``) and serves the next one on time.
    """

    def __init__(self, period: float, start: float | None = None, wake_early: float = 0.0):
        if not period > 0:
            raise ValueError("period must be > 0")
        if not 0.0 <= wake_early < period / 2:
            raise ValueError("wake_early must be >= 0 and below half a period")
        self.period = period
        self.wake_early = wake_early
        # The grid in whole nanoseconds, as the kernel keeps it: deadlines computed in float
        # seconds from a period the kernel rounded would drift from its expirations (0.3 ns per
        # tick at 120 Hz, a millisecond an hour), and the early wake-up would absorb the drift.
        self._period_ns = round(period * 1e9)
        self._start_ns = round(((time.monotonic() + period) if start is None else start) * 1e9)
        self.start = self._start_ns / 1e9
        self.spun_s = 0.0  # CPU time spent waiting for grid points [s], for the run's summary
        self._fd = _timerfd_create()
        early_ns = round(wake_early * 1e9)
        _timerfd_settime_abs(self._fd, self._start_ns - early_ns, self._period_ns)
        self._index = -1
        self._pending = 0
        self._waiter: asyncio.Future[int] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    def _on_readable(self) -> None:
        try:
            (count,) = struct.unpack("Q", os.read(self._fd, 8))
        except BlockingIOError:
            return
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(count)
        else:
            self._pending += count

    async def next_tick(self) -> Tick:
        """Wait for the next grid point; never returns before its deadline."""
        loop = asyncio.get_running_loop()
        if self._loop is None:
            self._loop = loop
            loop.add_reader(self._fd, self._on_readable)
        if self._pending:
            count, self._pending = self._pending, 0
        else:
            self._waiter = loop.create_future()
            count = await self._waiter
            self._waiter = None
        now = time.monotonic()
        self._index += count
        deadline = self.deadline(self._index)
        if now < deadline:  # woke early as armed: the rest of the way on the CPU
            t0 = now
            clock = time.monotonic
            while now < deadline:
                now = clock()
            self.spun_s += now - t0
        return Tick(self._index, deadline, now, count - 1)

    def deadline(self, index: int) -> float:
        """Grid point ``index`` [s]: ``start + index * period`` on the kernel's own nanosecond
        grid."""
        return (self._start_ns + index * self._period_ns) / 1e9

    def close(self) -> None:
        if self._fd >= 0:
            if self._loop is not None and not self._loop.is_closed():
                self._loop.remove_reader(self._fd)
            os.close(self._fd)
            self._fd = -1


class SleepClock:
    """The naive baseline: ``await asyncio.sleep(period)`` after each tick. It drifts.

    Kept only for the loop benchmark, to show what the timerfd clock buys.
    """

    def __init__(self, period: float, start: float | None = None):
        self.period = period
        self.start = time.monotonic() if start is None else start
        self._index = -1

    async def next_tick(self) -> Tick:
        if self._index >= 0:
            await asyncio.sleep(self.period)
        self._index += 1
        now = time.monotonic()
        return Tick(self._index, self.start + self._index * self.period, now, 0)

    def close(self) -> None:
        pass


class LockstepClock:
    """Simulated time advanced by its driver (the bench or a test), not by the wall clock.

    ``next_tick`` returns at once with ``now == deadline``; the driver calls it as fast as the
    plant can be stepped, so an experiment runs faster than real time through the same loop code.
    """

    def __init__(self, period: float, start: float = 0.0):
        self.period = period
        self.start = start
        self._index = -1

    @property
    def now(self) -> float:
        return self.start + max(self._index, 0) * self.period

    def advance(self) -> Tick:
        """The next tick, at once (the driver's synchronous form of ``next_tick``)."""
        self._index += 1
        t = self.start + self._index * self.period
        return Tick(self._index, t, t, 0)

    async def next_tick(self) -> Tick:
        return self.advance()

    def close(self) -> None:
        pass
