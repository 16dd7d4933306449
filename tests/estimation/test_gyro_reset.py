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


# ---- the drift bound: a compass beyond it is suspect, its correction refused -----------------

D_MAX = math.radians(1.0) / 60.0  # [rad/s] the default bound, estimation.gyro_reset
SIGMA = math.radians(1.0)  # the KVH's heading noise, Table V


def _bounded(offset_deg: float, start: float, duration: float, seed: int = 9, end: float = 200.0):
    """A gyro drifting at 0.5 deg/min (the bench's), a KVH at 1 deg that reads + offset_deg
    from ``start`` for ``duration`` s; the vehicle turning. Per sample: (t, suspect, offset)."""
    r = GyroDriftReset(60.0, 10.0, 10.0, 20, drift_rate_max=D_MAX, ref_sigma=SIGMA)
    rng = np.random.default_rng(seed)
    rows = []
    for tk in np.arange(0.0, end, 1.0 / RATE):
        truth = 0.7 + 0.5 * math.sin(0.3 * tk)
        gyro = truth - 0.4 + math.radians(0.5) / 60.0 * tk + rng.normal(0, math.radians(0.01))
        kvh = truth + rng.normal(0, SIGMA)
        if start <= tk < start + duration:
            kvh += math.radians(offset_deg)
        r.add_reference(tk, kvh, gyro)
        rows.append((tk, r.suspect, r.offset(tk), r.correct(tk, gyro) - truth))
    return r, rows


@pytest.mark.parametrize("offset_deg", [30.0, 180.0, -5.0])
def test_compass_offset_is_suspect_at_once_and_its_reset_refused(offset_deg) -> None:
    r, rows = _bounded(offset_deg, start=30.0, duration=math.inf, end=140.0)
    first = next(t for t, s, _, _ in rows if s)
    assert 30.0 <= first < 31.0  # within a second (the short mean), never before
    assert r.refused >= 1 and r.resets == 1  # the resets at ~61 s and ~121 s: refused
    assert "beyond" in r.suspect_reason
    # the heading is the gyro's: its error grows at the true drift only, no re-pointing
    err = max(abs(e) for t, _, _, e in rows if t > 1.0)
    assert err < math.radians(0.5) * 140.0 / 60.0 + 5 * SIGMA / math.sqrt(20)


def test_no_false_alarm_at_the_drift_bound() -> None:
    """Fifteen minutes, a drift equal to the bound, the KVH's full noise: never suspect."""
    r = GyroDriftReset(60.0, 10.0, 10.0, 20, drift_rate_max=D_MAX, ref_sigma=SIGMA)
    rng = np.random.default_rng(4)
    for tk in np.arange(0.0, 900.0, 1.0 / RATE):
        truth = 0.7 + 0.785 * math.sin(0.3925 * tk)
        r.add_reference(tk, truth + rng.normal(0, SIGMA), truth + D_MAX * tk)
        assert not r.suspect, (tk, r.suspect_reason)
    assert r.resets >= 14 and r.refused == 0


def test_compass_consistent_again_after_the_offset_ends() -> None:
    r, rows = _bounded(30.0, start=30.0, duration=20.0, end=200.0)
    assert any(s for t, s, _, _ in rows if 30.0 <= t < 50.0)
    assert not any(s for t, s, _, _ in rows if t > 61.0)  # the window forgot the offset
    assert r.refused == 0 and r.resets >= 3  # the reset at ~61 s found it consistent again
    assert abs(r.last_correction) < math.radians(1.0)  # drift only


def test_a_persistent_small_offset_is_accepted_once_the_drift_could_explain_it() -> None:
    """4 deg from 30 s: beyond the bound at the reset at 61 s (refused), within it at 121 s,
    d_max having had two minutes to add up; that reset corrects by all of it (4 deg less the
    gyro's true drift since the alignment, 1 deg) and says so in ``last_correction``."""
    r, rows = _bounded(4.0, start=30.0, duration=math.inf, end=135.0)
    assert any(s for t, s, _, _ in rows if t < 61.0)
    assert r.refused == 1 and r.resets == 2
    assert not rows[-1][1]
    assert math.degrees(r.last_correction) == pytest.approx(3.0, abs=0.3)


def test_fixed_baseline_has_no_bound() -> None:
    r = GyroDriftReset(10.0, 1.0, 2.0, min_samples=1)  # drift_rate_max None: the baseline
    r.add_reference(0.0, 0.0, 0.0)
    for k in range(1, 12):
        r.add_reference(float(k), 1.0, 0.0)
    assert not r.suspect and r.refused == 0 and r.offset(20.0) == pytest.approx(1.0)
