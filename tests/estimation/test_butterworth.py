"""The §IV-A depth filter against scipy (coefficients, lfilter output, initial state, delay)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from rovd.estimation import Butterworth2, DepthFilter, butter2_lowpass


@pytest.mark.parametrize(("fc", "fs"), [(1.0, 8.0), (1.0, 100.0), (0.1, 10.0), (3.9, 8.0)])
def test_coefficients_match_scipy_butter(fc: float, fs: float) -> None:
    b, a = butter2_lowpass(fc, fs)
    b_ref, a_ref = signal.butter(2, fc, btype="low", fs=fs)
    np.testing.assert_allclose(b, b_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=0, atol=1e-12)


def test_output_matches_lfilter_from_zero_state() -> None:
    rng = np.random.default_rng(3)
    x = 50.0 + rng.normal(0.0, 0.007, 4000) + np.cumsum(rng.normal(0, 1e-3, 4000))
    b, a = signal.butter(2, 1.0, fs=8.0)
    ref = signal.lfilter(b, a, x)
    f = Butterworth2(1.0, 8.0)
    got = np.array([f.step(v) for v in x])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_reset_is_the_steady_state_of_lfilter_zi() -> None:
    rng = np.random.default_rng(4)
    x = 12.0 + rng.normal(0.0, 0.01, 500)
    b, a = signal.butter(2, 1.0, fs=8.0)
    ref, _ = signal.lfilter(b, a, x, zi=signal.lfilter_zi(b, a) * x[0])
    f = Butterworth2(1.0, 8.0)
    f.reset(x[0])
    got = np.array([f.step(v) for v in x])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_state_is_per_filter() -> None:
    f, g = Butterworth2(1.0, 8.0), Butterworth2(1.0, 8.0)
    for _ in range(10):
        f.step(1.0)
    assert g.step(1.0) == pytest.approx(f.b[0])  # g untouched by f


def test_group_delay_and_noise_gain_match_scipy() -> None:
    f = Butterworth2(1.0, 8.0)
    b, a = signal.butter(2, 1.0, fs=8.0)
    _, gd = signal.group_delay((b, a), w=[1e-6])
    assert f.group_delay_samples == pytest.approx(gd[0], abs=1e-6)
    h = signal.lfilter(b, a, np.r_[1.0, np.zeros(399)])
    assert f.noise_gain() == pytest.approx(float(np.sum(h**2)), rel=1e-12)


def test_cutoff_beyond_nyquist_refused() -> None:
    with pytest.raises(ValueError, match="Nyquist"):
        butter2_lowpass(4.0, 8.0)


def test_depth_filter_no_start_transient_and_lag() -> None:
    df = DepthFilter(1.0, 8.0)
    assert [df.update(k / 8, 30.0) for k in range(5)] == pytest.approx([30.0] * 5, abs=1e-12)
    # a slow ramp comes out late by the DC group delay
    df = DepthFilter(1.0, 8.0)
    rate = 0.05  # m/s
    t = np.arange(0, 30, 1 / 8)
    out = [df.update(tk, 10.0 + rate * tk) for tk in t]
    late = (10.0 + rate * t[-1] - out[-1]) / rate
    assert late == pytest.approx(df.lag_s, rel=1e-6)
    assert 0.2 < df.lag_s < 0.25


def test_depth_filter_restarts_after_gap() -> None:
    df = DepthFilter(1.0, 8.0, max_gap_s=1.0)
    for k in range(20):
        df.update(k / 8, 5.0)
    assert df.update(10.0, 7.0) == pytest.approx(7.0)  # restarted at rest on the new sample
