"""The DVL's velocity back after a loss of bottom lock enters gradually (``horizontal.py``'s
rejoin): no report moves the velocity by more than a fraction of its error, and the estimate
still converges on the DVL's within the rejoin time."""

from __future__ import annotations

import math

import numpy as np

from rovd.config.estimation import DvlUsblConfig
from rovd.estimation.horizontal import HorizontalFilter
from tests.estimation.dvl_usbl_sim import Sim, make, run, station

LOSS = (20.0, 30.0)  # bottom lock lost [s]


def _truth(t: float) -> tuple[float, float]:
    """North position [m] and velocity [m/s]: 0.3 m/s until the loss starts, then at rest."""
    return (0.3 * min(t, LOSS[0]), 0.3 if t < LOSS[0] else 0.0)


def _fly(rejoin_s: float, until: float = 40.0) -> tuple[np.ndarray, np.ndarray]:
    """DVL at 10 Hz (bottom lock but in ``LOSS``), exact USBL fixes at 1 Hz (but in the loss's
    first 8 s: the filter keeps its velocity): (time, v_n) just before the first report back,
    then after each report."""
    f = HorizontalFilter(0.01, 3.0, 5.0, 10, 0.03, accel_max=3.0, rejoin_s=rejoin_s)
    f.dvl(0.0, (0.3, 0.0), np.eye(2) * 1e-4)
    f.usbl(0.0, 0.0, 0.0, 0.2)
    out = []
    for k in range(1, round(until * 10)):
        t = 0.1 * k
        n, v = _truth(t)
        if k % 10 == 0 and not LOSS[0] <= t < LOSS[1] - 2.0:
            f.usbl(t, n, 0.0, 0.2)
        if LOSS[0] <= t < LOSS[1]:
            f.no_lock(t)
            continue
        if not out and t >= LOSS[1]:
            out.append((t, f.hist[-1].x[2]))
        f.dvl(t, (v, 0.0), np.eye(2) * 1e-4)
        if out:
            out.append((t, f.hist[-1].x[2]))
    a = np.array(out)
    return a[:, 0], a[:, 1]


def test_without_the_rejoin_the_first_report_back_snaps_the_velocity():
    _, v = _fly(0.0)
    e0 = abs(v[0])  # just before the return: the velocity the USBL fixes alone left
    assert e0 > 0.01  # the loss left an error to correct
    assert abs(v[1]) < 0.01 * e0  # one report takes it all: the snap the rejoin removes


def test_the_returning_velocity_enters_gradually_and_converges():
    rejoin_s = DvlUsblConfig().dvl_rejoin_s
    assert rejoin_s > 0.0  # the suite's default rejoins
    t, v = _fly(rejoin_s)
    e0 = abs(v[0])
    assert e0 > 0.01
    steps = np.abs(np.diff(v))
    assert steps[0] <= HorizontalFilter.REJOIN_GAIN_MIN * e0 * 1.01  # the first report: 1 %
    # N = 30 reports over T: the largest step ≈ 0.6 e0 / √N ≈ 0.11 e0 (module text)
    assert steps.max() < 0.6 / math.sqrt(rejoin_s * 10) * e0 * 1.3
    done = t >= LOSS[1] + rejoin_s
    assert np.all(np.abs(v[done]) < 0.01 * e0)  # on the DVL's velocity after T
    assert np.all(np.abs(v[t < LOSS[1] + rejoin_s / 3]) > 0.1 * e0)  # not at once: gradual


def test_a_report_within_its_spell_is_not_rejoined():
    fa = HorizontalFilter(0.01, 3.0, 5.0, 10, 0.03, rejoin_s=3.0)
    fb = HorizontalFilter(0.01, 3.0, 5.0, 10, 0.03, rejoin_s=0.0)
    for f in (fa, fb):
        f.dvl(0.0, (0.3, 0.0), np.eye(2) * 1e-4)
        f.usbl(0.0, 0.0, 0.0, 0.2)
        for k in range(1, 50):
            f.dvl(0.1 * k, (0.3, 0.0), np.eye(2) * 1e-4)
            if k % 10 == 0:
                f.usbl(0.1 * k, 0.03 * k, 0.0, 0.2)
    np.testing.assert_array_equal(fa.hist[-1].x, fb.hist[-1].x)  # unbroken lock: as before
    np.testing.assert_array_equal(fa.hist[-1].p, fb.hist[-1].p)


def test_x1_x2_stay_degraded_until_the_estimate_has_recovered():
    est = make()
    lost = lambda t: not 30.0 <= t < 40.0  # noqa: E731
    r = run(est, Sim(truth=station, lock=lost), 90.0)
    deg = np.array([bool(d) for d in r.degraded])
    assert deg[(r.t > 30.5) & (r.t < 40.0)].all()  # the loss
    back = (r.t >= 40.2) & (r.t < 40.0 + est.settings.dvl_rejoin_s)
    assert deg[back].all()  # lock back: the velocity still rejoining
    assert all("recovering" in d for d in np.array(r.degraded)[back])
    assert not deg[r.t > 80.0].any()  # recovered: σ back near its value at the loss
    i = np.searchsorted(r.t, 30.0)
    end = np.flatnonzero(deg)[-1]
    assert r.sigma[end + 1, 0] <= HorizontalFilter.RECOVERED_SIGMA_RATIO * r.sigma[i, 0] * 1.05
