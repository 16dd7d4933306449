"""``rovd identify``: recovery of eq. (3) from simulated trials, noise bounds, bad logs, CLI."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rovd.analysis.identify import identify_dof, identify_logs
from rovd.analysis.segments import (
    IdentifyError,
    Segment,
    smooth_derivative,
    thrust_from_currents,
    velocity_from_positions,
)
from rovd.cli.app import main as rovd_main
from rovd.config import load_config
from rovd.config.locate import example
from rovd.control.allocation import Allocator
from rovd.control.model import PlantParams, rk4_step
from rovd.estimation.velocity import KalmanVelocity
from rovd.records.csvrow import columns

H = 0.01  # the daemon's 100 Hz tick
X1 = (266.3, 1173.4, 20.0, -1.96)  # Table III x1, with some linear drag to find
X4 = (98.04, 187.1, 0.0, 0.1197)  # Table III x4 as published (no linear drag)


def thrust_profile(t: np.ndarray, scale: float) -> np.ndarray:
    """Open-loop sinusoids and steps of several amplitudes and frequencies (§IV's trials)."""
    return scale * (
        np.sin(2 * np.pi * t / 16)
        + 0.4 * np.sin(2 * np.pi * t / 5.3 + 1.0)
        + 0.2 * np.sign(np.sin(2 * np.pi * t / 37))
    )


def smooth_profile(t: np.ndarray, scale: float) -> np.ndarray:
    """Sines only, up to 0.16 Hz: within the velocity estimator's bandwidth, as the vehicle
    config's identification profiles are."""
    return scale * (
        np.sin(2 * np.pi * 0.16 * t)
        + 0.5 * np.sin(2 * np.pi * 0.07 * t + 1.0)
        + 0.3 * np.sin(2 * np.pi * 0.11 * t + 2.0)
    )


def simulate(
    psi, seconds: float, scale: float, profile=thrust_profile
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (5) by RK4 with τ held over each tick: t, position, velocity, thrust."""
    lp = PlantParams(*psi).lumped()
    t = np.arange(0.0, seconds, H)
    tau = profile(t, scale)
    x = np.zeros_like(t)
    v = np.zeros_like(t)
    for k in range(t.size - 1):
        x[k + 1], v[k + 1] = rk4_step(lp, x[k], v[k], tau[k], H)
    return t, x, v, tau


def rel_errors(result, psi) -> dict[str, float]:
    scale = max(abs(p) for p in psi[1:3])  # d_l = 0: judged against the drag's size
    out = {}
    for name, true in zip(("m", "d_q", "d_l", "b"), psi, strict=True):
        got = result["params"][name]["value"]
        out[name] = abs(got - true) / (abs(true) if true != 0 else scale)
    return out


@pytest.mark.parametrize(("dof", "psi", "scale"), [("x1", X1, 60.0), ("x4", X4, 30.0)])
def test_lsq_recovers_noiseless_parameters_to_1e6(dof, psi, scale):
    t, _, v, tau = simulate(psi, 90.0, scale)
    result = identify_dof([Segment(t, v, tau, "sim")], dof, "lsq")
    errs = rel_errors(result, psi)
    assert max(errs.values()) < 1e-6, errs
    assert result["e_holdout"] < 1e-8
    lu = result["lumped"]
    assert lu["alpha"]["value"] == pytest.approx(1.0 / psi[0], rel=1e-6)  # Table II
    assert lu["beta"]["value"] == pytest.approx(-psi[1] / psi[0], rel=1e-6)


def test_adaptive_identifier_converges_on_noiseless_data():
    t, _, v, tau = simulate(X1, 90.0, 60.0)
    result = identify_dof([Segment(t, v, tau, "sim")], "x1", "adaptive")
    errs = rel_errors(result, X1)
    # The gradient law converges asymptotically; 30 passes get within 0.1 %, the linear drag
    # (20 kg/s beside 1173 kg/m of quadratic drag, the slowest direction) within 1 %.
    assert max(errs["m"], errs["d_q"], errs["b"]) < 1e-3, errs
    assert errs["d_l"] < 1e-2, errs
    assert "ci95" not in result["params"]["m"]  # no statistical interval is claimed


def kalman_noise(t: np.ndarray, sigma: float, rate_hz: float, seed: int) -> np.ndarray:
    """What Table V's position noise alone puts on the daemon's velocity estimate: the
    estimator's own Kalman filter (config/jhurov.toml's tuning) fed with the noise only. The
    filter is linear, so its estimate of a noisy trajectory is its estimate of the clean one
    plus this; the clean part's lag is the estimator's, not the noise's."""
    rng = np.random.default_rng(seed)
    kf = KalmanVelocity(jerk_psd=0.001, meas_sigma=sigma)
    kf.reset(0.0, 0.0)
    out = np.zeros_like(t)
    next_fix = 0.0
    for k, tk in enumerate(t):
        while next_fix <= tk:
            kf.update(next_fix, float(rng.normal(0.0, sigma)))
            next_fix += 1.0 / rate_hz
        out[k] = kf.predict(tk)[1]
    return out


def test_table_v_noise_stays_within_the_reported_confidence_interval():
    """SHARPS noise (Table V: 5 mm at 10 Hz) on x1, through the estimator's Kalman filter.

    The bound: output-error least squares is unbiased for noise independent of the thrust, and
    its error is asymptotically normal with the covariance the fit reports (the Newey-West
    sandwich ``(JᵀJ)⁻¹ S (JᵀJ)⁻¹``, which accounts for the filter's correlated output; the
    plain ``σ²(JᵀJ)⁻¹`` would be ~10x too narrow at a ~1 s correlation time and 100 Hz). So each
    parameter must be within 3.5 σ of the truth (two-sided 99.95 %), and over three noise
    realisations the normalised errors z = (θ̂ − θ)/σ must have an RMS between 0.25 and 2: an
    interval far too wide or too narrow fails. So that the bound says something, σ itself must
    be small: with this filter's ~9 mm/s velocity noise and 120 s of data the fit reports about
    0.7 % on m and 3 % on d_q; we require below 2 % and 6 %.
    """
    t, _, v, tau = simulate(X1, 120.0, 60.0)
    z = []
    for seed in (3, 4, 5):
        noise = kalman_noise(t, 0.005, 10.0, seed=seed)
        assert 5e-3 < np.std(noise) < 1.5e-2  # the noise is there, at the level Table V gives
        result = identify_dof([Segment(t, v + noise, tau, "sim")], "x1", "lsq")
        for name, true in zip(("m", "d_q", "d_l", "b"), X1, strict=True):
            p = result["params"][name]
            assert abs(p["value"] - true) <= 3.5 * p["std"], (name, p, true)
            z.append((p["value"] - true) / p["std"])
        assert result["params"]["m"]["std"] < 0.02 * X1[0]
        assert result["params"]["d_q"]["std"] < 0.06 * X1[1]
        # The model's validation error is the noise's own size, not the model's.
        assert result["e_holdout"] < 1.5 * np.mean(np.abs(noise))
    assert 0.25 < math.sqrt(np.mean(np.square(z))) < 2.0, z


# ---- logs ------------------------------------------------------------------------------------


def write_log(path: Path, t, v, tau, dof="x1", en=None, sat=None, currents=None, x=None) -> Path:
    """A run log of one DOF; its position ``x`` (default: ``v`` integrated by the trapezoid)
    in ``{dof}_x``, every other position (the heading too) at 0."""
    if x is None:
        x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    cols = columns(5)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for k in range(len(t)):
            row = dict.fromkeys(cols, 0)
            row["t"], row["mode"] = f"{t[k]:.6f}", "active"
            row[f"{dof}_en"] = 1 if en is None else int(en[k])
            row[f"{dof}_v"], row[f"{dof}_tau"] = repr(float(v[k])), repr(float(tau[k]))
            row[f"{dof}_x"] = repr(float(x[k]))
            row[f"{dof}_sat"] = 0 if sat is None else int(sat[k])
            if currents is not None:
                for j in range(5):
                    row[f"i{j}"] = repr(float(currents[k, j]))
            w.writerow([row[c] for c in cols])
    return path


@pytest.fixture(scope="module")
def x1_trial():
    t, _, v, tau = simulate(X1, 90.0, 60.0)
    return t, v, tau


def test_run_log_to_overlay_in_one_command(tmp_path, x1_trial, capsys):
    t, v, tau = x1_trial
    log = write_log(tmp_path / "trial.csv", t, v, tau)
    frag = tmp_path / "x1.toml"
    # The logged velocity is exact here: fitted to it, the model is recovered to 1e-5.
    argv = ["identify", str(log), "--dof", "x1", "--velocity", "estimate", "--json"]
    assert rovd_main([*argv, "--out", str(frag)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dofs"]["x1"]["params"]["m"]["value"] == pytest.approx(X1[0], rel=1e-5)
    # The fragment overlays the vehicle config: x1 replaced, the other DOFs kept.
    cfg = load_config(example("jhurov.toml"), [frag])
    assert cfg.vehicle.model["x1"].psi == pytest.approx(X1, rel=1e-5, abs=1e-6)
    assert cfg.vehicle.model["x2"].m == 424.6


def test_thrust_from_currents_is_what_the_thrusters_deliver():
    alloc = Allocator(load_config(example("jhurov.toml")).thrusters)
    tau = np.array([[150.0, -20.0, 80.0, 10.0], [900.0, 0.0, 0.0, 0.0]])  # the 2nd saturates
    a = [alloc.allocate(x) for x in tau]
    log = {f"i{j}": np.array([x.currents[j] for x in a]) for j in range(alloc.n)}
    got = thrust_from_currents(log, alloc)
    assert got[0] == pytest.approx(tau[0])
    assert got[1] == pytest.approx(a[1].tau_delivered)
    assert got[1][0] < 900.0


def test_saturated_ticks_of_the_logged_force_are_left_out(tmp_path, x1_trial):
    t, v, tau = x1_trial
    sat = np.zeros(t.size, dtype=bool)
    sat[3000:3200] = True
    wrong = tau.copy()
    wrong[sat] *= 3.0  # what was asked, not what was delivered
    log = write_log(tmp_path / "sat.csv", t, v, wrong, sat=sat)
    r = identify_logs([log], ["x1"], velocity="estimate")["x1"]
    assert r["segments"] == 2
    assert r["params"]["m"]["value"] == pytest.approx(X1[0], rel=1e-5)


def bad(tmp_path, **kw) -> str:
    base = {"t": np.arange(0.0, 60.0, H)}
    base["v"] = 0.1 * np.sin(base["t"])
    base["tau"] = 30.0 * np.sin(base["t"] + 0.3) + 5 * np.sin(3 * base["t"])
    base.update(kw)
    log = write_log(
        tmp_path / "bad.csv",
        base["t"],
        base["v"],
        base["tau"],
        en=kw.get("en"),
        sat=kw.get("sat"),
        x=kw.get("x"),
    )
    with pytest.raises(IdentifyError) as e:
        identify_logs([log], ["x1"], velocity=kw.get("velocity", "positions"))
    return str(e.value)


def test_bad_logs_are_refused_naming_the_problem(tmp_path):
    n = round(60.0 / H)
    assert "too short" in bad(
        tmp_path,
        t=np.arange(0.0, 5.0, H),
        v=np.zeros(500) + 0.1 * np.sin(np.arange(500)),
        tau=np.sin(np.arange(500)),
    )
    v = 0.1 * np.sin(np.arange(n) * H)
    v[700] = math.nan
    assert "NaN" in bad(tmp_path, v=v, x=np.zeros(n), velocity="estimate")
    x = -0.1 * np.cos(np.arange(n) * H)
    x[700] = math.nan
    assert "NaN or inf in t, x1_x, x2_x, x4_x" in bad(tmp_path, x=x)
    assert "never moves" in bad(tmp_path, v=np.full(n, 1e-4))
    assert "thrust constant" in bad(tmp_path, tau=np.full(n, 12.0))
    assert "saturated throughout" in bad(tmp_path, sat=np.ones(n, dtype=bool))
    assert "never enabled" in bad(tmp_path, en=np.zeros(n, dtype=bool))
    tt = np.arange(n) * H
    prop = {"v": 0.1 * np.sin(tt), "tau": 100.0 * np.sin(tt)}
    assert "separates" in bad(tmp_path, **prop, x=-0.1 * np.cos(tt))


def test_nan_in_a_disabled_stretch_is_not_a_problem(tmp_path, x1_trial):
    t, v, tau = x1_trial
    en = np.ones(t.size, dtype=bool)
    en[:50] = False
    v = v.copy()
    v[10] = math.nan  # before the DOF was enabled: not used
    log = write_log(tmp_path / "ok.csv", t, v, tau, en=en, x=np.zeros(t.size))
    r = identify_logs([log], ["x1"], velocity="estimate")["x1"]
    assert r["params"]["d_q"]["value"] == pytest.approx(X1[1], rel=1e-4)


# ---- the velocity fitted to: zero-phase from the positions, or the daemon's causal estimate ---


def test_zero_phase_derivative_is_exact_for_cubics_and_does_not_lag():
    t = np.arange(0.0, 20.0, H) + 1e-4 * np.sin(np.arange(2000))  # jittered ticks
    x = 0.3 - 0.2 * t + 0.05 * t**2 - 0.002 * t**3
    v = smooth_derivative(t, x, 0.6)
    np.testing.assert_allclose(v, -0.2 + 0.1 * t - 0.006 * t**2, atol=1e-9)  # ends included
    # A 0.16 Hz sine (the shipped profiles' fastest): no phase lag, gain within 0.2 %.
    w = 2 * np.pi * 0.16
    v = smooth_derivative(t, np.sin(w * t), 0.6)
    inner = slice(100, -100)
    np.testing.assert_allclose(v[inner], w * np.cos(w * t[inner]), atol=2e-3 * w)


def test_body_velocity_from_world_positions_turns_with_the_heading():
    t = np.arange(0.0, 10.0, H)
    psi = 0.4 + 0.05 * t  # heading drifting past π would be unwrapped; here it turns slowly
    u, s = 0.2, -0.1  # constant body velocity while turning
    # World positions of that motion (integrated finely).
    c, sn = np.cos(psi), np.sin(psi)
    xd, yd = c * u - sn * s, sn * u + c * s
    x = np.concatenate([[0.0], np.cumsum(0.5 * (xd[1:] + xd[:-1]) * H)])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (yd[1:] + yd[:-1]) * H)])
    cols = {"x1_x": x, "x2_x": y, "x4_x": psi}
    np.testing.assert_allclose(velocity_from_positions(t, cols, "x1"), u, atol=1e-5)
    np.testing.assert_allclose(velocity_from_positions(t, cols, "x2"), s, atol=1e-5)
    wrapped = (psi + np.pi) % (2 * np.pi) - np.pi
    r = velocity_from_positions(t, {"x4_x": wrapped + 3.0 * t}, "x4")  # wraps many times
    np.testing.assert_allclose(r, 3.05, atol=1e-6)


def lagging_estimate(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the daemon logs of a motion: the estimator's Kalman filter (config/jhurov.toml's
    tuning) fed with the exact position at the SHARPS's 10 Hz, predicted to every 100 Hz
    tick. Causal: its velocity lags and flattens the peaks."""
    kf = KalmanVelocity(jerk_psd=0.001, meas_sigma=0.005)
    kf.reset(0.0, float(x[0]))
    xs, vs = np.zeros_like(t), np.zeros_like(t)
    next_fix = 0.0
    for k, tk in enumerate(t):
        while next_fix <= tk + 1e-12:
            kf.update(next_fix, float(np.interp(next_fix, t, x)))
            next_fix += 0.1
        xs[k], vs[k] = kf.predict(tk)[:2]
    return xs, vs


def test_positions_remove_the_drag_bias_of_a_lagging_velocity_estimate(tmp_path):
    """The class of the bias the bench showed (d_q 15-30 % low): fitted to the daemon's causal
    velocity estimate, whose lag flattens the peaks where v|v| lives, the drag comes out low;
    fitted to the zero-phase derivative of the logged positions it does not. Noiseless, so the
    only error is the estimator's distortion: the Kalman position itself is off by about
    0.025 s² times the acceleration (constant-acceleration model, slow jerk), which the
    derivative cannot undo; it costs m and d_q up to ~5 % here (the bench: 0-6 %), against
    30 % of d_q from the estimate."""
    t, x, _, tau = simulate(X1, 120.0, 30.0, smooth_profile)
    xs, vs = lagging_estimate(t, x)
    log = write_log(tmp_path / "lag.csv", t, vs, tau, x=xs)
    lagged = identify_logs([log], ["x1"], velocity="estimate")["x1"]["params"]
    fixed = identify_logs([log], ["x1"])["x1"]["params"]
    assert lagged["d_q"]["value"] < 0.8 * X1[1]  # what there was to fix
    for name, true in zip(("m", "d_q"), X1[:2], strict=True):
        assert fixed[name]["value"] == pytest.approx(true, rel=0.06), name
