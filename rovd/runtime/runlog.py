"""The per-tick run log: CSV that any tool opens, written best-effort off the control loop.

One header line, then one row per logged tick. The log is a record, not a safety function: the
loop never waits for the disk and never stops because of it.

- ``write`` (on the loop's thread) only formats the line and puts it in a bounded queue; a
  writer thread takes what is queued and writes it with plain ``os.write`` at most every
  ``flush_interval_s``, so a crash loses at most that much (plus what the OS still buffers,
  which a power cut can also take).
- A slow or stuck disk fills the queue; rows that do not fit are dropped and counted.
- A failed write (ENOSPC, EIO, EFBIG, ...) drops that batch, counted; the file is cut back to
  its last whole row so it stays valid CSV, and the next batch tries again, so writing resumes
  by itself once space returns. The first failure is logged at WARNING, then at most one line
  per ``report_interval_s`` until it writes again.
- ``close`` never raises.

``stats()`` gives the counters for the daemon's status.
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

from rovd import DOFS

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
    """Header of the run log. lateness_us: wake-up minus the first grid point not yet served
    (missed ticks included); compute_us: wake-up to the last setpoint sent; send_us: the CAN
    send alone; sample_age_ms: age, when the setpoints leave, of the oldest sample that arrived
    since the previous tick (NaN when none did)."""
    cols = ["t", "mode", "lateness_us", "compute_us", "send_us", "sample_age_ms", "missed"]
    cols += [f"{d}_{c}" for d in DOFS for c in PER_DOF]
    cols += [f"i{j}" for j in range(n_thrusters)]
    return cols


def part_path(path: Path, index: int) -> Path:
    """Part ``index`` of a rotated log: ``run.csv``, ``run.001.csv``, ``run.002.csv``, ..."""
    return path if index == 0 else path.with_name(f"{path.stem}.{index:03d}{path.suffix}")


_STOP = object()


class RunLog:
    """Append rows to ``path`` from a writer thread; ``write`` never blocks and never raises.

    Rotation: once a part reaches ``rotate_bytes`` the next row starts a new part
    (:func:`part_path`), each with its own header, so every part opens on its own and
    ``rovd report run.csv run.*.csv`` reads the whole run; at most ``keep_parts`` are kept (the
    oldest after the first is deleted), bounding the disk a long mission can use.
    ``queue_rows``: rows that may wait for the disk (8192: ~40 s at 200 Hz, ~8 MB).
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
    ):
        self.path = Path(path)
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
        self._fd: int | None = None
        self._bytes = 0  # size of the current part (whole rows only)
        self._lock = threading.Lock()  # counters read by stats() from the loop's thread
        self._last_report = -float("inf")
        self._closed = False
        self._last_full_report = -float("inf")
        try:  # at once, so a wrong path shows at start-up; a failure here is retried later
            self._open(self.path)
        except OSError as e:
            self._failed(e, 0)
        self._thread = threading.Thread(target=self._run, name="runlog-writer", daemon=True)
        self._thread.start()

    # ---- the loop's side -----------------------------------------------------------------

    def write(self, now: float, values: Sequence[object]) -> None:
        """Queue one row (``now`` is the tick's time, kept for the call's shape)."""
        self.rows += 1
        if self._closed:
            return
        try:
            self._q.put_nowait(",".join(map(str, values)) + "\n")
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
            }

    def close(self, timeout_s: float = 2.0) -> None:
        """Write what is queued (for at most ``timeout_s``) and close; never raises. A writer
        stuck in the kernel on a dead disk is left behind (a daemon thread) with its rows."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._q.put(_STOP, timeout=timeout_s)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("run log: writer still blocked after %.1f s; closing without it", timeout_s)
        else:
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
            item = self._q.get()
            batch: list[str] = []
            t_end = time.monotonic() + self.flush_interval_s
            # Gather what arrives within the flush interval into one write: one syscall per
            # interval rather than per row, and never more than the interval late.
            while True:
                if item is _STOP:
                    stop = True
                    break
                batch.append(item)  # type: ignore[arg-type]
                timeout = t_end - time.monotonic()
                if timeout <= 0:
                    break
                try:
                    item = self._q.get(timeout=timeout)
                except queue.Empty:
                    break
            if stop:  # close(): take everything still queued without waiting
                while True:
                    try:
                        item = self._q.get_nowait()
                    except queue.Empty:
                        break
                    if item is not _STOP:
                        batch.append(item)  # type: ignore[arg-type]
            if batch:
                self._write_batch(batch)

    def _write_batch(self, batch: list[str]) -> None:
        pending = batch
        try:
            if self._fd is None:
                self._open(part_path(self.path, self.part))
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

    def _open(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        self._fd, self._bytes = fd, 0
        try:
            self._write_all(self.header)
        except OSError:
            # A part without its header is no CSV: start it again on the next batch.
            self._close_fd()
            raise

    def _rotate(self) -> None:
        self._close_fd()
        with self._lock:
            self.part += 1
        old = self.part - (self.keep_parts - 1)
        if old >= 1:
            part_path(self.path, old).unlink(missing_ok=True)
        self._open(part_path(self.path, self.part))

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
