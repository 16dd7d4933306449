"""Clocks: the timerfd grid is absolute (no drift), late ticks are skipped and counted."""

import asyncio
import time

import pytest

from rovd.runtime.clock import LockstepClock, SleepClock, TimerfdClock


@pytest.mark.parametrize("early", [0.0, 0.0009])
def test_timerfd_ticks_lie_on_the_absolute_grid_and_never_early(early):
    async def main():
        clock = TimerfdClock(0.002, wake_early=early)
        ticks = [await clock.next_tick() for _ in range(50)]
        clock.close()
        return clock, ticks

    clock, ticks = asyncio.run(main())
    for tk in ticks:
        assert tk.deadline == pytest.approx(clock.start + tk.index * 0.002, abs=1e-9)
        assert tk.now >= tk.deadline  # never before the deadline, woken early or not
    assert ticks[-1].index == 49 + sum(t.missed for t in ticks)
    # Armed 0.9 ms early, the timer fired before the grid point and the clock spun the rest:
    # a clock that armed the grid itself could never spin.
    assert (clock.spun_s > 0) == (early > 0)


def test_timerfd_skips_ticks_it_slept_through_and_reports_them():
    async def main():
        clock = TimerfdClock(0.002)
        first = await clock.next_tick()
        time.sleep(0.0105)  # block the loop for five periods and a bit
        late = await clock.next_tick()
        clock.close()
        return first, late

    first, late = asyncio.run(main())
    assert late.missed >= 4
    assert late.index == first.index + late.missed + 1
    assert late.deadline > first.deadline + 0.009  # the grid point just passed, not a replay


@pytest.mark.parametrize("early", [-0.0001, 0.001, 0.005])
def test_waking_early_by_half_a_period_or_more_is_refused(early):
    with pytest.raises(ValueError, match="wake_early"):
        TimerfdClock(0.002, wake_early=early)


def test_sleep_clock_is_the_drifting_baseline():
    async def main():
        clock = SleepClock(0.002)
        ticks = [await clock.next_tick() for _ in range(30)]
        return ticks

    ticks = asyncio.run(main())
    # Relative sleeps add their overshoot every period: lateness grows along the run.
    assert ticks[-1].lateness > ticks[1].lateness


def test_lockstep_clock_advances_simulated_time_only():
    c = LockstepClock(0.01)
    ticks = [c.advance() for _ in range(3)]
    assert [t.now for t in ticks] == pytest.approx([0.0, 0.01, 0.02])
    assert all(t.lateness == 0 and t.missed == 0 for t in ticks)


def test_deadlines_stay_on_the_kernels_grid_at_rates_with_no_whole_ns_period():
    """At 120 Hz the period is 8 333 333.3 ns; the kernel keeps 8 333 333. Deadlines computed
    from the float period would leave the kernel's expirations by 0.33 ns a tick (3.3 ms after
    10^7 ticks, a day), and the early wake-up would absorb it."""
    import ctypes

    from rovd.runtime import clock as clk

    c = TimerfdClock(1 / 120, wake_early=0.0003)
    try:
        cur = clk._itimerspec()
        assert clk._libc.timerfd_gettime(c._fd, ctypes.byref(cur)) == 0
        kernel_ns = cur.it_interval.tv_sec * 1_000_000_000 + cur.it_interval.tv_nsec
        k = 10**7
        assert round((c.deadline(k) - c.deadline(0)) * 1e9) == k * kernel_ns
    finally:
        c.close()
