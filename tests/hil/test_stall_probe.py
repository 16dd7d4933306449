"""The host-stall probes of the tick benchmark: what counts as an overrun the machine caused."""

from bench import stall_probe

P = 0.004  # a 250 Hz period


def test_a_stall_covering_the_delay_explains_the_overrun():
    gaps = [[0, 10.000, 0.007]]  # a probe on CPU 0 slept at 10.000 and woke at 10.007
    # due at 10.002, woke at 10.0075 (5.5 ms late): less the stall it would have been on time
    assert stall_probe.explained(10.0075, 0.0055, gaps, P)


def test_a_stall_during_the_previous_tick_counts():
    # the tick before woke at 9.998 and was stalled 10.000-10.006: this one woke late
    gaps = [[1, 9.999, 0.007]]
    assert stall_probe.explained(10.0065, 0.0045, gaps, P, t_from=9.998)
    assert not stall_probe.explained(10.0065, 0.0045, [], P, t_from=9.998)


def test_a_short_stall_inside_a_long_delay_explains_nothing():
    # 12 ms late at 100 Hz, a 2.6 ms gap of which 1 ms is the probe's own sleep: 10.4 ms left
    assert not stall_probe.explained(10.020, 0.012, [[1, 10.010, 0.0026]], 0.010)
    # gaps on two CPUs count once where they overlap (their union, not their sum)
    same = [[0, 10.004, 0.004], [1, 10.004, 0.004]]  # 3 ms each, the same 3 ms
    assert not stall_probe.explained(10.010, 0.008, same, P)
    assert stall_probe.explained(10.010, 0.008, [[0, 10.001, 0.004], [1, 10.004, 0.004]], P)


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
