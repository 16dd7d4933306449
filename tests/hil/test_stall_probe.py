"""The host-stall probes of the tick benchmark: what counts as an overrun the machine caused."""

from bench import stall_probe


def test_a_gap_overlapping_the_late_window_explains_the_overrun():
    gaps = [[0, 10.000, 0.006]]  # CPU 0 did not run from 10.000 s to 10.006 s
    # due at 10.002, woke at 10.0065: the gap covers part of the wait
    assert stall_probe.explained(10.0065, 0.0045, gaps)


def test_a_gap_before_or_after_the_late_window_explains_nothing():
    gaps = [[1, 9.990, 0.005], [0, 10.010, 0.004]]  # 9.990-9.995 and 10.010-10.014
    assert not stall_probe.explained(10.0065, 0.0045, gaps)  # waited 10.002-10.0065
    assert not stall_probe.explained(10.0065, 0.0045, [])


def test_probes_report_their_gaps_when_stopped_early():
    """Stopped by the benchmark when its trial ends, a probe still prints what it saw."""
    import time

    probes = stall_probe.start(60.0, gap_s=0.0025)
    time.sleep(1.0)  # started and sleeping (their start-up takes ~50 ms)
    for p in probes:
        p.terminate()
    gaps = stall_probe.collect(probes)
    assert isinstance(gaps, list)
    assert all(len(g) == 3 and g[2] > 0.0025 for g in gaps)
    assert all(p.returncode == 0 for p in probes)
