"""Run logs survive restarts: a new run sets the previous one aside whole (never truncates it,
never mixes parts), both formats under one run number, and the disk bound holds over any
number of restarts. The last test kills a real daemon and starts it again with the same
configuration, as ``Restart=on-failure`` would."""

import csv
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rovd.runtime.logfiles as logfiles
from rovd.records.csvrow import columns
from rovd.runtime.logfiles import earlier_runs, part_path, prune, run_path, set_aside
from rovd.runtime.mcaplog import McapLog, read_mcap
from rovd.runtime.runlog import RunLog

from .test_mcaplog import NAMES, record

N_COLS = len(columns(5))
ROW = 5 * N_COLS  # a row of 4-digit numbers and commas [bytes]
HEAD = len(",".join(columns(5))) + 1
FOUR_ROWS = HEAD + 4 * ROW + ROW // 2  # four rows fit in a part, not five, whatever the columns


def wait_for(cond, timeout: float = 30.0) -> bool:
    """Poll ``cond`` until true or ``timeout`` [s]: a bound on waiting, not a timing claim."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


def run_csv(path: Path, first: int, n: int, rotate: int | None = None, keep: int = 100) -> RunLog:
    log = RunLog(path, 5, flush_interval_s=0.0, rotate_bytes=rotate, keep_parts=keep)
    for k in range(first, first + n):
        log.write(float(k), [k] * N_COLS)
    log.close()
    return log


def rows(paths) -> list[int]:
    out = []
    for p in paths:
        with open(p) as f:
            r = list(csv.reader(f))
        assert r[0] == columns(5)
        out += [int(x[0]) for x in r[1:]]
    return out


def test_a_restart_sets_the_previous_run_aside_whole(tmp_path):
    path = tmp_path / "run.csv"
    first = run_csv(path, 0, 100, rotate=3000)
    assert first.part >= 2
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    (tmp_path / "run.stages.json").write_text("{}\n")  # the summary the daemon writes at the end
    run_csv(path, 1000, 10)
    # every file of the first run, byte for byte, under run number 1; nothing of it left
    # under the current run's names
    for name, data in before.items():
        assert (tmp_path / name.replace("run", "run-0001", 1)).read_bytes() == data
    assert (tmp_path / "run-0001.stages.json").exists()
    assert not (tmp_path / "run.stages.json").exists()
    assert rows([path]) == list(range(1000, 1010))
    assert {p.name for p in tmp_path.glob("run.*.csv")} == set()  # one part: no stale ones
    run_csv(path, 2000, 5)
    assert list(earlier_runs(path)) == [1, 2]
    assert rows(earlier_runs(path)[1]) == list(range(100))
    assert rows(earlier_runs(path)[2]) == list(range(1000, 1010))
    assert rows([path]) == list(range(2000, 2005))


def test_the_disk_bound_holds_over_many_restarts_oldest_first(tmp_path):
    path = tmp_path / "run.csv"
    keep = 5
    for r in range(12):  # runs of two parts each (4 rows of 4-digit numbers a part)
        log = run_csv(path, 1000 + 100 * r, 8, rotate=FOUR_ROWS, keep=keep)
        files = list(tmp_path.glob("run*.csv"))
        assert len(files) <= keep, sorted(p.name for p in files)
    assert log.part == 1
    # what is left: the current run whole, the run before it whole, and the end of the one
    # before that (the oldest parts went first)
    kept = earlier_runs(path)
    assert sorted(kept) == [10, 11] and len(kept[10]) == 1
    assert rows([path, part_path(path, 1)]) == list(range(2100, 2108))
    assert rows(kept[11]) == list(range(2000, 2008))
    assert rows(kept[10]) == list(range(1904, 1908))


def test_the_current_runs_first_part_outlives_earlier_runs(tmp_path):
    path = tmp_path / "run.csv"
    run_csv(path, 0, 10)
    run_csv(path, 100, 10)
    log = run_csv(path, 1000, 200, rotate=2000, keep=4)
    assert log.part >= 5
    assert earlier_runs(path) == {}  # pruned before the current run's own parts
    assert rows([path])[0] == 1000 and rows([part_path(path, log.part)])[-1] == 1199


def test_both_formats_take_one_run_number(tmp_path):
    csv_p, mcap_p = tmp_path / "run.csv", tmp_path / "run.mcap"
    csv_p.write_text("a\n")
    mcap_p.write_text("b\n")
    run_path(mcap_p, 3).write_text("older\n")  # the MCAP has runs the CSV no longer has
    assert set_aside([csv_p, mcap_p], 10) == 4
    assert run_path(csv_p, 4).read_text() == "a\n" and run_path(mcap_p, 4).read_text() == "b\n"
    assert set_aside([csv_p, mcap_p], 10) is None  # nothing at the current names


def test_a_fifo_or_a_device_is_opened_as_it_is(tmp_path):
    fifo = tmp_path / "run.csv"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        log = RunLog(fifo, 5, flush_interval_s=0.0)
        log.write(0.0, [7] * N_COLS)
        log.close()
        assert fifo.is_fifo() and not list(tmp_path.glob("run-*"))
        data = os.read(reader, 1 << 16).decode()
    finally:
        os.close(reader)
    assert data.splitlines()[1].startswith("7,")
    log = RunLog("/dev/null", 5)
    log.close()
    assert Path("/dev/null").is_char_device() and log.stats()["error"] is None


def test_a_run_that_cannot_be_set_aside_is_never_truncated(tmp_path, monkeypatch):
    path = tmp_path / "run.csv"
    run_csv(path, 0, 20)
    old = path.read_bytes()

    def refuse(src, dst):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(src))

    monkeypatch.setattr(logfiles.os, "rename", refuse)
    log = run_csv(path, 100, 5)
    assert path.read_bytes() == old  # the earlier run as it was
    assert log.stats()["written"] == 0 and log.stats()["lost"] == 5 and log.stats()["error"]


def test_prune_keeps_the_current_runs_first_and_newest(tmp_path):
    path = tmp_path / "run.csv"
    for i in (0, 4, 5):
        part_path(path, i).write_text("x\n")
    part_path(run_path(path, 1), 0).write_text("x\n")
    assert [p.name for p in prune(path, 2)] == ["run-0001.csv", "run.004.csv"]
    assert prune(path, 0) == []  # never the first or the newest part of the current run
    assert path.exists() and part_path(path, 5).exists()


def test_an_mcap_restart_neither_truncates_nor_mixes_parts(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path, NAMES, {"version": "x"}, flush_interval_s=0.0, rotate_bytes=3000)
    for k in range(30):
        log.write(0.0, record(k))
        assert wait_for(lambda k=k: log.stats()["written"] == k + 1)
    log.close()
    assert log.part >= 1
    # room for the three records in one part, whatever a record holds
    log = McapLog(path, NAMES, {"version": "y"}, flush_interval_s=0.0, rotate_bytes=100_000)
    for k in range(100, 103):
        log.write(0.0, record(k))
    log.close()

    def currents(paths):
        out = []
        for p in paths:
            _, msgs = read_mcap(p)
            out += [b["current_A"]["vertical_starboard"] for t, _, b in msgs if t.endswith("ts")]
        return out

    assert currents(earlier_runs(path)[1]) == list(range(30))
    assert currents([path]) == [100, 101, 102]
    assert not part_path(path, 1).exists()  # the first run's part 1 is not in the second's


CHILD = Path(__file__).with_name("virtual_daemon.py")


def test_a_daemon_restarted_after_sigkill_keeps_both_runs(jhurov_path, tmp_path):
    # The real daemon (emulated amplifiers on a virtual bus, no sensors), both formats, killed
    # with SIGKILL and started again with the same arguments.
    log_cfg = {"path": str(tmp_path / "run.csv"), "format": "both", "flush_interval_s": 0.05}
    overlay = json.dumps({"realtime": {"gc_freeze": False}, "run_for_s": 120.0, "log": log_cfg})
    path = tmp_path / "run.csv"

    def n_rows(p: Path) -> int:
        try:
            return max(0, p.read_bytes().count(b"\n") - 1)
        except FileNotFoundError:
            return 0

    def run_until_killed(tag: str, runs_before: int) -> bytes:
        cmd = [sys.executable, str(CHILD), str(jhurov_path), f"rovd-restart-{tag}", overlay]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:

            def started() -> bool:  # this run's file, not the one it sets aside
                return len(earlier_runs(path)) == runs_before and n_rows(path) >= 100

            ok = wait_for(lambda: started() or proc.poll() is not None, 60)
            assert ok and proc.poll() is None, proc.stderr.read().decode()[-3000:]
            seen = path.read_bytes()
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            proc.stderr.close()
        assert proc.returncode == -signal.SIGKILL
        return seen

    seen1 = run_until_killed(tmp_path.name, 0)
    seen2 = run_until_killed(tmp_path.name, 1)

    from rovd.analysis.logread import read_run

    (old_csv,) = earlier_runs(path)[1]
    assert old_csv.read_bytes().startswith(seen1)  # the killed run's rows, intact
    assert path.read_bytes().startswith(seen2)
    first, _ = read_run([old_csv])
    second, _ = read_run([path])
    assert len(first["t"]) >= 100 and len(second["t"]) >= 100
    assert first["t"][-1] < second["t"][0]  # two runs, one after the other, none mixed in
    (old_mcap,) = earlier_runs(tmp_path / "run.mcap")[1]
    mfirst, _ = read_run([old_mcap])
    msecond, _ = read_run([tmp_path / "run.mcap"])
    assert len(mfirst["t"]) >= 50 and len(msecond["t"]) >= 50
    assert mfirst["t"][-1] < second["t"][0] and msecond["t"][0] > first["t"][-1]
    n = min(len(mfirst["t"]), len(first["t"]))
    assert mfirst["t"][:n] == pytest.approx(first["t"][:n], abs=1e-6)  # the same run's ticks


def test_a_runs_summary_goes_with_its_last_part_of_any_format(tmp_path):
    csv_p, mcap_p = tmp_path / "run.csv", tmp_path / "run.mcap"
    for p in (csv_p, mcap_p, tmp_path / "run.stages.json"):
        p.write_text("x\n")
    assert set_aside([csv_p, mcap_p], 10) == 1
    summary = tmp_path / "run-0001.stages.json"
    prune(csv_p, 0)  # the CSV of run 1 goes; its MCAP is still there
    assert not run_path(csv_p, 1).exists() and summary.exists()
    prune(mcap_p, 0)
    assert not run_path(mcap_p, 1).exists() and not summary.exists()
