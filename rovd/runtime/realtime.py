"""Real-time options of the daemon (SCHED_FIFO, mlockall, gc.freeze, CPU affinity).

Each option is tried and its outcome reported; a refusal is a warning, never a failure, so a
development machine runs the same binary as the vehicle (as ros2_control_node does).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys
import time

from rovd.config import RealtimeConfig

MCL_CURRENT, MCL_FUTURE = 1, 2


def apply_realtime(cfg: RealtimeConfig) -> dict[str, str]:
    """Apply the scheduling and memory options (not gc.freeze: that comes after start-up)."""
    report: dict[str, str] = {}
    sys.setswitchinterval(cfg.gil_switch_interval_s)
    report["gil_switch_interval"] = f"ok {cfg.gil_switch_interval_s * 1e3:g} ms"
    if cfg.cpu_affinity is not None:
        try:
            os.sched_setaffinity(0, cfg.cpu_affinity)
            report["cpu_affinity"] = f"ok {sorted(os.sched_getaffinity(0))}"
        except OSError as e:
            report["cpu_affinity"] = f"refused: {e.strerror}"
    if cfg.sched_fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.sched_fifo_priority))
            report["sched_fifo"] = f"ok priority {cfg.sched_fifo_priority}"
        except OSError as e:
            report["sched_fifo"] = f"refused: {e.strerror}"
    if cfg.mlockall:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            report["mlockall"] = "ok"
        else:
            report["mlockall"] = f"refused: {os.strerror(ctypes.get_errno())}"
    return report


def freeze_heap(cfg: RealtimeConfig) -> str | None:
    """``gc.freeze()`` once start-up is done: the start-up heap is never scanned again."""
    if not cfg.gc_freeze:
        return None
    gc.collect()
    gc.freeze()
    return f"ok ({gc.get_freeze_count()} objects frozen)"


class GcWatch:
    """Times every garbage collection through ``gc.callbacks``: count and longest pause [s] per
    generation, so a loop stall can be told apart from a collector pause; ``in_tick`` (set by
    the loop around each tick) counts the collections that ran inside a tick."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.longest = [0.0, 0.0, 0.0]
        self.in_tick = False
        self.inside_ticks = 0
        self.in_loop = False
        self.longest_in_loop = [0.0, 0.0, 0.0]  # the same, once the loop runs (no start-up)
        self._t0 = 0.0
        gc.callbacks.append(self._cb)

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            g = info.get("generation", 0)
            self.count[g] += 1
            dt = time.perf_counter() - self._t0
            self.longest[g] = max(self.longest[g], dt)
            if self.in_loop:
                self.longest_in_loop[g] = max(self.longest_in_loop[g], dt)
            self.inside_ticks += self.in_tick

    def summary(self) -> dict[str, list | int]:
        return {
            "collections": list(self.count),
            "longest_ms": [x * 1e3 for x in self.longest],
            "longest_in_loop_ms": [x * 1e3 for x in self.longest_in_loop],
            "inside_ticks": self.inside_ticks,
        }

    def close(self) -> None:
        if self._cb in gc.callbacks:
            gc.callbacks.remove(self._cb)


class SlackCollector:
    """Python's generational collector, run by the loop in its slack instead of by allocation.

    Automatic collection starts whenever an allocation pushes the young generation over its
    threshold, i.e. in the middle of whatever runs then: a tick, 0.4-1.6 ms here per young
    collection, a few per second. :meth:`start` turns it off; the loop calls :meth:`collect_due`
    after each tick has sent its setpoints, which runs the collection Python would have run by
    then (same generations, same thresholds: ``gc.get_count`` keeps counting while disabled),
    so cycles are still freed, at a moment the loop chooses. :meth:`stop` gives it back.
    One difference: Python skips a due full collection while few objects have survived since
    the last one; here it runs, which is why it takes over only a frozen heap (:meth:`start`):
    after ``gc.freeze`` the heap a full collection scans is what survived since start-up.
    """

    def __init__(self) -> None:
        self.thresholds = gc.get_threshold()
        self.active = False

    def start(self, frozen: bool) -> None:
        """Take collection over from allocation; only over a frozen start-up heap (``frozen``):
        without ``gc.freeze`` a full collection scans the whole heap, longer than a tick's
        slack (13-16 ms here), and Python's own rule that skips most of those cannot be
        followed from Python."""
        self.thresholds = gc.get_threshold()
        self.active = frozen and gc.isenabled() and self.thresholds[0] > 0
        if self.active:
            gc.disable()

    def collect_due(self) -> int:
        """Collect the oldest generation whose threshold is passed; its number, or -1."""
        if not self.active:
            return -1
        c0, c1, c2 = gc.get_count()
        t0, t1, t2 = self.thresholds
        if c0 <= t0:
            return -1
        gen = 2 if c2 > t2 else (1 if c1 > t1 else 0)  # the oldest due, as Python picks
        gc.collect(gen)
        return gen

    def stop(self) -> None:
        if self.active:
            gc.enable()
            self.active = False
