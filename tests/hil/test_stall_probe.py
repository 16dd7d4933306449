"""The host-stall probes of the tick benchmark: what counts as an overrun the machine caused."""

from bench import stall_probe


def test_a_gap_covering_the_wait_explains_the_overrun():
    gaps = [[0, 10.000, 0.006]]  # CPU 0 did not run from 10.000 s to 10.006 s
    # due at 10.002, woke at 10.0065: all of the wait but 0.5 ms (a wake-up) was the stall
    assert stall_probe.explained(10.0065, 0.0045, gaps)


def test_a_short_gap_inside_a_long_wait_explains_nothing():
    # 12 ms late, 2.6 ms of it (1 ms the probe's own sleep) seen by a probe: the rest is ours
    assert not stall_probe.explained(10.020, 0.012, [[1, 10.010, 0.0026]])
    # two probes' gaps together (their union, not their sum) cover the wait
    gaps = [[0, 10.008, 0.008], [1, 10.010, 0.004], [1, 10.015, 0.005]]
    assert stall_probe.explained(10.020, 0.012, gaps)


def test_a_gap_before_or_after_the_late_window_explains_nothing():
    gaps = [[1, 9.990, 0.005], [0, 10.010, 0.004]]  # 9.990-9.995 and 10.010-10.014
    assert not stall_probe.explained(10.0065, 0.0045, gaps)  # waited 10.002-10.0065
    assert not stall_probe.explained(10.0065, 0.0045, [])


def test_probes_report_their_gaps_when_stopped_early():
    """Stopped by the benchmark when its trial ends, a probe still prints what it saw."""
    import os
    import time

    probes = stall_probe.start(60.0, gap_s=0.0025)
    time.sleep(1.0)  # started and sleeping (their start-up takes ~50 ms)
    for p in probes:
        p.terminate()
    gaps = stall_probe.collect(probes)
    assert all(p.returncode == 0 for p in probes)
    if os.geteuid() == 0:  # SCHED_FIFO granted: the gaps count
        assert isinstance(gaps, list)
        assert all(len(g) == 3 and g[2] > 0.0025 for g in gaps)
    else:  # refused: no figure rather than one the daemon's own ticks could fake
        assert gaps is None
