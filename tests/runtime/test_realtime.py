"""The loop's real-time options: the collector runs in the loop's slack, never inside a tick."""

from __future__ import annotations

import gc
from pathlib import Path

import pytest

from rovd.runtime.realtime import SlackCollector

from .virtual_daemon import run_daemon_on_virtual_can


@pytest.fixture
def small_gc_threshold():
    """A young generation small enough that a second of ticks collects it many times."""
    old = gc.get_threshold()
    gc.set_threshold(50, old[1], old[2])
    yield
    gc.set_threshold(*old)
    gc.enable()
    gc.unfreeze()  # a daemon run with gc_freeze froze this test process's heap


def _run_daemon(jhurov_path: Path, channel: str, after_tick: bool, freeze: bool = True):
    realtime = {"gc_freeze": freeze, "gc_after_tick": after_tick}
    code, daemon, _ = run_daemon_on_virtual_can(
        jhurov_path, channel, {"run_for_s": 1.0, "realtime": realtime}
    )
    assert code == 0, daemon.stop_reason
    return daemon


def test_collections_run_between_ticks_not_inside_them(jhurov_path, tmp_path, small_gc_threshold):
    daemon = _run_daemon(jhurov_path, f"rovd-gc-{tmp_path.name}", after_tick=True)
    gcs = daemon.gc.summary()
    assert sum(gcs["collections"]) > 5  # the loop did collect: cycles are still freed
    assert gcs["inside_ticks"] == 0
    assert daemon.realtime["gc_after_tick"] == "ok"
    assert gc.isenabled()  # given back at the end of the run


def test_without_it_the_collector_runs_inside_ticks(jhurov_path, tmp_path, small_gc_threshold):
    """The control: Python's own collector, started by allocations, lands inside ticks."""
    daemon = _run_daemon(jhurov_path, f"rovd-gc-{tmp_path.name}", after_tick=False)
    assert daemon.gc.summary()["inside_ticks"] > 0


def test_without_a_frozen_heap_python_keeps_collecting(jhurov_path, tmp_path, small_gc_threshold):
    """A full collection of an unfrozen heap outlasts a tick's slack: no taking over then."""
    daemon = _run_daemon(jhurov_path, f"rovd-gc-{tmp_path.name}", after_tick=True, freeze=False)
    assert daemon.realtime["gc_after_tick"].startswith("off")
    assert gc.isenabled()


def test_slack_collector_collects_what_python_would(small_gc_threshold):
    sc = SlackCollector()
    sc.start(frozen=True)
    try:
        assert not gc.isenabled()
        sc.collect_due()  # whatever was pending at start
        junk = [[] for _ in range(200)]  # 200 allocations: past the young threshold of 50
        assert gc.get_count()[0] > 50  # still counted while automatic collection is off
        assert sc.collect_due() >= 0
        assert gc.get_count()[0] < 50
        del junk
    finally:
        sc.stop()
    assert gc.isenabled()


def test_slack_collector_leaves_a_disabled_collector_alone():
    gc.disable()
    try:
        sc = SlackCollector()
        sc.start(frozen=True)
        assert not sc.active and sc.collect_due() == -1
        sc.stop()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_the_oldest_generation_due_is_the_one_collected(monkeypatch):
    """Python collects generation 2 when its count is over its threshold, whatever the count
    of generation 1 (gc_collect_generations walks from the oldest down)."""
    sc = SlackCollector()
    sc.active, sc.thresholds = True, (700, 10, 10)
    done = []
    monkeypatch.setattr(gc, "collect", lambda g: done.append(g) or 0)
    for counts, want in (
        ((701, 3, 11), 2),
        ((701, 11, 3), 1),
        ((701, 11, 11), 2),
        ((701, 3, 3), 0),
        ((700, 11, 11), None),  # nothing is due until the young generation is over its own
    ):
        monkeypatch.setattr(gc, "get_count", lambda c=counts: c)
        done.clear()
        got = sc.collect_due()
        assert done == ([] if want is None else [want]) and got == (-1 if want is None else want)
