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
    generation, so a loop stall can be told apart from a collector pause."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.longest = [0.0, 0.0, 0.0]
        self._t0 = 0.0
        gc.callbacks.append(self._cb)

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            g = info.get("generation", 0)
            self.count[g] += 1
            self.longest[g] = max(self.longest[g], time.perf_counter() - self._t0)

    def summary(self) -> dict[str, list]:
        return {"collections": list(self.count), "longest_ms": [x * 1e3 for x in self.longest]}

    def close(self) -> None:
        if self._cb in gc.callbacks:
            gc.callbacks.remove(self._cb)
