"""The second vehicle: the same daemon and lock-step runner fly the JHUROV and the BlueROV2
Heavy with only their configs differing; the BlueROV2's config against its published sources."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.experiments.second_vehicle import TARGETS, run_scenario, scenario_cases
from rovd.hil.lockstep import LockstepRun, norms

from rovd import DOFS
from rovd.config import load_config
from rovd.control.gain_region import config_limits, dof_gains_problem
from rovd.runtime.daemon import Daemon

BENCHES = ("config/hil.toml", "config/hil-bluerov2-heavy.toml")
CONTROLLERS = ("PD", "EL", "NL", "AEL", "ANL", "EANL")


def _hold(path: str):
    bench, vehicle_path = load_hil_config(path)
    over = {
        "trajectory": {d: {"kind": "hold"} for d in DOFS},
        "control": {"dof": {d: {"controller": "NL"} for d in DOFS}},
    }
    return bench, load_config(vehicle_path).merged(over, "the test's holds")


@pytest.mark.parametrize("path", BENCHES)
def test_both_vehicles_hold_station_through_the_same_runner(path):
    bench, vehicle = _hold(path)
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    assert type(run.daemon) is Daemon
    rec = run.run(40.0)
    got = norms(rec)
    assert set(got) == set(DOFS)  # every DOF enabled and tracking
    for dof, n in got.items():
        assert n["seconds"] > 25.0
        assert n["x_err"] < (0.01 if dof == "x4" else 0.05), (path, dof, n)


def test_the_vehicles_differ_in_config_only():
    """One vehicle's sensors, estimator suite and thrusters are the other's config values."""
    (_, jhu), (_, blue) = (_hold(p) for p in BENCHES)
    assert jhu.estimation.suite == "sharps" and blue.estimation.suite == "dvl_usbl"
    assert [n for n in ("sharps", "kvh", "ln200") if blue.sensors.get(n).enabled] == []
    assert all(blue.sensors.get(n).enabled for n in ("dvl", "usbl", "ahrs", "paro", "power"))
    assert len(blue.thrusters.unit) == 8 and all(u.curve for u in blue.thrusters.unit)
    assert blue.thrusters.backend == "vesc" and blue.thrusters.vesc.command == "duty"
    assert all(u.curve is None for u in jhu.thrusters.unit)


def test_the_model_is_von_benzon_and_wus_with_the_restoring_force_as_b():
    m = load_config("config/bluerov2-heavy.toml").vehicle.model
    assert m["x1"].psi == pytest.approx((13.5 + 6.36, 141.0, 13.7, 0.0))
    assert m["x2"].psi == pytest.approx((13.5 + 7.12, 217.0, 0.0, 0.0))
    b = 1000.0 * 9.82 * 0.0134 - 13.5 * 9.82  # B - W: slightly heavy, sinks at zero thrust
    assert m["x3"].psi == pytest.approx((13.5 + 18.68, 190.0, 33.0, b), abs=5e-4)
    assert m["x4"].psi == pytest.approx((0.37 + 0.222, 1.5, 0.0, 0.0))


def test_thrusters_reproduce_the_vectored_frame():
    cfg = load_config("config/bluerov2-heavy.toml")
    from rovd.config.thrusters import configuration_matrix

    b = np.array(configuration_matrix(cfg.thrusters.unit))
    c = math.sqrt(0.5)
    assert np.allclose(np.abs(b[0, :4]), c) and np.allclose(b[0, 4:], 0.0)
    assert np.allclose(np.abs(b[2, 4:]), 1.0) and np.allclose(b[2, :4], 0.0)
    assert np.allclose(np.abs(b[3, :4]), (0.156 + 0.111) * c)  # the yaw arm, 0.189 m
    f = cfg.thrusters.unit[0].curve
    assert f.thrust[-1] == pytest.approx(5.25 * 9.80665) and f.thrust[0] == pytest.approx(
        -4.1 * 9.80665
    )
    dead = [t for u, t in zip(f.command, f.thrust, strict=True) if abs(u) <= 0.0625]
    assert dead and all(t == 0.0 for t in dead)


@pytest.mark.parametrize("law", CONTROLLERS)
def test_every_law_is_inside_its_stability_region_with_room(law):
    cfg = load_config("config/bluerov2-heavy.toml")
    for dof in DOFS:
        ctl = cfg.control.dof[dof].model_copy(update={"controller": law})
        assert dof_gains_problem(cfg, dof, ctl) is None, (law, dof)
    for dof in DOFS:
        lim, c = config_limits(cfg, dof), cfg.control.dof[dof]
        assert c.kp < lim["kp_max"] and c.kd < lim["kd_max"]


def test_bench_and_vehicle_agree_on_what_is_physically_the_same():
    bench, vehicle_path = load_hil_config("config/hil-bluerov2-heavy.toml")
    v = load_config(vehicle_path)
    u, p = bench.sensors.usbl, v.sensors.usbl
    assert (u.origin_lat_deg, u.origin_lon_deg) == (p.origin_lat, p.origin_lon)
    assert v.estimation.dvl_usbl.usbl_origin_ned == (0.0, 0.0, u.transceiver_depth_m)
    assert (bench.sensors.power.scale_mv, bench.sensors.power.divider) == (
        v.sensors.power.scale_mv,
        v.sensors.power.divider,
    )
    assert bench.sensors.paro.water_density == v.sensors.paro.water_density
    assert v.daemon.envelope.max_depth < bench.plant.seabed_depth_m
    assert bench.emulate == ["dvl", "usbl", "ahrs", "paro", "power"]


def test_station_keeping_meets_the_targets_in_lock_step():
    case = next(c for c in scenario_cases() if c.scenario == "station")
    row, series = run_scenario(case, None, 30.0)
    assert not row["faulted"] and len(series) == 3000
    for k, bound in TARGETS.items():
        assert row["rms_truth"][k] < bound, (k, row["rms_truth"])


def test_bottom_lock_lost_degrades_and_returns_within_the_bumpless_bound_in_lock_step():
    """10 s without bottom lock: no fault, x1, x2 degraded (their degraded gains flown), the
    true drift within 2 σ, and when lock returns no step of the force or of a throttle beyond
    the steady hold's largest (the DVL's velocity rejoining, the gains ramping back)."""
    case = next(c for c in scenario_cases() if c.scenario == "bottom-lock")
    row, _ = run_scenario(case, None, 30.0)
    assert not row["faulted"] and row["drift_within_2sigma_fraction"] == 1.0
    assert "no bottom lock" in row["degraded"]["x1"] and row["degraded_s"] >= 10.0
    assert row["max_drift_m"] < 0.1  # the USBL-only loop flown within its region: no ringing
    assert row["tau_step_after"] <= row["bumpless_bound_tau"]
    assert row["command_step_after"] <= row["bumpless_bound_command"]
    assert row["met"]


def test_the_second_bench_file_writes_its_models_defaults_each_with_a_source():
    """config/hil-bluerov2-heavy.toml and the emulator, truth and battery models' defaults
    (hil/config.py) are the same numbers, as config/hil.toml and the JHUROV's are."""
    import tomllib
    from pathlib import Path

    from rovd.hil import config as hc

    path = Path(__file__).resolve().parents[2] / "config" / "hil-bluerov2-heavy.toml"
    raw = tomllib.loads(path.read_text())
    for section, model in (
        (raw["sensors"]["dvl"], hc.DvlEmu),
        (raw["sensors"]["usbl"], hc.UsblEmu),
        (raw["sensors"]["ahrs"], hc.AhrsEmu),
        (raw["sensors"]["power"], hc.PowerEmu),
        (raw["actuators"]["t200"], hc.T200Truth),
        (raw["actuators"]["battery"], hc.BatteryConfig),
    ):
        assert section == model().model_dump(), model.__name__
    for n, line in enumerate(path.read_text().splitlines()):
        s = line.strip()
        names = ("vehicle_config", "interface", "channel")  # names, not physical values
        if s and not s.startswith(("#", "[", *names)):
            assert "#" in s, f"line {n + 1}: {s.split('=')[0].strip()} has no source beside it"


def test_the_experiment_lists_the_six_laws_per_dof_and_its_scenarios_and_reports_them():
    from rovd.hil.experiments import cli, report, specs

    todo = specs.cases("second-vehicle")
    assert len(todo) == 4 * 6 + 3
    bench = load_config(load_hil_config(todo[0].bench)[1])
    x1 = [c for c in todo if c.dof == "x1"]
    assert {c.controller for c in x1} == set(CONTROLLERS)
    assert all((c.kp, c.kd) == (bench.control.dof["x1"].kp, bench.control.dof["x1"].kd) for c in x1)
    assert {c.scenario for c in todo if c.scenario} == {"station", "usbl-outliers", "bottom-lock"}
    nl = next(c for c in x1 if c.controller == "NL")
    out = cli._one((nl, None, 2.0, None, False, None))  # the case's own bench: the BlueROV2
    assert out.row["stable"] and out.row["controller_model"] == list(nl.model)
    assert out.row["x_err_truth"] < 0.05
    text = report.markdown([out.row])
    assert "| x1 | NL | x1 |" in text
