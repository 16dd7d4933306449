"""The simulator: integration accuracy, ZOH, limits, batching, and the §III-G defaults."""

import json

import numpy as np
import pytest

from rovd.analysis.sim import simulate
from rovd.cli import main
from rovd.control.controllers import Law, TrackingController
from rovd.control.model import PlantParams
from rovd.control.trajectory import Sinusoid

PSI = np.array([266.3, 1173.4, 0.0, -1.96])
PLANT = PlantParams.from_psi(PSI)
REF = Sinusoid(0.5, 0.3925)


def ctl(law=Law.ANL, **kw):
    return TrackingController(int(law), 500.0, 200.0, (5000, 1e5, 0, 0.1), 1.0, PSI, **kw)


def test_plant_integration_error_against_a_much_finer_step():
    coarse = simulate(PLANT, ctl(), REF, duration=40.0, rate_hz=100.0, substeps=1)
    fine = simulate(PLANT, ctl(), REF, duration=40.0, rate_hz=100.0, substeps=256)
    err_x = np.abs(coarse.series["x_p"] - fine.series["x_p"]).max()
    err_v = np.abs(coarse.series["v_p"] - fine.series["v_p"]).max()
    assert err_x < 1e-7 and err_v < 1e-7  # against 0.5 m amplitude
    # ...and the error is really the integrator's: a cruder step shows it growing.
    crude = simulate(PLANT, ctl(), REF, duration=40.0, rate_hz=10.0, substeps=1)
    crude_fine = simulate(PLANT, ctl(), REF, duration=40.0, rate_hz=10.0, substeps=256)
    assert np.abs(crude.series["x_p"] - crude_fine.series["x_p"]).max() > 10 * err_x


def test_force_is_held_between_ticks():
    res = simulate(PLANT, ctl(Law.PD), REF, duration=1.0, rate_hz=10.0)
    assert res.series["tau"].shape == (10,)
    # PD from rest at the origin with x_d(0) = 0.5: the first held force is kp*0.5.
    assert res.series["tau"][0] == pytest.approx(250.0)


def test_tau_limit_clips_and_is_reported():
    res = simulate(PLANT, ctl(Law.NL), REF, duration=20.0, rate_hz=100.0, tau_limit=100.0)
    assert np.abs(res.series["tau"]).max() <= 100.0
    assert 0.0 < res.saturated_fraction < 1.0


def test_batch_equals_separate_runs():
    laws = np.array([int(Law.PD), int(Law.NL), int(Law.EANL)])[:, None]
    batch = TrackingController(laws, 500.0, 200.0, (5000, 1e5, 0, 0.1), 1.0, PSI)
    rb = simulate(PLANT, batch, REF, duration=20.0, rate_hz=100.0, record=False)
    for i, law in enumerate((Law.PD, Law.NL, Law.EANL)):
        r = simulate(PLANT, ctl(law), REF, duration=20.0, rate_hz=100.0, record=False)
        assert rb.x_err[i, 0] == pytest.approx(float(r.x_err), rel=1e-12)
        assert rb.v_err[i, 0] == pytest.approx(float(r.v_err), rel=1e-12)


def test_rovd_sim_defaults_reproduce_section_iii_g(capsys):
    assert main(["sim", "--json"]) == 0
    rows = {r["controller"]: r for r in json.loads(capsys.readouterr().out)}
    assert list(rows) == ["PD", "EL", "NL", "AEL", "ANL", "εANL"]
    assert all(r["dof"] == "x1" for r in rows.values())
    x = {k: r["x_err"] for k, r in rows.items()}
    # EL and NL: only the start-up transient remains in the mean; PD stays bounded but larger.
    assert x["EL"] < 0.2 * x["PD"] and x["NL"] < 0.2 * x["PD"]
    assert x["PD"] < 0.5  # bounded
    # εANL is the best adaptive controller (Figs. 4-6, 10).
    assert x["εANL"] < x["ANL"] < x["AEL"]
    assert rows["εANL"]["v_err"] < min(rows["ANL"]["v_err"], rows["AEL"]["v_err"])
    assert rows["NL"]["psi_final"] == [266.3, 1173.4, 0.0, -1.96]
    m_hat = rows["εANL"]["psi_final"][0]
    assert m_hat == pytest.approx(266.3, rel=0.05)  # Fig. 9: the mass estimate converges


def test_rovd_sim_writes_csv_and_figures(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["sim", "--controller", "NL,ANL", "--duration", "8", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {
        "sim_x1_NL.csv",
        "sim_x1_ANL.csv",
        "tracking_x1_NL.png",
        "estimates_x1_ANL.png",
        "errors_x1.png",
        "summary.json",
    } <= names
    data = np.genfromtxt(out / "sim_x1_NL.csv", delimiter=",", names=True)
    assert len(data) == 800
    assert data["x_d"][0] == pytest.approx(0.5)
    table = capsys.readouterr().out
    assert "X_err" in table and "ANL" in table


@pytest.mark.parametrize(
    "args",
    [
        ["--dof", "x7"],
        ["--controller", "PID"],
        ["--duration", "-1"],
        ["--config", "/nonexistent.toml"],
    ],
)
def test_rovd_sim_bad_arguments_exit_2_with_a_message(args, capsys):
    assert main(["sim", *args]) == 2
    assert "rovd sim:" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["sinusoids", "hold"])
def test_one_vehicle_float_loop_agrees_with_the_vectorized_loop(kind):
    """A controller of shape (4,) runs the plain-float loop; the same one as a batch of one,
    shape (1, 4), the vectorized loop: the same closed loop, bit for bit (one written law)."""
    from rovd.control.trajectory import Hold

    rng = np.random.default_rng(11)
    model = PSI * rng.uniform(0.5, 2.0, (4, 4))
    model[:, 0] = np.abs(model[:, 0]) + 1.0
    plant = PlantParams.from_psi(model * rng.uniform(0.8, 1.2, (4, 4)))
    law = np.array([Law.EANL, Law.AEL, Law.NL, Law.PD])
    kp, kd = rng.uniform(100, 600, 4), rng.uniform(50, 300, 4)
    gamma = np.array([(5000, 1e5, 0, 0.1)] * 4) * rng.uniform(0.5, 2, (4, 4))
    lo, hi = model * 0.5 - 5, model * 1.5 + 5
    if kind == "sinusoids":
        ref = Sinusoid([0.5, 0.4, 0.3, 0.6], [0.3925, 0.5, 0.2, 0.3], [0.1, 0, 0.2, 0], 0.3)
    else:
        ref = Hold(np.array([2.0, -1.5, 1.0, 0.5]))

    def run(shape):
        c = TrackingController(
            law.reshape(shape),
            kp.reshape(shape),
            kd.reshape(shape),
            gamma.reshape(*shape, 4),
            1.0,
            model.reshape(*shape, 4),
            model.reshape(*shape, 4),
            lo.reshape(*shape, 4),
            hi.reshape(*shape, 4),
        )
        r = simulate(
            plant,
            c,
            ref,
            duration=20.0,
            rate_hz=100.0,
            substeps=2,
            tau_limit=np.array([150.0, 150.0, 150.0, 40.0]),
            record=True,
        )
        return r, c

    (a, ca), (b, cb) = run((4,)), run((1, 4))
    assert a.saturated_fraction.max() > 0  # the limit is exercised
    for name in ("x_err", "v_err", "psi_final", "saturated_fraction"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name)[0], err_msg=name)
    for name, s in a.series.items():
        np.testing.assert_array_equal(s, b.series[name][:, 0], err_msg=name)
    np.testing.assert_array_equal(ca.psi, cb.psi[0])
