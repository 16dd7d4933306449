"""UTC for the loop's monotonic times, for the run logs' rows (``t_utc``) and events.

The control loop runs on ``time.monotonic()``, which never jumps; a row also carries UTC so a run
lines up with a DVL, a camera or a ROS log, and this clock keeps that UTC within a bound of the
system clock however the system clock is stepped or slewed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("rovd.runlog")


class WallClock:
    """UTC for the loop's monotonic times: ``utc(t) = t + offset``.

    The offset between ``time.time()`` and ``time.monotonic()`` is sampled at start (the
    tightest of a few back-to-back readings) and checked at every record: when the two clocks
    have drifted apart by more than ``resample_s`` (an NTP step, a slew that has added up, an
    operator's ``date -s``) it is sampled again, so UTC stays within ``resample_s`` of the system
    clock while monotonic time, and so the control loop, never jumps. ``simulated``: the loop's
    times are a lock-step clock's, not ``time.monotonic()``; UTC then starts at the wall-clock
    time of the first record and follows the real clocks' steps.
    """

    def __init__(
        self,
        simulated: bool = False,
        resample_s: float = 1e-3,
        wall_time: Callable[[], float] = time.time,
    ):
        self.simulated = simulated
        self.resample_s = resample_s
        self.steps = 0  # re-samples after the start
        self._time = wall_time
        self._lock = threading.Lock()  # the loop's thread and any thread that logs an event
        self._real = self._sample()  # time.time() - time.monotonic()
        self.offset: float | None = None if simulated else self._real

    def _sample(self, tries: int = 3) -> float:
        best_gap, best = float("inf"), 0.0
        for _ in range(tries):
            m0 = time.monotonic()
            w = self._time()
            m1 = time.monotonic()
            if m1 - m0 < best_gap:
                best_gap, best = m1 - m0, w - (m0 + m1) / 2
        return best

    def utc(self, t: float) -> float:
        """UTC [s since 1970] of the loop's time ``t`` [s]; re-samples on a clock step."""
        with self._lock:
            real = self._time() - time.monotonic()
            if abs(real - self._real) > self.resample_s:
                real = self._sample()  # confirm: one reading can be split by a preemption
                if abs(real - self._real) > self.resample_s:
                    step = real - self._real
                    self._real = real
                    if self.offset is not None:
                        self.offset += step
                    self.steps += 1
                    (log.warning if abs(step) >= 0.05 else log.debug)(
                        "run log: the wall clock moved by %+.3f s against monotonic time; UTC "
                        "offset sampled again",
                        step,
                    )
            if self.offset is None:  # lock-step: the first record is "now"
                self.offset = self._time() - t
            return t + self.offset
