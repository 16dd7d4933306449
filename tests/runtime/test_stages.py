"""The per-stage tick histograms (rovd.runtime.stages): counts, quantiles and the window."""

from rovd.runtime.stages import BINS, NAMES, STAGES, StageTimes, format_summary


def _tick(st: StageTimes, stage_us: list[int], send_us: int, lateness_s: float, now: float):
    t = 1_000_000
    st.marks[0] = t
    for k, d in enumerate(stage_us):
        t += d * 1000
        st.marks[k + 1] = t
    st.record(send_us * 1000, lateness_s, now)


def test_stages_quantiles_and_totals_from_marks():
    st = StageTimes(window_s=1e9, clock=lambda: 0.0)
    durations = [1, 2, 3, 4, 5, 6, 7, 0, 0, 10, 8, 9]  # encode+send as one span, split below
    durations[STAGES.index("encode")] = 30  # 30 µs of which 20 µs on the bus
    for k in range(100):
        _tick(st, durations, 20, 50e-6 if k < 99 else 3e-3, 0.0)
    s = st.summary("run")
    assert set(s) == set(NAMES)
    assert s["read"]["p50_us"] == 1.0  # its bin's upper edge (2 µs) capped by the maximum
    assert s["encode"]["mean_us"] == 10.0 and s["send"]["mean_us"] == 20.0
    compute = sum(durations[: STAGES.index("send") + 1])
    assert s["compute"]["mean_us"] == compute
    assert s["tick"]["mean_us"] == sum(durations)
    assert s["lateness"]["p50_us"] == 51.0  # the upper edge of the 50 µs bin
    assert s["lateness"]["max_us"] == 3000.0  # beyond the bins: the exact maximum
    assert s["lateness"]["p999_us"] == 3000.0
    assert "read 1/1/1" in format_summary(s)


def test_window_swaps_and_keeps_the_run():
    now = [0.0]
    st = StageTimes(window_s=10.0, clock=lambda: now[0])
    d = [1] * len(STAGES)
    for _ in range(5):
        _tick(st, d, 0, 0.0, 1.0)
    assert st.status()["window"]["read"]["n"] == 5  # no window completed yet: the current one
    _tick(st, [BINS + 5] * len(STAGES), 0, 0.0, 11.0)  # closes the window
    _tick(st, d, 0, 0.0, 12.0)
    status = st.status()
    assert status["window"]["read"]["n"] == 6
    assert status["window"]["read"]["max_us"] == float(BINS + 5)
    assert status["run"]["read"]["n"] == 7
    _tick(st, d, 0, 0.0, 13.0)
    assert st.status() is status  # kept until the next window closes
    _tick(st, d, 0, 0.0, 22.0)
    assert st.status()["window"]["read"]["n"] == 3


def test_rovctl_status_shows_the_last_window():
    from rovd.cli.rovctl import render

    st = StageTimes(window_s=1e9, clock=lambda: 0.0)
    _tick(st, [3] * len(STAGES), 1, 20e-6, 0.0)
    reply = {
        "cmd": "status",
        "state": {
            "mode": "off",
            "reason": "not enabled",
            "enabled": [],
            "dof": {
                d: {
                    "law": "NL",
                    "ramping": False,
                    "kp": 1,
                    "kd": 1,
                    "gamma": [0] * 4,
                    "eps": 0,
                    "psi": [0] * 4,
                    "trajectory": None,
                }
                for d in ("x1", "x2", "x3", "x4")
            },
            "daemon": {"ticks": 1, "tick_stages": st.status()},
        },
    }
    text = render(reply)
    assert "tick stages p50/p99/max [µs], last window: read 3/3/3" in text
