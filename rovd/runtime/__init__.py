"""The running daemon: the fixed-rate asyncio loop (``daemon``), its clocks (``clock``,
``wallclock``), real-time options, the tick's stage timing (``stages``), signal handling,
logging format, the run logs (``runlog``, ``mcaplog``, opened together by ``runlogs``, their
files ``logfiles``; the record and its formats are ``rovd.records``), and what the daemon
drives beside the core: the thrust-direction check (``thrustwatch``), the commissioning test
(``commissioning``) and the status (``status``).

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.runtime.clock import LockstepClock, SleepClock, Tick, TimerfdClock
    from rovd.runtime.daemon import Daemon

__all__ = ["Daemon", "LockstepClock", "SleepClock", "Tick", "TimerfdClock"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.runtime.clock": ("LockstepClock", "SleepClock", "Tick", "TimerfdClock"),
        "rovd.runtime.daemon": ("Daemon",),
    },
)
