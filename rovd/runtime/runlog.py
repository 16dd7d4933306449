"""The per-tick run log: CSV that any tool opens, written best-effort off the control loop.

One header line, then one row per logged tick. The log is a record, not a safety function: the
loop never waits for the disk and never stops because of it.

- ``write`` (on the loop's thread) only puts the tick's record in a bounded queue; a writer
  thread formats what is queued and writes it with plain ``os.write`` at most every
  ``flush_interval_s``, so a crash loses at most that much (plus what the OS still buffers,
  which a power cut can also take).
- Every row carries the loop's monotonic time ``t`` and UTC wall-clock time ``t_utc``
  (:class:`WallClock`: the offset between the two clocks, sampled at start and again whenever
  the system clock steps), so a run lines up with a DVL, a camera or a ROS log.
- A slow or stuck disk fills the queue; rows that do not fit are dropped and counted.
- A failed write (ENOSPC, EIO, EFBIG, ...) drops that batch, counted; the file is cut back to
  its last whole row so it stays valid CSV, and the next batch tries again, so writing resumes
  by itself once space returns. The first failure is logged at WARNING, then at most one line
  per ``report_interval_s`` until it writes again.
- ``close`` never raises.

``stats()`` gives the counters for the daemon's status. :class:`RunLog` is the queue, the
writer thread, the counters and rotation; the file format is its subclass's business
(``rovd.runtime.mcaplog`` writes the same records as MCAP).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS, SENSORS
from rovd.runtime.logfiles import part_path, prune, set_aside

log = logging.getLogger("rovd.runlog")

PER_DOF = (
    "en",
    "trk",
    "x_d",
    "v_d",
    "x",
    "v",
    "dx",
    "dv",
    "tau",
    "tau_ff",
    "tau_p",
    "tau_d",
    "sat",
    "m_hat",
    "d_q_hat",
    "d_l_hat",
    "b_hat",
)


def columns(n_thrusters: int) -> list[str]:
    """Header of the run log. t: the loop's monotonic time [s]; t_utc: the same instant as UTC
    wall-clock time [s since 1970, POSIX]; lateness_us: wake-up minus the first grid point not
    yet served (missed ticks included); compute_us: wake-up to the last setpoint sent; send_us:
    the CAN send alone; sample_age_ms: age, when the setpoints leave, of the oldest sample that
    arrived since the previous tick (NaN when none did). The estimator's beliefs after the
    currents: heading_offset, heading_correction [rad] (the gyro-reset offset in x4 and the last
    accepted reset's change of it); x*_refused, x*_restarts (fixes the Kalman gate refused and
    filter restarts so far, per DOF); suspect_<sensor> (1 while the sensor's output is
    physically impossible)."""
    cols = ["t", "t_utc", "mode", "lateness_us", "compute_us", "send_us", "sample_age_ms"]
    cols += ["missed"]
    cols += [f"{d}_{c}" for d in DOFS for c in PER_DOF]
    cols += [f"i{j}" for j in range(n_thrusters)]
    cols += ["heading_offset", "heading_correction"]
    cols += [f"{d}_refused" for d in DOFS] + [f"{d}_restarts" for d in DOFS]
    cols += [f"suspect_{n}" for n in SENSORS]
    return cols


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


def _zeros() -> list[int]:
    return [0, 0, 0, 0]


def _falses() -> list[bool]:
    return [False] * len(SENSORS)


@dataclass(slots=True)
class TickRecord:
    """One logged tick as plain numbers, taken on the loop's thread (copies: the arrays it came
    from change on the next tick); formatted by the writer thread. Per-DOF lists are in
    ``DOFS`` order; ``psi`` rows are ``[m̂, d̂_Q, d̂_L, b̂]`` (paper eq. 9); currents [A] in
    ``thrusters.unit`` order; the estimator's beliefs (``rovd.estimation.estimator.Belief``):
    ``heading_offset``, ``heading_correction`` [rad], ``refused`` and ``restarts`` per DOF,
    ``suspect`` per sensor of ``SENSORS``."""

    t: float
    mode: str
    reason: str
    lateness_us: float
    compute_us: float
    send_us: float
    sample_age_ms: float
    missed: int
    enabled: list[bool]
    tracking: list[bool]
    x_d: list[float]
    v_d: list[float]
    x: list[float]
    v: list[float]
    dx: list[float]
    dv: list[float]
    tau: list[float]
    tau_ff: list[float]
    tau_p: list[float]
    tau_d: list[float]
    saturated: list[bool]
    psi: list[list[float]]
    currents: list[float]
    t_utc: float | None = None
    heading_offset: float = 0.0
    heading_correction: float = 0.0
    refused: list[int] = field(default_factory=_zeros)
    restarts: list[int] = field(default_factory=_zeros)
    suspect: list[bool] = field(default_factory=_falses)

    @classmethod
    def of(
        cls,
        res: Any,
        state: Any,
        lateness_s: float,
        missed: int,
        compute_s: float,
        send_s: float,
        age_ms: float,
        belief: Any = None,
    ) -> TickRecord:
        """From a ``TickResult``, the estimator's state (``x``, ``v``) and its ``Belief``."""
        out = res.control
        # tolist(): one call per array for the same Python floats and bools as float()/bool()
        # per element; this is on the loop's thread.
        return cls(
            t=float(res.t),
            mode=res.mode.value,
            reason=str(res.reason),
            lateness_us=lateness_s * 1e6,
            compute_us=compute_s * 1e6,
            send_us=send_s * 1e6,
            sample_age_ms=float(age_ms),
            missed=int(missed),
            enabled=_list(res.enabled, bool),
            tracking=_list(res.tracking, bool),
            x_d=_list(res.x_d),
            v_d=_list(res.v_d),
            x=_list(state.x),
            v=_list(state.v),
            dx=_list(out.dx),
            dv=_list(out.dv),
            tau=_list(res.tau),
            tau_ff=_list(out.tau_ff),
            tau_p=_list(out.tau_p),
            tau_d=_list(out.tau_d),
            saturated=_list(res.saturated, bool),
            psi=[_list(row) for row in res.psi],
            currents=_list(res.currents),
            **({} if belief is None else _belief_fields(belief)),
        )


def _belief_fields(b: Any) -> dict[str, Any]:
    """The record's fields from an estimator ``Belief`` (plain floats, ints, bools)."""
    return {
        "heading_offset": float(b.heading_offset),
        "heading_correction": float(b.heading_correction),
        "refused": list(b.refused),
        "restarts": list(b.restarts),
        "suspect": [n in b.suspect for n in SENSORS],
    }


def _list(a: Any, kind: type = float) -> list:
    """``a`` as a list of Python ``kind`` (floats or bools)."""
    if isinstance(a, np.ndarray):
        return a.astype(kind, copy=False).tolist()
    return [kind(v) for v in a]


def csv_fields(rec: TickRecord) -> list[str]:
    """The CSV row of a record, in :func:`columns` order."""
    row = [
        f"{rec.t:.6f}",
        "nan" if rec.t_utc is None else f"{rec.t_utc:.6f}",
        rec.mode,
        f"{rec.lateness_us:.1f}",
        f"{rec.compute_us:.1f}",
        f"{rec.send_us:.1f}",
        f"{rec.sample_age_ms:.3f}",
        str(rec.missed),
    ]
    for i in range(4):
        row += [
            str(int(rec.enabled[i])),
            str(int(rec.tracking[i])),
            *(
                f"{a[i]:.6g}"
                for a in (
                    rec.x_d,
                    rec.v_d,
                    rec.x,
                    rec.v,
                    rec.dx,
                    rec.dv,
                    rec.tau,
                    rec.tau_ff,
                    rec.tau_p,
                    rec.tau_d,
                )
            ),
            str(int(rec.saturated[i])),
            *(f"{p:.6g}" for p in rec.psi[i]),
        ]
    row += [f"{c:.4f}" for c in rec.currents]
    row += [f"{rec.heading_offset:.6g}", f"{rec.heading_correction:.6g}"]
    row += [str(n) for n in rec.refused] + [str(n) for n in rec.restarts]
    row += [str(int(s)) for s in rec.suspect]
    return row


_STOP = object()


class RunLog:
    """Append rows to ``path`` from a writer thread; ``write`` never blocks and never raises.

    Rotation: once a part reaches ``rotate_bytes`` the next row starts a new part
    (:func:`part_path`), each with its own header, so every part opens on its own and
    ``rovd report run.csv run.*.csv`` reads the whole run. A log never truncates a file it did
    not create: a previous run at ``path`` is first set aside as ``run-NNNN.csv``, ... and at
    most ``keep_parts`` parts are kept over this run and the ones set aside, the oldest deleted
    first (:mod:`rovd.runtime.logfiles`), bounding the disk over a long mission and over any
    number of restarts.
    ``queue_rows``: rows that may wait for the disk (8192: ~40 s at 200 Hz, ~8 MB).
    ``wall``: the UTC clock of the rows (shared when several logs write the same records).

    Subclasses write another format by overriding ``_part_start`` (the bytes that open a part),
    ``_write_batch`` and ``_part_end`` (the bytes that close one).
    """

    def __init__(
        self,
        path: str | Path,
        n_thrusters: int,
        flush_interval_s: float = 0.5,
        rotate_bytes: int | None = None,
        keep_parts: int = 100,
        queue_rows: int = 8192,
        report_interval_s: float = 10.0,
        wall: WallClock | None = None,
    ):
        self.path = Path(path)
        self.wall = wall if wall is not None else WallClock()
        self.header = (",".join(columns(n_thrusters)) + "\n").encode()
        self.flush_interval_s = flush_interval_s
        self.rotate_bytes = rotate_bytes
        self.keep_parts = max(2, keep_parts)
        self.report_interval_s = report_interval_s
        self.part = 0
        self.rows = 0  # rows handed to write()
        self.written = 0  # rows the OS accepted
        self.dropped_full = 0  # rows dropped because the queue was full (disk too slow)
        self.dropped_error = 0  # rows lost to failed writes
        self.error: str | None = None  # the last write error while it lasts
        self._q: queue.Queue[object] = queue.Queue(maxsize=max(1, queue_rows))
        self._wake = threading.Event()  # close(): stop waiting out the flush interval
        self._fd: int | None = None
        self._bytes = 0  # size of the current part (whole rows only)
        self._lock = threading.Lock()  # counters read by stats() from the loop's thread
        self._last_report = -float("inf")
        self._closed = False
        self._last_full_report = -float("inf")
        self._made = -1  # the highest part this log created (those it may cut and rewrite)
        try:  # at once, so a wrong path shows at start-up; a failure here is retried later
            self._open(0)
        except OSError as e:
            self._failed(e, 0)
        self._thread = threading.Thread(target=self._run, name="runlog-writer", daemon=True)
        self._thread.start()

    # ---- the loop's side -----------------------------------------------------------------

    def write(self, now: float, values: TickRecord | Sequence[object]) -> None:
        """Queue one row: a :class:`TickRecord` of the tick at monotonic time ``now`` [s]
        (formatted by the writer thread), or a row of values as they are to appear."""
        self.rows += 1
        if self._closed:
            return
        item: object
        if isinstance(values, TickRecord):
            if values.t_utc is None:
                values.t_utc = self.wall.utc(now)
            item = values
        else:
            item = ",".join(map(str, values)) + "\n"
        self._put(item)

    def _put(self, item: object) -> None:
        try:
            self._q.put_nowait(item)
        except queue.Full:
            with self._lock:
                self.dropped_full += 1
            self._report_full()

    def _report_full(self) -> None:
        # On the loop's thread: one line at once, then at most one per report interval.
        now = time.monotonic()
        if now - self._last_full_report < self.report_interval_s:
            return
        first = self._last_full_report == -float("inf")
        self._last_full_report = now
        log.warning(
            "run log: the disk is not keeping up (%s): %s; %d rows dropped so far, the control "
            "loop goes on",
            self.path,
            "rows are dropped and counted" if first else "still dropping",
            self.dropped_full,
        )

    @property
    def lost(self) -> int:
        """Rows that will never reach the file: dropped (queue full) or failed writes."""
        return self.dropped_full + self.dropped_error

    def stats(self) -> dict[str, Any]:
        """Counters for status: rows queued, written and lost, the last error while it lasts."""
        with self._lock:
            return {
                "path": str(self.path),
                "part": self.part,
                "rows": self.rows,
                "written": self.written,
                "queued": self._q.qsize(),
                "lost": self.dropped_full + self.dropped_error,
                "dropped_queue_full": self.dropped_full,
                "dropped_write_error": self.dropped_error,
                "error": self.error,
                "utc_resamples": self.wall.steps,
            }

    def close(self, timeout_s: float = 2.0) -> None:
        """Write what is queued (for at most ``timeout_s``) and close; never raises. A writer
        stuck in the kernel on a dead disk is left behind (a daemon thread) with its rows."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._q.put(_STOP, timeout=timeout_s)
        self._wake.set()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("run log: writer still blocked after %.1f s; closing without it", timeout_s)
        else:
            self._end_part()
            self._close_fd()
        st = self.stats()
        level = logging.WARNING if st["lost"] or st["queued"] else logging.INFO
        log.log(
            level,
            "run log: %d rows written, %d lost (%d queue full, %d write errors), %d unwritten",
            st["written"],
            st["lost"],
            st["dropped_queue_full"],
            st["dropped_write_error"],
            st["queued"],
        )

    # ---- the writer thread ---------------------------------------------------------------

    def _run(self) -> None:
        stop = False
        while not stop:
            item = self._q.get()  # the first row of a batch wakes us ...
            batch: list[object] = []
            if item is _STOP:
                stop = True
            else:
                batch.append(item)
                # ... then one sleep for the flush interval, not a wake-up per row: every row
                # put while we wait in get() would hand us the GIL, and the loop waits for it.
                self._wake.wait(self.flush_interval_s)
            # One write per interval rather than per row, and never more than the interval late
            # (no interval: one row per write, as it comes; close() takes what is left).
            while stop or self.flush_interval_s > 0:
                try:
                    item = self._q.get_nowait()
                except queue.Empty:
                    break
                if item is _STOP:
                    stop = True
                else:
                    batch.append(item)
            if batch:
                self._write_batch(batch)

    @staticmethod
    def _line(item: object) -> str:
        return (",".join(csv_fields(item)) + "\n") if isinstance(item, TickRecord) else str(item)

    def _write_batch(self, batch: list[object]) -> None:
        pending = []
        for k, item in enumerate(batch):
            pending.append(self._line(item))
            if k % 8 == 7:
                # Let the loop's thread have the GIL: formatting a batch takes milliseconds,
                # and a tick whose timer fires meanwhile would wait for the switch interval.
                time.sleep(0)

        try:
            if self._fd is None:
                self._open(self.part)
            while pending:
                take = self._fitting(pending)
                if take == 0:
                    self._rotate()
                    continue
                self._write_all("".join(pending[:take]).encode())
                with self._lock:
                    self.written += take
                pending = pending[take:]
        except OSError as e:
            self._failed(e, len(pending))
            return
        if self.error is not None:
            log.warning("run log: writing again (%s); %d rows lost so far", self.path, self.lost)
            with self._lock:
                self.error = None

    def _fitting(self, rows: list[str]) -> int:
        """How many of ``rows`` still fit in the current part (at least one in a fresh part)."""
        if self.rotate_bytes is None:
            return len(rows)
        room = self.rotate_bytes - self._bytes
        n = 0
        for line in rows:
            room -= len(line)
            if room < 0:
                break
            n += 1
        return 1 if n == 0 and self._bytes <= len(self.header) else n

    def _write_all(self, data: bytes) -> None:
        """Write whole rows or none: on failure the part is cut back to its last whole row."""
        assert self._fd is not None
        view = memoryview(data)
        done = 0
        try:
            while done < len(data):
                done += os.write(self._fd, view[done:])
        except OSError:
            if done:
                with contextlib.suppress(OSError):
                    os.ftruncate(self._fd, self._bytes)
                    os.lseek(self._fd, self._bytes, os.SEEK_SET)
            raise
        self._bytes += len(data)

    def _open(self, index: int) -> None:
        """Open part ``index`` and write what starts it. A part this log created before (a
        retry after a failed header) is rewritten; any other file is never truncated: a
        previous run is set aside first (part 0), and a part that is still there is refused."""
        path = part_path(self.path, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        flags = os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC
        if index <= self._made:
            fd = os.open(path, flags | os.O_TRUNC, 0o644)
        else:
            if index == 0:
                set_aside([self.path], self.keep_parts)
            try:
                fd = os.open(path, flags | os.O_EXCL, 0o644)
            except FileExistsError:
                if path.is_file():
                    raise FileExistsError(
                        errno.EEXIST, f"{path} is not this run's and is kept; not written"
                    ) from None
                fd = os.open(path, flags, 0o644)  # a FIFO or a device: opened as it is
            self._made = index
        self._fd, self._bytes = fd, 0
        try:
            self._write_all(self._part_start())
        except OSError:
            # A part without its header is no CSV: start it again on the next batch.
            self._close_fd()
            raise

    def _part_start(self) -> bytes:
        """What opens every part: the CSV header."""
        return self.header

    def _part_end(self) -> bytes:
        """What closes a part (nothing for CSV)."""
        return b""

    def _end_part(self) -> None:
        """Write what closes the current part; a failure leaves the part as it is."""
        if self._fd is None:
            return
        data = self._part_end()
        if data:
            with contextlib.suppress(OSError):
                self._write_all(data)

    def _rotate(self) -> None:
        self._end_part()
        self._close_fd()
        with self._lock:
            self.part += 1
        prune(self.path, self.keep_parts - 1)  # room for the part this opens
        self._open(self.part)

    def _close_fd(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)

    def _failed(self, e: OSError, n_rows: int) -> None:
        name = errno.errorcode.get(e.errno or 0, "?")
        first = self.error is None
        with self._lock:
            self.dropped_error += n_rows
            self.error = f"{name}: {e.strerror or e}"
        now = time.monotonic()
        if first:
            log.warning(
                "run log: write failed (%s: %s) on %s: rows are dropped and counted until it "
                "writes again; the control loop goes on",
                name,
                e.strerror or e,
                self.path,
            )
            self._last_report = now
        elif now - self._last_report >= self.report_interval_s:
            log.warning("run log: still failing (%s); %d rows lost so far", self.error, self.lost)
            self._last_report = now


class RunLogs:
    """The daemon's run logs (CSV, MCAP or both) fed the same records, with one UTC clock."""

    def __init__(self, logs: Sequence[RunLog], wall: WallClock):
        self.logs = list(logs)
        self.wall = wall

    def write(self, now: float, rec: TickRecord) -> None:
        rec.t_utc = self.wall.utc(now)  # once, so every format carries the same instant
        for lg in self.logs:
            lg.write(now, rec)

    def stats(self) -> dict[str, Any]:
        """The first log's counters; with both formats, the MCAP's under ``mcap``."""
        st = self.logs[0].stats()
        if len(self.logs) > 1:
            st["mcap"] = self.logs[1].stats()
        return st

    def write_summary(self, name: str, data: dict[str, Any]) -> Path | None:
        """``data`` as JSON beside the first log (``run.csv`` -> ``run.<name>.json``), once at
        the end of a run; best-effort (None when it could not be written)."""
        import json

        path = self.logs[0].path
        out = path.with_name(f"{path.stem}.{name}.json")
        try:
            out.write_text(json.dumps(data, indent=1) + "\n")
        except OSError as e:
            log.warning("run log: %s not written: %s", out, e)
            return None
        return out

    def close(self, timeout_s: float = 2.0) -> None:
        for lg in self.logs:
            lg.close(timeout_s)


def log_paths(path: str | Path, fmt: str | None) -> tuple[Path | None, Path | None]:
    """``(csv, mcap)`` paths of ``daemon.log``: ``fmt`` none follows the suffix (``.mcap``:
    MCAP, else CSV); with both, the CSV is ``path`` (``.csv`` for a ``.mcap`` path) and the
    MCAP is ``path`` with the suffix ``.mcap``."""
    p = Path(path)
    fmt = fmt or ("mcap" if p.suffix == ".mcap" else "csv")
    csv_p = p if p.suffix != ".mcap" else p.with_suffix(".csv")
    mcap_p = p.with_suffix(".mcap")
    return (csv_p if fmt in ("csv", "both") else None, mcap_p if fmt in ("mcap", "both") else None)


def run_metadata(cfg: Any) -> dict[str, str]:
    """What a run log records once per part: version, config, thruster names, start time."""
    import json
    import socket
    from datetime import UTC, datetime
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("rovd")
    except PackageNotFoundError:
        ver = "unknown"
    return {
        "version": ver,
        "started_utc": datetime.now(UTC).isoformat(timespec="microseconds"),
        "host": socket.gethostname(),
        "thrusters": json.dumps([u.name for u in cfg.thrusters.unit]),
        "controllers": json.dumps({d: c.controller for d, c in cfg.control.dof.items()}),
        "config": cfg.model_dump_json(),
    }


def open_run_logs(cfg: Any, simulated: bool = False) -> RunLogs | None:
    """The run logs ``cfg.daemon.log`` asks for (none without a path); ``simulated``: the loop
    runs on a lock-step clock."""
    lc = cfg.daemon.log
    if not lc.path:
        return None
    csv_p, mcap_p = log_paths(lc.path, lc.format)
    try:  # both formats of the previous run under one run number
        set_aside([p for p in (csv_p, mcap_p) if p is not None], lc.keep_parts)
    except OSError as e:  # each log tries again on its own and reports what it cannot do
        log.warning("run log: the previous run could not be set aside: %s", e)
    rotate = None if lc.rotate_mb is None else int(lc.rotate_mb * 1e6)
    wall = WallClock(simulated=simulated)
    names = [u.name for u in cfg.thrusters.unit]
    logs: list[RunLog] = []
    if csv_p is not None:
        logs.append(
            RunLog(csv_p, len(names), lc.flush_interval_s, rotate, lc.keep_parts, wall=wall)
        )
    if mcap_p is not None:
        from rovd.runtime.mcaplog import McapLog  # mcap and zstd load only when asked for

        logs.append(
            McapLog(
                mcap_p,
                names,
                run_metadata(cfg),
                lc.flush_interval_s,
                rotate,
                lc.keep_parts,
                wall=wall,
                events_from=logging.getLogger("rovd"),
            )
        )
    return RunLogs(logs, wall)
