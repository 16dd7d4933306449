"""The campaign's arithmetic, without a bench: rows lost from a run log's gaps, and verdicts."""

from __future__ import annotations

import pytest
from rovd.hil.faults.measure import Row, is_warning, rows_lost, verdict
from rovd.hil.faults.session import RunRow

P = 0.01


def rows(ts, missed=None):
    missed = missed or [0] * len(ts)
    return [
        RunRow(t, "active", (1, 1, 1, 1), (0,) * 4, m, 0.0, (1.0,) * 5)
        for t, m in zip(ts, missed, strict=True)
    ]


def test_rows_lost_counts_gaps_but_not_ticks_the_loop_skipped():
    assert rows_lost(rows([0.0, 0.01, 0.02, 0.03]), P, None) == 0
    assert rows_lost(rows([0.0, 0.01, 0.05]), P, None) == 3  # 0.02, 0.03, 0.04 missing
    # The loop slept through 0.02-0.04 and said so (missed = 3): nothing lost from the log.
    assert rows_lost(rows([0.0, 0.01, 0.05], [0, 0, 3]), P, None) == 0
    # The daemon died at 0.10: the ticks after its last row never made it either.
    assert rows_lost(rows([0.0, 0.01]), P, 0.10) == 8


def test_verdicts_follow_the_expectation():
    r = Row("c", "can", "zero", end_applied_a=0.0)
    assert verdict(r) == "ok"
    r.end_applied_a = 2.5
    assert verdict(r).startswith("FAIL")
    r = Row("c", "bus", "zero-throughout", max_applied_a=10.0)
    assert verdict(r).startswith("FAIL")
    r = Row("c", "commands", "continue", notes={"estop_rc": 1, "estop_zero_ms": None})
    assert "e-stop" in verdict(r)
    r = Row("c", "serial", "detect", detected=True, detect_ms=3400.0)
    r.notes["detect_within_ms"] = 2500.0
    assert "after 3400 ms" in verdict(r)
    r = Row("c", "process", "continue", recovery="reset+enable: ACTIVE AT 0 A (amps OE 0/5)")
    assert "apply nothing" in verdict(r)
    # a failsafe is not "control goes on", however safely it ended
    for action in ("disabled x2", "safe state"):
        r = Row("c", "nav", "continue", action=action)
        assert verdict(r) == f"FAIL: a failsafe took over ({action})"
    assert verdict(Row("c", "nav", "detect", detected=True, action="disabled x2")) == "ok"


def test_warning_lines_in_both_log_formats():
    assert is_warning("WARNING rovd: x1 disabled")
    assert is_warning("<4>rovd: x1 disabled")  # journal priority prefix
    assert not is_warning("INFO rovd: active")
    assert not is_warning("<6>rovd: active")


def test_active_at_zero_counts_only_zero_thrust_while_active_and_sending():
    from rovd.hil.faults.campaign import active_at_zero
    from rovd.hil.faults.session import TruthRow

    def run(mode: str, amps: float) -> list[RunRow]:
        return [RunRow(0.01 * k, mode, (1,) * 4, (0,) * 4, 0, 0.0, (amps,) * 5) for k in range(100)]

    zero = [TruthRow(0.2 + 0.02 * k, (0.0,) * 4, (0.0,) * 5) for k in range(10)]
    live = [TruthRow(0.2 + 0.02 * k, (0.0,) * 4, (1.0,) * 5) for k in range(10)]
    assert abs(active_at_zero(run("active", 2.0), zero) - 0.2) < 1e-9  # the lie, 10 samples
    assert active_at_zero(run("active", 2.0), live) == 0.0  # current applied
    assert active_at_zero(run("fault", 0.0), zero) == 0.0  # zero because rovd said so
    assert active_at_zero(run("active", 0.0), zero) == 0.0  # active, asking for nothing
    late = [TruthRow(5.0 + 0.02 * k, (0.0,) * 4, (0.0,) * 5) for k in range(10)]
    assert active_at_zero(run("active", 2.0), late) == 0.0  # no run-log row: not known


def test_drift_and_sink_are_measured_from_the_truth_against_the_reference():
    from rovd.hil.faults.measure import drift, sink
    from rovd.hil.faults.session import TruthRow

    def row(t, en3, xd3):
        return RunRow(t, "active", (1, 1, en3, 1), (0,) * 4, 0, 0.0, (1.0,) * 5, (0, 0, xd3, 0))

    logged = [row(0.01 * k, 1, 2.0) for k in range(300)] + [
        row(0.01 * k, 0, 2.0) for k in range(300, 600)
    ]
    # on its reference (2.0 m) until 3 s, then x3 out and the vehicle sinking 0.1 m/s
    truth = [
        TruthRow(0.02 * k, (0.0, 0.0, 2.0 + max(0.0, 0.02 * k - 3.0) * 0.1, 0.0), (1.0,) * 5)
        for k in range(300)
    ]
    assert sink(truth, logged, 3.0, 5.98) == pytest.approx(0.298, abs=1e-3)
    # 0.05 m from the reference between 3 and 3.5 s, beyond 0 in the 3 s before
    off = [TruthRow(tr.t, (0.05 if tr.t >= 3.0 else 0.0, 0, 2.0, 0), tr.applied) for tr in truth]
    assert drift(off, logged, 3.0, 3.5) == (0.05, 0.0)
