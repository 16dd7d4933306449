"""Gyro-drift reset: 1°/min drift, KVH reference at 1°, error bounded by the interval, no step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovd.estimation import GyroDriftReset

DRIFT = math.radians(1.0) / 60.0  # 1 deg/min [rad/s]
KVH_SIGMA = math.radians(0.5)  # KVH ADGC heading precision 1 deg (Table V)
RATE = 20.0  # Hz, both sensors


def _simulate(reset: GyroDriftReset | None, duration: float = 900.0, seed: int = 7):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / RATE)
    truth = 0.7 + 0.785 * np.sin(0.3925 * t)  # the vehicle is turning (Table VI x4)
    gyro = truth - 0.5 + DRIFT * t + rng.normal(0, math.radians(0.01), t.size)  # misaligned
    kvh = np.round(np.degrees(truth + rng.normal(0, KVH_SIGMA, t.size)), 1)
    kvh = np.radians(kvh % 360.0)
    corrected = np.full(t.size, np.nan)
    g0 = None
    for i in range(t.size):
        if reset is not None:
            reset.add_reference(t[i], kvh[i], gyro[i])
            if reset.aligned:
                corrected[i] = reset.correct(t[i], gyro[i])
        else:  # no reset: aligned once at the first sample only
            g0 = kvh[0] - gyro[0] if g0 is None else g0
            corrected[i] = gyro[i] + g0
    err = (corrected - truth + math.pi) % (2 * math.pi) - math.pi
    return t, err, corrected - gyro


def test_heading_error_bounded_by_interval() -> None:
    interval, window, blend = 60.0, 10.0, 10.0
    r = GyroDriftReset(interval, window, blend, min_samples=20)
    t, err, _ = _simulate(r)
    assert r.resets >= 14
    n = window * RATE
    bound = DRIFT * (interval + window) + 4 * KVH_SIGMA / math.sqrt(n) + math.radians(0.05)
    assert np.nanmax(np.abs(err)) < bound
    assert np.nanmax(np.abs(err[t > 300])) > DRIFT * interval / 2  # the drift really is there


def test_without_reset_the_error_grows() -> None:
    _, err, _ = _simulate(None)
    assert abs(err[-1]) > math.radians(10)  # 15 min at 1 deg/min, minus the KVH noise


def test_no_step_handed_to_the_controller() -> None:
    interval, window, blend = 60.0, 10.0, 10.0
    r = GyroDriftReset(interval, window, blend)
    _, _, offset = _simulate(r)
    steps = np.abs(np.diff(offset[~np.isnan(offset)]))
    # a reset by assignment would jump by the accumulated drift, ~1 deg; the slew spreads it
    largest_correction = DRIFT * (interval + window) + math.radians(0.2)
    assert steps.max() <= largest_correction / blend / RATE + 1e-12
    assert steps.max() < math.radians(0.01)


def test_fixed_baseline_reference() -> None:
    r = GyroDriftReset(30.0, 5.0, 5.0, min_samples=10)
    baseline = 1.2
    t = np.arange(0.0, 600.0, 1.0 / RATE)
    worst = 0.0
    for tk in t:
        gyro = 3.0 + DRIFT * tk  # vehicle held at the baseline heading, gyro drifting
        r.add_reference(tk, baseline, gyro)
        if r.aligned:
            worst = max(worst, abs(r.correct(tk, gyro) - baseline))
    assert worst <= DRIFT * (30.0 + 5.0) + 1e-9


def test_offset_takes_the_short_way_round() -> None:
    r = GyroDriftReset(10.0, 1.0, 2.0, min_samples=1)
    r.add_reference(0.0, math.radians(179.0), 0.0)
    assert r.offset(0.0) == pytest.approx(math.radians(179.0))
    for k in range(1, 11):
        r.add_reference(float(k), math.radians(-179.0), 0.0)
    # -179 deg is +2 deg from +179 deg: the offset moves up by 2 deg, not down by 358
    assert r.offset(12.0) == pytest.approx(math.radians(181.0))
    assert r.offset(11.0) == pytest.approx(math.radians(180.0))
