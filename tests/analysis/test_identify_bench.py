"""The bench check of ``rovd identify`` on one DOF: trial log -> model -> NL as good as truth."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
from rovd.hil.cli import main as hil_main
from rovd.hil.config import load_hil_config
from rovd.hil.identify_bench import _physical, _with, daemon_trial
from rovd.hil.plant import plant_from_config

from rovd import DOFS
from rovd.analysis.logread import read_log
from rovd.cli.app import main as rovd_main
from rovd.config import load_config


def test_heading_model_from_a_bench_trial_tracks_like_the_truth(tmp_path, capsys):
    argv = ["--dofs", "x4", "--out", str(tmp_path), "--nl-duration", "20", "--json"]
    code = hil_main(["experiment", "identify", *argv])  # rov-hil experiment identify
    report = json.loads(capsys.readouterr().out)
    r = report["dofs"]["x4"]
    assert code == 0 and report["pass"], r
    # Heading is measured to 0.01 deg (Table V): mass and quadratic drag within a few per cent.
    assert abs(r["relative_error"]["m"]) < 0.05
    assert abs(r["relative_error"]["d_q"]) < 0.05
    assert r["nl_ratio"]["x_err"] <= 1.25
    assert (tmp_path / "identified.toml").read_text().count("[vehicle.model.x4]") == 1
    assert (tmp_path / "trial_x4.csv").stat().st_size > 0


# ---- trials run by the daemon itself (identify-mode on, identify DOF --profile) ----------------


@pytest.fixture(scope="module")
def bench():
    bench, vehicle_path = load_hil_config("config/hil.toml")
    base = load_config(vehicle_path)
    lp = plant_from_config(bench, base).lp
    true = {
        d: dict(zip(("m", "d_q", "d_l", "b"), _physical(lp, i), strict=True))
        for i, d in enumerate(DOFS)
    }
    return bench, _with(base, {"vehicle": {"model": true}}), true, vehicle_path


def test_a_daemon_trial_then_rovd_identify_gives_the_bench_model(tmp_path, bench, capsys):
    """The two commands of a vehicle, on the lock-step bench: the daemon's tick runs the surge
    profile (commands through its own command path), then ``rovd identify`` on its run log.
    Bound (docs/IDENTIFICATION.md): the truth within 3.5 σ of the reported interval, and m and
    d_q within 5 % and 10 % (the bench gives 2.7 % and 1.5 %)."""
    hil, vehicle, true, vehicle_path = bench
    log = tmp_path / "surge.csv"
    r = daemon_trial(vehicle, hil, "x1", "surge", log)
    assert [x["ok"] for x in r["replies"]] == [True, True]
    assert r["events"][-1] == (logging.INFO, "identification x1 'surge' ended: done after 60.4 s")
    assert r["ended_t"] - r["started_t"] == pytest.approx(60.4, abs=0.011)
    frag = tmp_path / "x1.toml"
    argv = ["identify", str(log), "--dof", "x1", "--config", str(vehicle_path), "--json"]
    assert rovd_main([*argv, "--out", str(frag)]) == 0
    got = json.loads(capsys.readouterr().out)["dofs"]["x1"]["params"]
    for name in ("m", "d_q", "b"):
        p = got[name]
        assert abs(p["value"] - true["x1"][name]) <= 3.5 * p["std"], (name, p)
    assert got["m"]["value"] == pytest.approx(true["x1"]["m"], rel=0.05)
    assert got["d_q"]["value"] == pytest.approx(true["x1"]["d_q"], rel=0.10)
    assert load_config(vehicle_path, [frag]).vehicle.model["x1"].m == got["m"]["value"]


def test_leaving_the_envelope_on_the_bench_ends_the_trial_at_zero_thrust(tmp_path, bench):
    hil, vehicle, _, _ = bench
    tight = _with(vehicle, {"identify": {"max_excursion": [0.2, 0.8, 0.6, 0.8]}})
    log = tmp_path / "tight.csv"
    r = daemon_trial(tight, hil, "x1", "surge", log, after_s=1.0)
    level, line = r["events"][-1]
    assert level == logging.WARNING
    assert line.startswith("identification x1 'surge' ended early: x1 0.2")
    assert line.endswith("m from the start > 0.2 m; zero thrust on x1")
    assert r["ended_t"] - r["started_t"] < 30.0
    rows = read_log([log])
    after = np.asarray(rows["t"]) > r["ended_t"]
    assert np.all(np.asarray(rows["x1_en"])[after] == 0)
    assert np.all(np.asarray(rows["x1_tau"])[after] == 0.0)
    assert np.all(np.asarray(rows["x3_en"])[after] == 1)  # the others keep station


def test_an_e_stop_during_a_bench_trial_zeroes_every_amplifier(tmp_path, bench):
    hil, vehicle, _, _ = bench
    log = tmp_path / "estop.csv"
    estop = (10.0, {"cmd": "estop", "reason": "test"})
    r = daemon_trial(vehicle, hil, "x3", "heave", log, after_s=1.0, commands=[estop])
    assert (logging.WARNING, "identification x3 'heave' ended: fault: e-stop: test") in r["events"]
    rows = read_log([log])
    after = np.asarray(rows["t"]) > 10.0 + 0.011
    assert np.all(np.asarray(rows["mode"])[after] == "fault")
    currents = np.column_stack([np.asarray(rows[f"i{j}"]) for j in range(5)])
    assert np.all(currents[after] == 0.0)
