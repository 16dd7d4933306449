"""The closed-loop claims of §III, checked on simulated runs with an exact plant model."""

import numpy as np
import pytest

from rovd.analysis.sim import simulate
from rovd.control.controllers import Law, TrackingController
from rovd.control.model import PlantParams
from rovd.control.trajectory import Sinusoid

PSI = np.array([266.3, 1173.4, 0.0, -1.96])  # Table III, x1
PLANT = PlantParams.from_psi(PSI)
REF = Sinusoid(0.5, 0.3925)  # Table IV; the vehicle starts at rest at 0: Δx(0) = 0.5 m
KP, KD = 500.0, 200.0
GAMMA_IV = np.array([5000.0, 1e5, 0.0, 0.1])  # Table IV
GAMMA_IX = np.array([5000.0, 1e5, 0.0, 10.0])  # Table IX: the εANL gains of §V-B


def run(laws, duration, rate_hz=100.0, gamma=GAMMA_IV, eps=1.0):
    law = np.array([int(lw) for lw in laws])[:, None]
    ctl = TrackingController(law, KP, KD, gamma, eps, PSI)
    res = simulate(PLANT, ctl, REF, duration=duration, rate_hz=rate_hz, x0=0.0)
    s = res.series
    return res, (s["x_d"] - s["x_p"])[:, :, 0], (s["v_d"] - s["v_p"])[:, :, 0]


def tail(a, seconds, rate_hz=100.0):
    return np.abs(a[-int(seconds * rate_hz) :]).max(axis=0)


def test_el_and_nl_drive_position_and_velocity_error_to_zero():
    _, dx, dv = run([Law.EL, Law.NL], 60.0, rate_hz=1000.0)
    assert np.abs(dx[0]).min() == pytest.approx(0.5)
    # Eq. (12) / (14): both errors vanish; what remains is the zero-order hold's O(dt) residue.
    assert np.all(tail(dx, 10, 1000) < 1e-4)
    assert np.all(tail(dv, 10, 1000) < 1e-4)


def test_el_nl_residual_is_the_zero_order_hold_and_shrinks_with_dt():
    _, dx100, _ = run([Law.EL, Law.NL], 40.0, rate_hz=100.0)
    _, dx1k, _ = run([Law.EL, Law.NL], 40.0, rate_hz=1000.0)
    ratio = tail(dx100, 10, 100) / tail(dx1k, 10, 1000)
    assert np.all((ratio > 5) & (ratio < 20))  # first order in dt


def test_pd_error_stays_bounded_but_does_not_vanish():
    _, dx, dv = run([Law.PD], 200.0)
    late = tail(dx, 50)[0]
    assert 0.02 < late < 0.5  # bounded, below the initial error, not zero (§III-A)
    assert tail(dv, 50)[0] > 0.01


@pytest.mark.parametrize("law", [Law.AEL, Law.ANL], ids=lambda lw: lw.name)
def test_adaptive_laws_drive_velocity_error_and_estimate_rates_to_zero(law):
    res, _, dv = run([law], 400.0, gamma=GAMMA_IX)
    early_dv = np.abs(dv[: 50 * 100]).max()
    assert tail(dv, 50)[0] < 0.05 * early_dv
    dpsi = np.abs(np.diff(res.series["psi"][:, 0, 0, :], axis=0)).max(axis=-1) * 100.0
    assert dpsi[-50 * 100 :].max() < 0.02 * dpsi[: 50 * 100].max()


def test_eanl_also_drives_position_error_to_zero_where_anl_does_not():
    res, dx, dv = run([Law.ANL, Law.EANL], 400.0, gamma=GAMMA_IX)
    anl, eanl = tail(dx, 50)
    assert eanl < 1e-3
    assert eanl < 0.1 * anl
    assert tail(dv, 50)[1] < 1e-3
    # With position in the update law the buoyancy estimate finds the true value (Fig. 9).
    assert res.psi_final[1, 0, 3] == pytest.approx(PSI[3], abs=0.05)


def lyapunov(res, law, gamma):
    """W of eqs. (16), (22), (28): ½kpΔx² + ½mΔv² (+ ½ΔΨᵀΓ⁻¹ΔΨ over the adapted entries)."""
    s = res.series
    dx = s["x_d"] - s["x_p"]
    dv = s["v_d"] - s["v_p"]
    w = 0.5 * KP * dx**2 + 0.5 * PSI[0] * dv**2
    if law is not Law.NL:
        on = gamma > 0  # γ = 0 holds that estimate at its (here exact) initial value
        dpsi = s["psi"][:, on] - PSI[on]
        w = w + 0.5 * np.sum(dpsi**2 / gamma[on], axis=-1)
    return w


@pytest.mark.parametrize("law", [Law.NL, Law.AEL, Law.ANL], ids=lambda lw: lw.name)
def test_lyapunov_function_does_not_increase(law):
    gamma = GAMMA_IV.copy()
    psi0 = PSI * np.array([0.0, 0.0, 1.0, 0.0])  # d_l is not adapted (γ3 = 0): start it exact
    ctl = TrackingController(int(law), KP, KD, gamma, 0.0, PSI, psi0)
    res = simulate(PLANT, ctl, REF, duration=60.0, rate_hz=1000.0, x0=0.0)
    w = lyapunov(res, law, gamma)
    dw = np.diff(w)
    assert w[-1] < 0.9 * w[0]  # it does decrease, not only stay put
    # Continuous time: dW/dt <= 0 (eqs. 17, 24, 30). Sampled with a zero-order hold at 1 kHz the
    # increments may exceed zero only by the discretization residue, far below W itself.
    assert dw.max() < 1e-7 * w[0]


def test_eanl_with_zero_eps_equals_anl_exactly():
    a = simulate(
        PLANT,
        TrackingController(int(Law.ANL), KP, KD, GAMMA_IV, 0.0, PSI),
        REF,
        duration=30.0,
        rate_hz=100.0,
    )
    b = simulate(
        PLANT,
        TrackingController(int(Law.EANL), KP, KD, GAMMA_IV, 0.0, PSI),
        REF,
        duration=30.0,
        rate_hz=100.0,
    )
    for key in ("x_p", "v_p", "tau", "psi"):
        assert np.array_equal(a.series[key], b.series[key])
    c = simulate(
        PLANT,
        TrackingController(int(Law.EANL), KP, KD, GAMMA_IV, 1.0, PSI),
        REF,
        duration=30.0,
        rate_hz=100.0,
    )
    assert not np.array_equal(a.series["psi"], c.series["psi"])
