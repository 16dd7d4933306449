"""The DVL/USBL suite's filter on a simulated vehicle (tests/estimation/dvl_usbl_sim.py): it
converges, corrects a late fix at its time, refuses an outlier burst without locking itself out,
and says what it knows without bottom lock (σ, degraded, invalid), never taking a DVL frame
without lock for a vehicle at rest."""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np
import pytest

from rovd.estimation import DvlUsblEstimator
from rovd.estimation.horizontal import HorizontalFilter
from tests.estimation.dvl_usbl_sim import ACCEL_MAX, Sim, circling, make, run, settings, station


def _rms(r, after: float = 20.0) -> float:
    keep = r.t > after
    return float(np.sqrt(np.mean(np.sum((r.est - r.truth)[keep] ** 2, axis=1))))


def fast(t: float) -> tuple[float, float, float, float, float, float]:
    """A circle of 3 m radius at 0.6 m/s, heading fixed: a late fix is 0.3 m behind."""
    w = 0.2
    n, e = 3.0 * math.sin(w * t), 3.0 * (1.0 - math.cos(w * t))
    return n, e, 0.4, 3.0 * w * math.cos(w * t), 3.0 * w * math.sin(w * t), 0.0


def drifting(t: float) -> tuple[float, float, float, float, float, float]:
    """Drifting north at 0.1 m/s, then from t = 40 s accelerating at 0.01 m/s² (a current)."""
    a = 0.01 if t > 40.0 else 0.0
    dt = max(t - 40.0, 0.0)
    return 0.1 * t + 0.5 * a * dt * dt, 0.0, 0.3, 0.1 + a * dt, 0.0, 0.0


def test_converges_on_a_moving_turning_vehicle():
    est = make()
    r = run(est, Sim(truth=circling), 90.0)
    assert _rms(r) < 0.08  # USBL σ ≈ 0.2 m per fix, DVL 1 cm/s: the blend is far better
    z = ((r.est - r.truth) / r.sigma)[r.t > 20.0]
    assert 0.4 < float(np.sqrt(np.mean(z**2))) < 1.6  # σ describes the error it has
    assert r.valid[r.t > 2.0].all() and not any(r.degraded[-10:])
    assert est.horizontal.rejected == 0 and est.kf["x1"].initialized


def test_a_late_fix_is_corrected_at_its_time_not_on_arrival():
    at_time, on_arrival, from_latency = [], [], []
    for seed in (1, 2, 3):
        at_time.append(_rms(run(make(), Sim(truth=fast, seed=seed), 90.0)))
        arrival = make(settings(usbl_latency_s=0.0))  # a GGA without time, taken as it comes
        on_arrival.append(_rms(run(arrival, Sim(truth=fast, seed=seed, usbl_age=False), 90.0)))
        latency = make(settings(usbl_latency_s=0.5))  # without time, the configured latency
        from_latency.append(_rms(run(latency, Sim(truth=fast, seed=seed, usbl_age=False), 90.0)))
    assert sum(at_time) < 0.8 * sum(on_arrival), (at_time, on_arrival)
    assert from_latency == pytest.approx(at_time, rel=1e-9)  # the age and the setting agree


def test_rewinding_equals_a_filter_that_had_the_fix_at_its_time():
    def feed(late: bool) -> HorizontalFilter:
        f = HorizontalFilter(0.01, 3.0, 5.0, 10, 0.03, accel_max=3.0)
        f.usbl(0.0, 1.0, 2.0, 0.2)
        fix = (2.35, 1.0 + 0.3 * 2.35 + 0.05, 2.0 - 0.01, 0.2)
        pending = not late
        for k in range(1, 40):
            t = 0.1 * k
            if pending and t > fix[0]:
                f.usbl(*fix)
                pending = False
            f.dvl(t, (0.3, 0.0), np.eye(2) * 1e-4)
        if late:
            f.usbl(*fix)  # 1.55 s after its time of validity
        return f

    a, b = feed(late=True), feed(late=False)
    assert a.hist[-1].t == b.hist[-1].t
    np.testing.assert_allclose(a.hist[-1].x, b.hist[-1].x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.hist[-1].p, b.hist[-1].p, rtol=0, atol=1e-12)
    assert a.usbl(-5.0, 0.0, 0.0, 0.2).why == "too_old"  # older than its history


def test_a_burst_of_outliers_is_refused_and_moves_the_estimate_less_than_5_cm():
    burst = lambda t: (5.0, 0.0) if 40.0 <= t < 45.0 else (0.0, 0.0)  # noqa: E731
    est = make()
    a = run(est, Sim(truth=station, usbl_offset=burst), 60.0)
    without = run(make(), Sim(truth=station, usbl_on=lambda t: not 40.0 <= t < 45.0), 60.0)
    assert est.horizontal.rejected == 5 and est.horizontal.reinits == 0
    before = a.est[np.searchsorted(a.t, 40.0)]
    during = (a.t >= 40.0) & (a.t < 47.0)
    assert np.abs(a.est[during] - before).max() < 0.05
    np.testing.assert_allclose(a.est, without.est, atol=1e-9)  # as if they had not come
    assert a.valid[during].all()  # dead reckoning carries it: no failsafe for a burst
    assert any("fixes refused by the gate" in d for d in np.array(a.degraded)[during])
    assert not a.degraded[-1]


def test_a_genuine_relocation_re_initialises_after_n_refusals():
    moved = lambda t: (3.0, -1.0) if t >= 40.0 else (0.0, 0.0)  # noqa: E731
    est = make()
    sim = Sim(truth=station, usbl_offset=moved)
    r = run(est, sim, 70.0)
    n = est.settings.max_refusals
    assert est.horizontal.reinits == 1 and est.kf["x1"].restarts == 1
    assert est.horizontal.rejected == n  # refused until the N-th, accepted after
    i = np.searchsorted(r.t, 40.0 + n - 1.0)  # before the N-th fix arrives: still refused
    assert np.hypot(*(r.est[i] - r.truth[i])) < 0.1
    end = r.est[-1] - (r.truth[-1] + [3.0, -1.0])
    assert np.hypot(*end) < 0.2  # on the fixes again: no lock-out
    warn = [e for lvl, e in est.events if lvl == logging.WARNING and "re-initialised" in e]
    assert len(warn) == 1 and f"{n} fixes in a row" in warn[0]


def test_bottom_lock_lost_with_fixes_degrades_and_returns():
    lost = lambda t: not 40.0 <= t < 50.0  # noqa: E731
    est = make()
    r = run(est, Sim(truth=circling, lock=lost), 70.0)
    i39, i49 = np.searchsorted(r.t, [39.0, 49.0])
    assert r.sigma[i49].max() > 2.0 * r.sigma[i39].max()  # USBL alone knows less
    assert r.valid[(r.t > 2.0)].all()  # 10 s without lock is no fault
    assert r.degraded[i49] == "dvl: no bottom lock, position from USBL fixes alone"
    assert not r.degraded[-1]
    assert np.hypot(*(r.est[i49] - r.truth[i49])) < 3.0 * r.sigma[i49].max()
    events = [(lvl, e) for lvl, e in est.events if "degraded" in e]
    assert events[0] == (logging.WARNING, f"x1, x2 degraded: {r.degraded[i49]}")
    assert events[-1][0] == logging.INFO


def test_dead_reckoning_without_lock_or_fixes_stays_within_its_2_sigma():
    outside = []
    for seed in range(1, 6):
        sim = Sim(
            truth=drifting,
            seed=seed,
            lock=lambda t: not 40.0 <= t < 50.0,
            usbl_on=lambda t: not 38.0 <= t < 50.0,
        )
        r = run(make(settings(sigma_bound_m=100.0)), sim, 50.0)
        loss = r.t >= 40.0
        err, sig = np.abs(r.est - r.truth)[loss, 0], r.sigma[loss, 0]
        assert np.all(np.diff(sig) >= -1e-12)  # σ only grows
        outside.append(float(np.mean(err > 2.0 * sig)))
        assert "position predicted at constant velocity" in r.degraded[-1]
    assert np.mean(outside) < 0.1  # within 2σ (the drift's 0.5 m included)


def test_sigma_past_its_bound_is_invalid_with_the_reason_and_valid_again():
    est = make()
    dark = lambda t: not 40.0 <= t < 60.0  # noqa: E731
    r = run(est, Sim(truth=station, lock=dark, usbl_on=dark), 75.0)
    bad = ~r.valid[:, 0] & (r.t > 2.0)
    assert bad.any() and r.t[bad].min() > 40.0 and r.t[bad].max() < 63.0
    first = int(np.argmax(bad))
    assert r.sigma[first, 0] > 0.5 >= r.sigma[first - 1, 0]
    assert r.why_invalid[first].startswith("position σ 0.50 m above the bound 0.50 m (dvl:")
    assert r.valid[-1].all() and not r.why_invalid[-1]
    texts = [e for _, e in est.events]
    assert any(e.startswith("x1 not valid: position σ") for e in texts)
    assert any(e.startswith("x1 valid again: position σ") for e in texts)


def test_a_dvl_frame_without_lock_is_never_a_zero_velocity():
    def cruising(t: float) -> tuple[float, float, float, float, float, float]:
        return 0.3 * t, 0.0, 0.0, 0.3, 0.0, 0.0

    class Zeroed(Sim):  # a DVL that reports zeros with valid = 0, or NaN with valid = 1
        def measurements(self, k: int, dt: float):
            out = super().measurements(k, dt)
            t = k * dt
            if not 40.0 <= t < 46.0:
                return out
            bad = {"vx": 0.0, "vy": 0.0, "vz": 0.0, "valid": 0.0}
            if t >= 43.0:
                bad = {"vx": math.nan, "vy": math.nan, "vz": math.nan, "valid": 1.0}
            return [replace(m, values=bad) if m.sensor == "dvl" else m for m in out]

    est = make()
    r = run(est, Zeroed(truth=cruising, usbl_on=lambda t: t < 40.0), 46.0)
    assert abs(est.horizontal.hist[-1].x[2] - 0.3) < 0.02  # still cruising at 0.3 m/s
    assert np.abs(r.est - r.truth)[r.t > 40.0].max() < 0.1  # zeros would be 1.8 m behind
    assert r.degraded[-1].startswith("dvl: no bottom lock and usbl")


def test_a_dvl_velocity_the_vehicle_cannot_have_is_refused_and_makes_it_suspect():
    class Wild(Sim):  # from t = 30 s the DVL reports 4 m/s, twice what the vehicle can do
        def measurements(self, k: int, dt: float):
            out = super().measurements(k, dt)
            if not 30.0 <= k * dt < 33.0:
                return out
            fast = {"vx": 4.0 + 1e-4 * k, "vy": 0.0, "vz": 0.0, "valid": 1.0}  # live, not frozen
            return [replace(m, values=fast) if m.sensor == "dvl" else m for m in out]

    est = DvlUsblEstimator(settings(), accel_max=ACCEL_MAX, speed_max={"x1": 2.0})
    r = run(est, Wild(truth=station), 40.0)
    assert est.dvl.impossible == 30 and not est.dvl.suspect  # possible again after 33 s
    i = np.searchsorted(r.t, 32.95)
    err = np.abs(r.est[i] - r.truth[i])
    assert (err < 3.0 * r.sigma[i]).all() and err.max() < 0.5  # 4 m/s for 3 s would be 12 m
    assert r.degraded[i].startswith("dvl: velocity beyond the vehicle's, refused, position from")
    warn = [e for lvl, e in est.events if e.startswith("dvl suspect")]
    assert len(warn) == 1 and "5 reports in a row faster than the vehicle can move" in warn[0]
    assert any(e.startswith("dvl consistent again") for _, e in est.events)
    assert r.degraded[-1].startswith("dvl: velocity back, the estimate recovering")


def test_the_dvls_place_on_the_body_is_taken_out_of_its_velocity_in_a_turn():
    def turning(t: float) -> tuple[float, float, float, float, float, float]:
        return 1.0, 2.0, 0.8 * math.sin(0.5 * t), 0.0, 0.0, 0.4 * math.cos(0.5 * t)

    place = (0.3, 0.1)  # the DVL 0.3 m forward, 0.1 m to starboard of the reference point
    errs = {}
    for told in (place, (0.0, 0.0)):
        sim = Sim(truth=turning, dvl_offset=place, usbl_on=lambda t: t < 10.0)
        r = run(make(settings(dvl_offset_m=told)), sim, 40.0)
        err = r.est - r.truth  # from the last fix on, what dead reckoning adds to its error
        drift = err[r.t > 10.0] - err[np.searchsorted(r.t, 10.0)]
        errs[told] = float(np.hypot(*drift.T).max())
    assert errs[place] < 0.08 < 0.3 < errs[(0.0, 0.0)], errs  # a turn is no motion


def test_a_magnetic_heading_is_turned_to_true_north_by_the_declination():
    decl = math.radians(12.0)

    class Magnetic(Sim):  # the AHRS reports magnetic heading, 12° west of true
        def measurements(self, k: int, dt: float):
            out = []
            for m in super().measurements(k, dt):
                if m.sensor == "ahrs":
                    h = (m.values["heading"] - decl) % (2 * math.pi)
                    m = replace(m, values={**m.values, "heading": h})
                out.append(m)
            return out

    for told, ok in ((decl, True), (0.0, False)):
        est = make(settings(declination=told))
        r = run(est, Magnetic(truth=fast, usbl_on=lambda t: t < 20.0), 30.0)
        psi = est.state(30.0).x[3]
        assert bool(abs(psi - fast(30.0)[2]) < 0.01) is ok
        err = r.est - r.truth  # 10 s of dead reckoning at 0.6 m/s: 12° is 1.2 m
        assert bool(np.hypot(*(err[-1] - err[np.searchsorted(r.t, 20.0)])) < 0.2) is ok
