"""The MCAP run log: every channel, monotonic and UTC time, metadata and events; readable after
SIGKILL up to its last chunk; a failed write or a rotation starts a part that opens on its own."""

import errno
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from mcap.reader import make_reader

import rovd.runtime.runlog as runlog_mod
from rovd import SENSORS
from rovd.records.tick import TickRecord
from rovd.runtime.logfiles import part_path
from rovd.runtime.mcaplog import McapLog, read_mcap
from rovd.runtime.wallclock import WallClock

NAMES = ["aft_port", "aft_starboard", "lateral", "vertical_port", "vertical_starboard"]
TOPICS = {
    "/rovd/health",
    "/rovd/state",
    "/rovd/reference",
    "/rovd/error",
    "/rovd/tau",
    "/rovd/estimates",
    "/rovd/currents",
    "/rovd/beliefs",
    "/rovd/pose",
    "/rovd/events",
}


def record(k: int) -> TickRecord:
    z = [0.0] * 4
    return TickRecord(
        t=100.0 + k * 0.005,
        mode="active",
        reason="",
        lateness_us=12.0,
        compute_us=300.0,
        send_us=50.0,
        sample_age_ms=float("nan"),  # no sample this tick: JSON null
        missed=0,
        enabled=[True, False, True, False],
        tracking=[True, False, True, False],
        x_d=[0.01 * k, 0, 1, 0],
        v_d=z,
        x=[0.01 * k - 0.002, 0.0, 1.0, 0.5],
        v=z,
        dx=[0.002, 0, 0, 0],
        dv=z,
        tau=[1.0, 0, 2.0, 0],
        tau_ff=z,
        tau_p=z,
        tau_d=z,
        saturated=[False] * 4,
        psi=[[266.3, 1173.4, 0.0, -1.96]] * 4,
        currents=[0.1, 0.2, 0.3, 0.4, float(k)],
    )


def wait_for(cond, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.005)
    return True


def test_every_channel_time_and_metadata_open_with_the_mcap_reader(tmp_path):
    logger = logging.getLogger("rovd.test-mcap")
    logger.setLevel(logging.INFO)
    path = tmp_path / "run.mcap"
    log = McapLog(path, NAMES, {"version": "9.9", "config": "{}"}, 0.05, events_from=logger)
    for k in range(40):
        log.write(100.0 + k * 0.005, record(k))
    logger.warning("applied controller x1 ANL from rovctl:op@host")
    log.close()
    assert log.stats()["lost"] == 0 and log.stats()["written"] == 41
    with open(path, "rb") as f:  # the official reader, through the summary and footer
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {c.topic for c in summary.channels.values()} == TOPICS
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["rovd"]["version"] == "9.9" and "config" in meta["rovd"]
        msgs = [(c.topic, m, json.loads(m.data)) for _, c, m in reader.iter_messages()]
    per_topic = {t: sum(1 for x in msgs if x[0] == t) for t in TOPICS}
    assert per_topic == {**dict.fromkeys(TOPICS, 40), "/rovd/events": 1}
    for topic, m, body in msgs:
        # monotonic and UTC in every message (one offset: no clock step here); MCAP's log
        # time is UTC in ns
        assert body["t_utc"] - body["t"] == pytest.approx(log.wall.offset, abs=1e-5), topic
        assert m.log_time == round(body["t_utc"] * 1e9)
    health = [b for t, _, b in msgs if t == "/rovd/health"]
    assert health[0]["sample_age_ms"] is None  # NaN is no JSON
    assert health[1]["t_utc"] - health[0]["t_utc"] == pytest.approx(0.005, abs=1e-6)
    cur = [b for t, _, b in msgs if t == "/rovd/currents"]
    assert list(cur[3]["current_A"]) == NAMES and cur[3]["current_A"]["vertical_starboard"] == 3
    (event,) = [b for t, _, b in msgs if t == "/rovd/events"]
    assert event["level"] == 3 and "from rovctl:op@host" in event["message"]


CHILD = r"""
import sys, time
from rovd.runtime.mcaplog import McapLog
sys.path.insert(0, sys.argv[2])
from test_mcaplog import record, NAMES
log = McapLog(sys.argv[1], NAMES, {"version": "x"}, flush_interval_s=0.02)
k = 0
told = False
while True:
    log.write(100.0 + k * 0.005, record(k))
    k += 1
    if k % 50 == 0:
        time.sleep(0.005)
    if not told and log.stats()["written"] >= 400:
        print(log.stats()["written"], flush=True)
        told = True
"""


def test_a_killed_writer_leaves_a_file_readable_up_to_its_last_chunk(tmp_path):
    path = tmp_path / "run.mcap"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), os.path.dirname(__file__)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = child.stdout.readline()  # the child says how many records the OS has
        assert line.strip(), "child died before writing"
        flushed = int(line)
        time.sleep(0.1)  # more chunks, and one likely in flight when the kill comes
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(10)
    assert child.returncode == -signal.SIGKILL
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017
        make_reader(f).get_summary()  # no footer: a plain reader gives up
    meta, messages = read_mcap(path)
    assert meta["rovd"]["version"] == "x"
    health = [b["t"] for topic, _, b in messages if topic == "/rovd/health"]
    assert len(health) >= flushed  # everything the OS had when the child said so
    assert health == [100.0 + k * 0.005 for k in range(len(health))]  # whole ticks, in order
    from rovd.analysis.logread import read_log

    cols = read_log([path])
    assert len(cols["t"]) >= flushed and cols["i4"][-1] == len(cols["t"]) - 1


class FlakyDisk:
    def __init__(self):
        self.full = threading.Event()
        self.real = os.write

    def __call__(self, fd, data):
        if self.full.is_set():
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self.real(fd, data)


def test_a_failed_write_counts_its_records_and_goes_on_in_a_new_part(tmp_path, monkeypatch):
    disk = FlakyDisk()
    monkeypatch.setattr(runlog_mod.os, "write", disk)
    path = tmp_path / "run.mcap"
    log = McapLog(path, NAMES, {"version": "x"}, flush_interval_s=0.0, report_interval_s=3600)
    for k in range(10):
        log.write(0.0, record(k))
    assert wait_for(lambda: log.stats()["written"] == 10)
    disk.full.set()
    for k in range(10, 20):
        log.write(0.0, record(k))
    assert wait_for(lambda: log.stats()["lost"] == 10 and log.stats()["queued"] == 0)
    disk.full.clear()
    for k in range(20, 30):
        log.write(0.0, record(k))
    log.close()
    st = log.stats()
    assert st["written"] == 20 and st["lost"] == 10 and st["error"] is None and st["part"] == 1
    got = []
    for p in (path, part_path(path, 1)):
        meta, messages = read_mcap(p)
        assert meta["rovd"]["version"] == "x"  # each part opens on its own
        got += [b["current_A"]["vertical_starboard"] for t, _, b in messages if t.endswith("ts")]
    assert got == [*range(10), *range(20, 30)]


def test_parts_rotate_each_with_metadata_and_a_footer(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path, NAMES, {"version": "x"}, flush_interval_s=0.0, rotate_bytes=3000)
    for k in range(60):
        log.write(0.0, record(k))
        if k % 5 == 4:
            assert wait_for(lambda k=k: log.stats()["written"] == k + 1)
    log.close()
    assert log.part >= 2
    n = 0
    for i in range(log.part + 1):
        with open(part_path(path, i), "rb") as f:
            reader = make_reader(f)
            assert reader.get_summary() is not None  # closed with summary and footer
            assert {m.name for m in reader.iter_metadata()} == {"rovd"}
            n += sum(1 for _, c, _ in reader.iter_messages() if c.topic == "/rovd/health")
    assert n == 60


def test_utc_follows_a_clock_step_and_monotonic_time_does_not(caplog):
    shift = [0.0]
    wall = WallClock(wall_time=lambda: time.time() + shift[0])
    t = time.monotonic()
    before = wall.utc(t)
    assert before == pytest.approx(time.time(), abs=0.05)
    shift[0] = 3600.0  # the system clock is set an hour ahead (NTP step, date -s)
    caplog.set_level(logging.WARNING, logger="rovd.runlog")
    after = wall.utc(t)
    assert after - before == pytest.approx(3600.0, abs=0.01)
    assert wall.steps == 1
    assert any("wall clock moved" in r.getMessage() for r in caplog.records)
    assert wall.utc(t) == after and wall.steps == 1  # once, not at every record


def test_lockstep_utc_starts_at_the_first_record():
    wall = WallClock(simulated=True)
    u0 = wall.utc(0.0)
    assert u0 == pytest.approx(time.time(), abs=0.05)
    assert wall.utc(10.0) - u0 == pytest.approx(10.0)


def test_format_follows_the_suffix_and_refuses_a_contradiction(jhurov_path, tmp_path):
    from rovd.config import ConfigError, load_config
    from rovd.runtime.runlogs import log_paths

    assert log_paths("a/run.csv", None) == (tmp_path.__class__("a/run.csv"), None)
    csv_p, mcap_p = log_paths("a/run.mcap", None)
    assert csv_p is None and mcap_p.name == "run.mcap"
    csv_p, mcap_p = log_paths("a/run.csv", "both")
    assert csv_p.name == "run.csv" and mcap_p.name == "run.mcap"
    bad = tmp_path / "bad.toml"
    bad.write_text('[daemon.log]\npath = "x.mcap"\nformat = "csv"\n')
    with pytest.raises(ConfigError, match="format"):
        load_config(jhurov_path, [bad])


def test_the_daemon_writes_both_formats_of_the_same_ticks(jhurov_path, tmp_path, caplog):
    # The whole daemon (emulated amplifiers on a virtual bus, no sensors), format "both".
    from rovd.analysis.logread import read_run

    from .virtual_daemon import run_daemon_on_virtual_can

    caplog.set_level(logging.INFO, logger="rovd")  # as `rovd run` configures it
    code, daemon, cfg = run_daemon_on_virtual_can(
        jhurov_path,
        f"rovd-mcap-{tmp_path.name}",
        {
            "run_for_s": 1.0,
            "realtime": {"gc_freeze": False},
            "log": {"path": str(tmp_path / "run.csv"), "format": "both"},
        },
    )
    assert code == 0, daemon.stop_reason
    st = daemon.status()["log"]
    assert st["written"] == daemon.ticks and st["mcap"]["lost"] == 0
    csv_cols, _ = read_run([tmp_path / "run.csv"])
    mcap_cols, info = read_run([tmp_path / "run.mcap"])
    assert len(csv_cols["t"]) == len(mcap_cols["t"]) == daemon.ticks
    assert max(abs(csv_cols["t"] - mcap_cols["t"])) < 1e-6  # the CSV keeps µs
    assert info.thrusters == [u.name for u in cfg.thrusters.unit]
    assert json.loads(info.metadata["config"])["vehicle"]["name"] == "JHUROV"
    assert info.metadata["version"]
    # events: what the daemon logged while the MCAP was open, e.g. the loop's start
    assert any("control loop at" in e["message"] for e in info.events)


def test_the_estimators_beliefs_are_a_topic_and_a_csv_block():
    from rovd.records.csvrow import columns, csv_fields
    from rovd.records.topics import tick_messages

    rec = record(1)
    rec.t_utc = 1.7e9
    rec.heading_offset, rec.heading_correction = 0.52, -0.01
    rec.refused, rec.restarts = [7, 0, 1, 0], [1, 0, 0, 0]
    rec.suspect = [n in ("sharps", "kvh") for n in SENSORS]
    body = dict(tick_messages(rec, NAMES))["/rovd/beliefs"]
    assert body["heading_offset"] == 0.52 and body["heading_correction"] == -0.01
    assert body["x1"] == {"refused": 7, "restarts": 1} and body["x3"]["refused"] == 1
    assert body["suspect"] == {n: n in ("sharps", "kvh") for n in SENSORS}
    row = dict(zip(columns(5), csv_fields(rec), strict=True))
    assert row["heading_offset"] == "0.52" and row["x1_refused"] == "7"
    assert row["x1_restarts"] == "1" and row["suspect_sharps"] == "1"
    assert row["suspect_kvh"] == "1" and row["suspect_paro"] == "0"
