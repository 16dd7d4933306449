"""The per-tick run log: CSV that any tool opens, written best-effort off the control loop.

One header line, then one row per logged tick. The log is a record, not a safety function: the
loop never waits for the disk and never stops because of it.

- ``write`` (on the loop's thread) only puts the tick's record in a bounded queue; a writer
  thread formats what is queued and writes it with plain ``os.write`` at most every
  ``flush_interval_s``, so a crash loses at most that much (plus what the OS still buffers,
  which a power cut can also take).
- Every row carries the loop's monotonic time ``t`` and UTC wall-clock time ``t_utc``
  (:class:`rovd.runtime.wallclock.WallClock`: the offset between the two clocks, sampled at
  start and again whenever the system clock steps), so a run lines up with a DVL, a camera or a
  ROS log.
- A slow or stuck disk fills the queue; rows that do not fit are dropped and counted.
- A failed write (ENOSPC, EIO, EFBIG, ...) drops that batch, counted; the file is cut back to
  its last whole row so it stays valid CSV, and the next batch tries again, so writing resumes
  by itself once space returns. The first failure is logged at WARNING, then at most one line
  per ``report_interval_s`` until it writes again.
- ``close`` never raises.

``stats()`` gives the counters for the daemon's status. :class:`RunLog` is the queue, the
writer thread, the counters and rotation; the row is :mod:`rovd.records.csvrow`'s and the file
format its subclass's business (``rovd.runtime.mcaplog`` writes the same records as MCAP);
:mod:`rovd.runtime.runlogs` opens the logs a configuration asks for.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import queue
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rovd.records.csvrow import columns, csv_fields
from rovd.records.tick import TickRecord
from rovd.runtime.logfiles import part_path, prune, set_aside
from rovd.runtime.wallclock import WallClock

log = logging.getLogger("rovd.runlog")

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

    Size: about 310 lines, one job: the queue, the writer thread and the parts it writes share the
    counters, their lock and the whole-rows-or-none rule; apart, each would reach into the other
    (and the MCAP subclass into both).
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
