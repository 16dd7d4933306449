"""Velocity estimates on simulated data at Table V precisions and rates vs finite differences.

Each DOF follows its Table VI reference trajectory; fixes arrive at the sensor's rate with the
sensor's precision as Gaussian noise; the control loop samples the estimate at 100 Hz. The
finite-difference baseline differences consecutive fixes and holds the value until the next fix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovd.estimation import DepthFilter, KalmanVelocity

TICK_HZ = 100.0


def _scenario(amplitude, omega, rate, sigma, offset=0.0, outliers=0.0, seed=11, duration=200.0):
    rng = np.random.default_rng(seed)
    tf = np.arange(0.0, duration, 1.0 / rate)
    z = offset + amplitude * np.cos(omega * tf) + rng.normal(0.0, sigma, tf.size)
    bad = rng.random(tf.size) < outliers
    z[bad] += rng.choice([-1, 1], bad.sum()) * rng.uniform(0.2, 0.5, bad.sum())
    ticks = np.arange(10.0, duration - 1.0, 1.0 / TICK_HZ)
    x_true = offset + amplitude * np.cos(omega * ticks)
    v_true = -amplitude * omega * np.sin(omega * ticks)
    return tf, z, bad, ticks, x_true, v_true


def _finite_difference(tf, z, ticks):
    fd = np.diff(z) / np.diff(tf)
    idx = np.searchsorted(tf, ticks, side="right") - 1  # latest fix at or before the tick
    return fd[np.clip(idx - 1, 0, fd.size - 1)]


def _run_kf(kf, tf, z, ticks, depth_filter=None, compensate=True):
    x_est, v_est = np.empty(ticks.size), np.empty(ticks.size)
    j = 0
    for i, tk in enumerate(ticks):
        while j < tf.size and tf[j] <= tk:
            if depth_filter is None:
                kf.update(tf[j], z[j])
            else:
                f = depth_filter.update(tf[j], z[j])
                kf.update(tf[j] - (depth_filter.lag_s if compensate else 0.0), f)
            j += 1
        x_est[i], v_est[i] = kf.predict(tk)
    return x_est, v_est


def _rms(e) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


@pytest.mark.parametrize(
    ("dof", "amplitude", "omega", "rate", "sigma"),
    [
        ("x1 SHARPS", 0.5, 0.3925, 10.0, 0.005),
        ("x2 SHARPS", 0.25, 0.3925, 10.0, 0.005),
        ("x4 LN-200", 0.785, 0.3925, 20.0, math.radians(0.01)),
    ],
)
def test_kalman_clearly_beats_finite_differences(dof, amplitude, omega, rate, sigma) -> None:
    tf, z, _, ticks, _, v_true = _scenario(amplitude, omega, rate, sigma)
    _, v_kf = _run_kf(KalmanVelocity(1e-3, sigma), tf, z, ticks)
    e_kf = _rms(v_kf - v_true)
    e_fd = _rms(_finite_difference(tf, z, ticks) - v_true)
    assert e_kf < 0.4 * e_fd, (dof, e_kf, e_fd)


def test_depth_velocity_and_lag_compensation() -> None:
    """Depth: the Kalman filter on raw depth vs finite differences of raw and of Butterworth
    depth; the Butterworth position, lag-compensated as the Estimator does, vs as it comes."""
    sigma = 0.007  # Paroscientific 10 ppm of 700 m (Table V), at 8 Hz
    tf, z, _, ticks, x_true, v_true = _scenario(0.2, 0.524, 8.0, sigma, offset=5.0)
    x_kf, v_kf = _run_kf(KalmanVelocity(1e-3, sigma), tf, z, ticks)
    filtered = np.array(_filtered(tf, z))
    e_fd_raw = _rms(_finite_difference(tf, z, ticks) - v_true)
    e_fd_filt = _rms(_finite_difference(tf, filtered, ticks) - v_true)
    assert _rms(v_kf - v_true) < 0.4 * e_fd_raw
    assert _rms(v_kf - v_true) < 0.7 * e_fd_filt
    # a filter fed with the lagging Butterworth output, even re-stamped, does worse
    df = DepthFilter(1.0, 8.0)
    _, v_bw = _run_kf(KalmanVelocity(1e-3, sigma), tf, z, ticks, df)
    assert _rms(v_kf - v_true) < 0.9 * _rms(v_bw - v_true)
    # the Butterworth depth as it comes lags by ~0.21 s; advanced by the velocity it does not
    idx = np.searchsorted(tf, ticks, side="right") - 1
    lag = DepthFilter(1.0, 8.0).lag_s
    x_bw_raw = filtered[idx]
    x_bw_comp = filtered[idx] + v_kf * (lag + ticks - tf[idx])
    assert _rms(x_bw_comp - x_true) < 0.4 * _rms(x_bw_raw - x_true)
    assert _rms(x_kf - x_true) < 0.4 * _rms(x_bw_raw - x_true)


def _filtered(tf, z):
    df = DepthFilter(1.0, 8.0)
    return [df.update(t, v) for t, v in zip(tf, z, strict=True)]


def test_acoustic_outliers_gated() -> None:
    sigma = 0.005
    tf, z, bad, ticks, x_true, v_true = _scenario(0.5, 0.3925, 10.0, sigma, outliers=0.05)
    kf = KalmanVelocity(1e-3, sigma, gate_sigma=5.0)
    x_kf, v_kf = _run_kf(kf, tf, z, ticks)
    assert bad.sum() > 50
    assert kf.rejected >= 0.9 * bad.sum()
    assert kf.restarts == 0
    _, clean, _, _, _, _ = _scenario(0.5, 0.3925, 10.0, sigma)
    assert _rms(v_kf - v_true) < 0.4 * _rms(_finite_difference(tf, clean, ticks) - v_true)
    assert _rms(x_kf - x_true) < 0.005


def test_restart_after_a_real_jump() -> None:
    kf = KalmanVelocity(1e-3, 0.005, gate_sigma=5.0, max_rejects=5)
    for k in range(50):
        kf.update(k * 0.1, 0.0)
    results = [kf.update(5.0 + k * 0.1, 2.0) for k in range(8)]
    assert results[:5] == [False] * 5
    assert kf.restarts == 1 and all(results[5:])
    assert kf.predict(5.8)[0] == pytest.approx(2.0, abs=1e-3)


def test_refuses_nan_and_out_of_order() -> None:
    kf = KalmanVelocity(1e-3, 0.005)
    assert kf.update(1.0, 0.5)
    assert not kf.update(1.1, math.nan)
    assert not kf.update(0.9, 0.5)
    assert kf.rejected == 2


def test_prediction_covariance_matches_matrix_form() -> None:
    kf = KalmanVelocity(0.3, 0.01)
    kf.update(0.0, 1.0)
    kf.update(0.1, 1.02)
    kf.update(0.25, 1.05)
    P = np.array(kf.covariance)
    dt, q = 0.37, kf.q
    F = np.array([[1, dt, dt * dt / 2], [0, 1, dt], [0, 0, 1]])
    Q = q * np.array(
        [
            [dt**5 / 20, dt**4 / 8, dt**3 / 6],
            [dt**4 / 8, dt**3 / 3, dt**2 / 2],
            [dt**3 / 6, dt**2 / 2, dt],
        ]
    )
    x = np.array([kf.p, kf.v, kf.a])
    kf._predict_to(kf.t + dt)
    np.testing.assert_allclose(np.array(kf.covariance), F @ P @ F.T + Q, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([kf.p, kf.v, kf.a], F @ x, rtol=1e-12)


# ---- the suspect rule: a run the physics proves unreachable is not adopted -------------------

A_MAX = 1.88  # [m/s²] the JHUROV's x1/x2 bound (motion.py, from config/jhurov.toml)


def _at_rest(n: int = 50, rate: float = 10.0, seed: int = 3) -> KalmanVelocity:
    kf = KalmanVelocity(1e-3, 0.005, gate_sigma=5.0, max_rejects=5, accel_max=A_MAX, unit="m")
    rng = np.random.default_rng(seed)
    for k in range(n):
        assert kf.update(k / rate, rng.normal(0.0, 0.005))
    return kf


def test_unreachable_run_makes_the_filter_suspect_and_is_not_adopted() -> None:
    kf = _at_rest()  # at rest at 0 until t = 4.9 s
    got = [kf.update(5.0 + k * 0.1, 0.8) for k in range(7)]  # multipath: +0.8 m for 0.7 s
    assert got == [False] * 7
    assert kf.suspect and kf.episodes == 1 and kf.restarts == 0
    assert kf.suspect_since == pytest.approx(5.0)
    assert kf.suspect_reason.startswith("5 fixes in a row unreachable, +0.7")
    assert kf.suspect_reason.endswith(" m off the track")
    assert abs(kf.predict(5.6)[0]) < 0.05  # the belief stayed on the track
    assert kf.update(5.7, 0.001)  # the jump is over: consistent with the track again
    assert not kf.suspect and kf.restarts == 0


def test_true_relocation_is_adopted_once_reachable() -> None:
    """A jump that stays (the vehicle was moved) is adopted when the reachable set from the
    trusted state, ½ a_max Δt² plus the state's uncertainty, has grown to it: after
    √(2 · 0.8 / 1.88) = 0.92 s at the latest, not before the bound without the uncertainty."""
    kf = _at_rest()
    t_last = 4.9
    adopted = None
    for k in range(30):
        t = 5.0 + k * 0.1
        if kf.update(t, 0.8) and adopted is None:
            adopted = t
    assert adopted is not None
    assert 0.6 <= adopted - t_last <= math.sqrt(2 * 0.8 / A_MAX) + 0.1 + 1e-9
    assert kf.restarts == 1 and kf.episodes == 1 and not kf.suspect
    assert kf.predict(8.0)[0] == pytest.approx(0.8, abs=0.01)


def test_scattered_outliers_are_never_adopted() -> None:
    """Outliers that do not describe one motion (alternating ±0.5 m for 1.2 s) never restart
    the filter, although the reachable set grows past them within 0.7 s."""
    kf = _at_rest()
    for k in range(12):
        assert not kf.update(5.0 + k * 0.1, 0.5 * (-1) ** k)
    assert kf.suspect and kf.restarts == 0
    assert abs(kf.predict(6.1)[0]) < 0.05
    assert kf.update(6.2, 0.0) and not kf.suspect and kf.restarts == 0


def test_a_single_outlier_is_only_refused() -> None:
    kf = _at_rest()
    assert not kf.update(5.0, 0.8)
    assert kf.update(5.1, 0.0)
    assert kf.rejected == 1 and not kf.suspect and kf.episodes == 0


def test_a_small_jump_is_never_adopted_before_the_filter_is_suspect() -> None:
    """0.2 m is reachable at full thrust in 0.46 s, before the fifth refused fix: the run is
    still refused until the filter is suspect (reported), and adopted only after."""
    kf = _at_rest()
    got = [kf.update(5.0 + k * 0.1, 0.2) for k in range(8)]
    assert got[:5] == [False] * 5
    assert kf.episodes == 1 and kf.restarts == 1 and any(got[5:])
    assert kf.relocation[1] == pytest.approx(0.2, abs=0.02)
