"""The run log: header per part, bounded flushing, rotation, and best-effort writing (a full or
slow disk never raises into the loop; lost rows are counted; writing resumes)."""

import csv
import errno
import os
import threading
import time

import rovd.runtime.runlog as runlog_mod
from rovd.records.csvrow import columns
from rovd.runtime.logfiles import part_path
from rovd.runtime.runlog import RunLog

N_COLS = len(columns(5))


def wait_for(cond, timeout: float = 10.0) -> bool:
    """Poll ``cond`` until true or ``timeout`` [s]: a bound on waiting, not a timing claim."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def read_rows(path) -> list[list[str]]:
    with open(path) as f:
        return list(csv.reader(f))


def test_rows_rotate_into_parts_each_with_its_header(tmp_path):
    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=0.0, rotate_bytes=4000, keep_parts=3)
    for k in range(200):
        log.write(float(k), [k] * N_COLS)
    log.close()
    names = {p.name for p in tmp_path.glob("run*.csv")}
    # The first part (start-up) and the newest ones: keep_parts = 3 files on disk.
    assert names == {"run.csv", f"run.{log.part - 1:03d}.csv", f"run.{log.part:03d}.csv"}
    rows = []
    for p in (path, part_path(path, log.part - 1), part_path(path, log.part)):
        r = read_rows(p)
        assert r[0] == columns(5)
        assert all(len(x) == N_COLS for x in r[1:])
        assert p.stat().st_size <= 4000
        rows += [int(x[0]) for x in r[1:]]
    assert rows[-1] == 199 and rows == sorted(rows)
    assert log.stats()["lost"] == 0


def test_rows_reach_the_file_without_close(tmp_path):
    # What a crash loses is bounded: rows are handed to the OS by the writer thread within the
    # flush interval, without close().
    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=0.05)
    for k in range(3):
        log.write(float(k), [k] * N_COLS)
    assert wait_for(lambda: len(read_rows(path)) == 4)
    log.close()


def test_a_full_device_never_raises_and_counts_every_row(tmp_path):
    # /dev/full: every write fails with ENOSPC, as on a full log disk.
    log = RunLog("/dev/full", 5, flush_interval_s=0.0)
    for k in range(50):
        log.write(float(k), [k] * N_COLS)  # never raises
    log.close()  # never raises
    st = log.stats()
    assert st["written"] == 0 and st["lost"] == 50
    assert st["error"] is not None and "ENOSPC" in st["error"]


class FlakyDisk:
    """``os.write`` that fails with ENOSPC while ``full`` is set, else writes."""

    def __init__(self):
        self.full = threading.Event()
        self.real = os.write
        self.failures = 0

    def __call__(self, fd, data):
        if self.full.is_set():
            self.failures += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.real(fd, data)


def test_writing_resumes_when_space_returns_and_the_file_stays_valid(tmp_path, monkeypatch, caplog):
    disk = FlakyDisk()
    monkeypatch.setattr(runlog_mod.os, "write", disk)
    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=0.0, report_interval_s=3600.0)
    caplog.set_level("WARNING", logger="rovd.runtime.runlog")
    for k in range(10):
        log.write(float(k), [k] * N_COLS)
    assert wait_for(lambda: log.stats()["written"] == 10)
    disk.full.set()
    for k in range(10, 30):
        log.write(float(k), [k] * N_COLS)
    assert wait_for(lambda: log.stats()["lost"] == 20 and log.stats()["queued"] == 0)
    assert log.stats()["error"].startswith("ENOSPC")
    disk.full.clear()
    for k in range(30, 40):
        log.write(float(k), [k] * N_COLS)
    log.close()
    st = log.stats()
    assert st["written"] == 20 and st["lost"] == 20 and st["error"] is None
    rows = read_rows(path)
    assert rows[0] == columns(5)
    assert [int(r[0]) for r in rows[1:]] == [*range(10), *range(30, 40)]
    assert all(len(r) == N_COLS for r in rows[1:])
    failed = [r for r in caplog.records if "write failed" in r.getMessage()]
    assert len(failed) == 1  # reported once, not once per row or batch
    assert disk.failures >= 1
    assert any("writing again" in r.getMessage() for r in caplog.records)


def test_a_partial_write_is_cut_back_to_whole_rows(tmp_path, monkeypatch):
    # The disk takes part of a batch and then fails: the file must not end in half a row.
    real = os.write
    calls = {"n": 0}

    def half_then_full(fd, data):
        calls["n"] += 1
        if calls["n"] == 2:  # the first batch of rows (call 1 is the header)
            return real(fd, bytes(data)[: len(data) // 2])
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(runlog_mod.os, "write", half_then_full)
    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=0.0)
    for k in range(5):
        log.write(float(k), [k] * N_COLS)
    assert wait_for(lambda: log.stats()["lost"] + log.stats()["written"] == 5)
    log.write(5.0, [5] * N_COLS)
    log.close()
    rows = read_rows(path)
    assert rows[0] == columns(5) and all(len(r) == N_COLS for r in rows[1:])
    assert int(rows[-1][0]) == 5


def test_a_stuck_disk_drops_rows_without_blocking_write(tmp_path, monkeypatch):
    # A write that blocks (slow disk): write() goes on, rows beyond the queue are dropped and
    # counted; close() gives up on the stuck writer after its bound and does not raise.
    release = threading.Event()
    real = os.write

    def stuck(fd, data):
        release.wait(30)
        return real(fd, data)

    path = tmp_path / "run.csv"
    log = RunLog(path, 5, flush_interval_s=0.0, queue_rows=8)
    monkeypatch.setattr(runlog_mod.os, "write", stuck)
    for k in range(100):
        log.write(float(k), [k] * N_COLS)
    assert log.rows == 100
    # One row is in the stuck write, eight wait in the queue: the rest are dropped, counted.
    assert log.stats()["dropped_queue_full"] >= 100 - 8 - 1
    release.set()
    log.close()
    st = log.stats()
    assert st["written"] + st["lost"] == 100


def test_close_twice_is_harmless(tmp_path):
    log = RunLog(tmp_path / "run.csv", 5)
    log.close()
    log.close()
    log.write(0.0, [0] * N_COLS)  # after close: counted as handed over, not written
    assert log.stats()["written"] == 0


def test_the_daemon_runs_on_through_a_full_log_disk(jhurov_path, tmp_path):
    # The whole daemon (emulated amplifiers on a virtual bus, no sensors) with its run log on
    # /dev/full: it runs to its run_for_s, exits 0, and status counts the rows lost.
    from .virtual_daemon import run_daemon_on_virtual_can

    code, daemon, _ = run_daemon_on_virtual_can(
        jhurov_path,
        f"rovd-runlog-{tmp_path.name}",
        {
            "run_for_s": 1.5,
            "realtime": {"gc_freeze": False},
            "log": {"path": "/dev/full", "flush_interval_s": 0.05},
        },
    )
    assert code == 0, daemon.stop_reason
    assert daemon.stop_reason is not None and daemon.stop_reason.startswith("run_for_s")
    assert daemon.ticks > 10
    st = daemon.status()["log"]
    assert st["written"] == 0 and st["lost"] == daemon.ticks and "ENOSPC" in st["error"]
