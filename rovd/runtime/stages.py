"""Where a tick's time goes: per-stage histograms kept by the daemon itself.

Each tick the loop takes ``time.perf_counter_ns()`` at its stage boundaries (one integer per
boundary in a preallocated list) and :meth:`StageTimes.record` adds the deltas to fixed
histograms: no object is made per tick, so measuring does not add the churn it is meant to find.
A histogram has 1 µs bins up to 2 ms and one overflow bin (the exact maximum and the sum are kept
besides), so p50/p99 are exact to 1 µs below 2 ms; beyond, the maximum tells.

Two windows: the whole run, and the last completed ``window_s`` (10 s) for ``rovctl status``,
so a status read during a mission shows now, not the start-up.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

STAGES: tuple[str, ...] = (
    "read",  # the drivers' latest measurements
    "estimate",  # estimator update and the freshness verdicts
    "ops",  # queued operator requests applied at the tick boundary
    "faults",  # the amplifiers' health (backend.faults)
    "references",  # ramps, failsafes on the inputs, references sampled, errors to body frame
    "control",  # the control laws (TrackingController.step) and the output's failsafes
    "allocation",  # thrust allocation (and a saturated tick's second allocation)
    "encode",  # the backend's per-amplifier work around the frames (clip, per mille, pack)
    "send",  # the frames handed to the bus (bus.send), summed over the tick
    "supervise",  # after the setpoints went: the thrust-direction check, a commissioning test
    "log",  # the run-log row handed to its writer
    "telemetry",  # the telemetry record handed to its publisher
)
"""Stages in the order a tick runs them."""

TOTALS: tuple[str, ...] = ("compute", "tick", "lateness")
"""compute: wake-up to the last setpoint frame sent (read..send); tick: wake-up to the end of
the tick (log and telemetry included); lateness: wake-up minus its grid point."""

NAMES = STAGES + TOTALS
BINS = 2000  # 1 µs bins, [0, 2 ms); one more for everything above


class _Hist:
    __slots__ = ("bins", "max_ns", "n", "sum_ns")

    def __init__(self) -> None:
        self.bins = [0] * (BINS + 1)
        self.n = 0
        self.sum_ns = 0
        self.max_ns = 0

    def copy_from(self, other: _Hist) -> None:
        self.bins[:] = other.bins  # one C-level copy: this runs on the loop's thread
        self.n, self.sum_ns, self.max_ns = other.n, other.sum_ns, other.max_ns

    def add(self, ns: int) -> None:
        if ns < 0:
            ns = 0
        k = ns // 1000
        self.bins[k if k < BINS else BINS] += 1
        self.n += 1
        self.sum_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns

    def quantiles_us(self, qs: Sequence[float]) -> list[float]:
        """The ``qs`` quantiles [µs]: the upper edge of each one's bin, or the maximum if
        smaller; the maximum beyond 2 ms. One numpy pass (a status request runs on the loop's
        thread)."""
        if self.n == 0:
            return [float("nan")] * len(qs)
        import numpy as np  # here, not at the top: rovctl formats summaries without numpy

        cum = np.cumsum(np.asarray(self.bins, dtype=np.int64))
        mx = self.max_ns / 1e3
        out = []
        for k in np.searchsorted(cum, [q * self.n for q in qs]).tolist():
            out.append(min(float(k + 1), mx) if k < BINS else mx)
        return out

    def quantile_us(self, q: float) -> float:
        """The ``q`` quantile [µs] (see :meth:`quantiles_us`)."""
        return self.quantiles_us([q])[0]

    def summary(self) -> dict[str, float | int]:
        if self.n == 0:
            return {"n": 0}
        p50, p99, p999 = self.quantiles_us((0.5, 0.99, 0.999))
        return {
            "n": self.n,
            "mean_us": round(self.sum_ns / self.n / 1e3, 2),
            "p50_us": p50,
            "p99_us": p99,
            "p999_us": p999,
            "max_us": round(self.max_ns / 1e3, 1),
        }


class StageTimes:
    """Per-stage histograms of the ticks: the run so far and the last ``window_s``.

    The loop writes boundary times into ``marks`` (``perf_counter_ns``; index 0 the wake-up,
    index k+1 the end of stage k) and calls :meth:`record` once per tick. ``send`` is the one
    stage measured inside another (the bus calls within the backend's work): pass its summed
    nanoseconds, and ``encode`` is the backend's time less that.

    Only the run's histograms are counted per tick; a window is the run's histogram now less
    its copy at the window's start (its maximum is kept on the side), so a tick adds each
    stage once.
    """

    def __init__(self, window_s: float = 10.0, clock=time.monotonic) -> None:
        self.marks = [0] * (len(STAGES) + 1)
        self.window_s = window_s
        self._clock = clock
        self.run = [_Hist() for _ in NAMES]
        self._at_start = [_Hist() for _ in NAMES]  # the run's histograms when the window began
        self._win_max = [0] * len(NAMES)  # the current window's maxima [ns]
        self._last: list[_Hist] | None = None  # the last completed window
        self._window_t0 = clock()
        self._status: tuple[float | None, dict[str, Any]] | None = None
        self._i_encode = STAGES.index("encode")
        self._i_send = STAGES.index("send")
        self._i_compute = NAMES.index("compute")

    def record(self, send_ns: int, lateness_s: float, now: float | None = None) -> None:
        """Add this tick's stages (from ``marks``) to the histograms."""
        m = self.marks
        run, wmax = self.run, self._win_max
        ie, isend = self._i_encode, self._i_send
        for k in range(len(STAGES)):
            d = m[k + 1] - m[k]
            if k == ie:  # marks[ie + 1] ends encode + send; split it
                d -= send_ns
            elif k == isend:
                d = send_ns
            run[k].add(d)
            if d > wmax[k]:
                wmax[k] = d
        ic = self._i_compute
        for j, d in enumerate(
            (m[isend + 1] - m[0], m[len(STAGES)] - m[0], int(lateness_s * 1e9)), start=ic
        ):
            run[j].add(d)
            if d > wmax[j]:
                wmax[j] = d
        t = self._clock() if now is None else now
        if t - self._window_t0 >= self.window_s:
            self._last = self._window()
            for h, s in zip(self._at_start, run, strict=True):
                h.copy_from(s)
            self._win_max = [0] * len(NAMES)
            self._window_t0 = t

    def _window(self) -> list[_Hist]:
        """The current window's histograms (the run's less their copy at its start)."""
        import numpy as np  # see quantiles_us

        out = []
        for h, s, mx in zip(self.run, self._at_start, self._win_max, strict=True):
            w = _Hist()
            w.bins = (np.asarray(h.bins) - np.asarray(s.bins)).tolist()
            w.n, w.sum_ns, w.max_ns = h.n - s.n, h.sum_ns - s.sum_ns, mx
            out.append(w)
        return out

    def summary(self, which: str = "run") -> dict[str, Any]:
        """``{stage: {n, mean_us, p50_us, p99_us, p999_us, max_us}}`` over ``which`` = "run"
        (since start) or "window" (the last completed window; the current one before)."""
        if which == "run":
            hs = self.run
        else:
            hs = self._last if self._last is not None else self._window()
        return {name: h.summary() for name, h in zip(NAMES, hs, strict=True)}

    def status(self) -> dict[str, Any]:
        """For ``rovctl status``: the last completed window, and the whole run as of the first
        request after that window closed (before the first window closes: both up to now).
        Computed once per window (~1 ms) and kept, so a client polling status does not cost
        the loop that each time."""
        key = self._window_t0 if self._last is not None else None
        if self._status is None or self._status[0] != key or key is None:
            self._status = (
                key,
                {
                    "window_s": self.window_s,
                    "window": self.summary("window"),
                    "run": self.summary("run"),
                },
            )
        return self._status[1]


def format_summary(summary: dict[str, Any], names: Sequence[str] = NAMES) -> str:
    """One log line: ``stage p50/p99/max`` [µs] for each stage."""
    parts = []
    for name in names:
        s = summary.get(name, {})
        if s.get("n"):
            parts.append(f"{name} {s['p50_us']:.0f}/{s['p99_us']:.0f}/{s['max_us']:.0f}")
    return "; ".join(parts)
