"""The second vehicle's emulators, decoded by the daemon's own drivers; battery and T200 truth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rovd.drivers.ahrs import AhrsDriver
from rovd.drivers.dvl import DvlDriver
from rovd.drivers.usbl import UsblDriver
from rovd.hil.battery import Battery
from rovd.hil.config import HilConfig, load_hil_config
from rovd.hil.emulators import EPOCH
from rovd.hil.plant import G0, CurveThrusterTruth, t200_table
from rovd.hil.sensors import Truth, make_emulators

BENCH = "config/hil-bluerov2-heavy.toml"


def _bench(**extra) -> HilConfig:
    return load_hil_config(BENCH, extra)[0]


def _run(emu, driver, seconds: float, eta=(1.0, -2.0, 2.0, 0.3), nu=(0.2, -0.1, 0.05, 0.1)):
    """Feed ``seconds`` of the emulator's bytes on the 200 Hz grid; the measurements with the
    bench time they arrived at."""
    out = []
    for k in range(1, round(seconds * 200) + 1):
        t = k / 200
        data = emu.poll(Truth(t, np.array(eta, float), np.array(nu, float), 16.0))
        if data:
            out += [(t, m) for m in driver.feed(data, t)]
    return out


def test_dvl_reports_the_body_velocity_at_its_altitude_rate_and_loses_lock_on_a_fault():
    cfg = _bench(
        faults=[{"kind": "bottom_lock", "sensor": "dvl", "start_s": 10.0, "duration_s": 5.0}]
    )
    emu = make_emulators(cfg)["dvl"]
    got = _run(emu, DvlDriver("loop://"), 20.0)
    locked = [m for t, m in got if t < 10.0]
    lost = [m for t, m in got if 10.05 < t < 15.0]
    v = np.array([[m.values["vx"], m.values["vy"], m.values["vz"]] for m in locked])
    assert np.allclose(v.mean(axis=0), [0.2, -0.1, 0.05], atol=0.005)
    assert 0.007 < v[:, 0].std() < 0.013  # sigma 1 cm/s
    # altitude 12 - 2 = 10 m: 15 -> 5 Hz between 1 and 20 m gives 10.26 Hz
    assert len(locked) == pytest.approx(10.0 * (15 - 10 * 9 / 19), abs=2)
    assert all(m.values["valid"] == 1.0 for m in locked)
    assert abs(locked[-1].values["altitude"] - 10.0) < 0.05
    assert locked[-1].values["latency"] == pytest.approx(0.03, abs=1e-6)
    assert lost and all(m.values["valid"] == 0.0 and math.isnan(m.values["vx"]) for m in lost)


def test_dvl_rate_follows_altitude_and_lock_ends_above_the_range():
    emu = make_emulators(_bench())["dvl"]
    assert emu.rate_hz(0.5) == 15.0 and emu.rate_hz(20.0) == 5.0 and emu.rate_hz(40.0) == 5.0
    far = make_emulators(_bench(plant={"seabed_depth_m": 60.0}))["dvl"]
    got = _run(far, DvlDriver("loop://"), 2.0)
    assert got and all(m.values["valid"] == 0.0 for _, m in got)  # 58 m above the seabed


def test_dvl_answers_the_drivers_version_request():
    emu = make_emulators(_bench())["dvl"]
    reply = emu.service(b"wcv*a5\n")
    assert reply.startswith(b"wrv,2.3.0*")
    assert emu.service(b"garbage") == b""


def test_usbl_fixes_decode_about_the_origin_late_by_their_latency():
    cfg = _bench()
    emu = make_emulators(cfg)["usbl"]
    c = cfg.sensors.usbl
    drv = UsblDriver("loop://", origin_lat=c.origin_lat_deg, origin_lon=c.origin_lon_deg)
    drv.utc_of = lambda t: EPOCH + t
    got = _run(emu, drv, 30.0)
    assert len(got) == pytest.approx(30, abs=1)
    xy = np.array([[m.values["x"], m.values["y"]] for _, m in got])
    sigma = 0.1 + 0.01 * math.dist((0, 0, 1.0), (1.0, -2.0, 2.0))
    assert np.allclose(xy.mean(axis=0), [1.0, -2.0], atol=3 * sigma / math.sqrt(len(got)) + 0.01)
    assert 0.5 * sigma < xy[:, 0].std() < 1.6 * sigma
    ages = np.array([m.values["age"] for _, m in got])
    assert ages.min() >= 0.3 - 0.006 and ages.max() <= 0.8 + 0.006
    assert all(m.values["z"] == pytest.approx(2.0, abs=6 * sigma) for _, m in got)


def test_usbl_outlier_burst_moves_each_fix_by_the_magnitude():
    fault = {"kind": "outlier", "sensor": "usbl", "start_s": 0.0, "magnitude": 5.0}
    cfg = _bench(faults=[fault | {"probability": 1.0}])
    emu = make_emulators(cfg)["usbl"]
    c = cfg.sensors.usbl
    drv = UsblDriver("loop://", origin_lat=c.origin_lat_deg, origin_lon=c.origin_lon_deg)
    got = _run(emu, drv, 5.0, eta=(0.0, 0.0, 2.0, 0.0))
    off = [math.hypot(m.values["x"], m.values["y"]) for _, m in got]
    assert len(off) >= 4 and all(4.4 < d < 5.6 for d in off)
    assert emu.outliers - len(off) in (0, 1)  # the last fix may still be on its way


def test_ahrs_heading_and_rate():
    emu = make_emulators(_bench())["ahrs"]
    got = _run(emu, AhrsDriver("loop://"), 5.0, eta=(0, 0, 2, -0.4), nu=(0, 0, 0, 0.1))
    assert len(got) == pytest.approx(200, abs=2)
    h = np.array([m.values["heading"] for _, m in got])
    assert np.allclose(h, 2 * math.pi - 0.4, atol=5 * math.radians(0.1))
    assert np.mean([m.values["rate"] for _, m in got]) == pytest.approx(0.1, abs=1e-3)


def test_battery_falls_with_the_charge_the_thrusters_draw():
    c = _bench().actuators.battery
    b = Battery(c, f_max=5.25 * G0, i_max=24.0)
    v0 = b.voltage
    assert b.ocv() == pytest.approx(4 * 4.06)
    for _ in range(600 * 20):  # 10 min of four thrusters at full forward thrust, 50 ms steps
        b.step([5.25 * G0] * 4 + [0.0] * 4, 0.05)
    assert b.current == pytest.approx(1.5 + 4 * 24.0)
    assert b.drawn_ah == pytest.approx(97.5 / 6, rel=1e-9)
    assert b.voltage < v0 - 97.5 * 0.04  # the sag and the lost charge
    assert b.thruster_current([0.5 * 5.25 * G0]) == pytest.approx(24.0 * 0.5**1.5)


def test_t200_truth_gives_the_published_thrust_at_the_batterys_voltage():
    act = _bench().actuators
    command, thrust = t200_table(act.t200)
    assert thrust[0] == pytest.approx(-4.1 * G0) and thrust[-1] == pytest.approx(5.25 * G0)
    assert all(f == 0.0 for u, f in zip(command, thrust, strict=True) if abs(u) <= 0.0625)
    truth = CurveThrusterTruth(8, act)
    v = truth.volts
    assert 16.0 < v < 16.24  # soc 0.9: 16.24 V open circuit, less the hotel load's sag
    f = truth.step([1.0, -1.0, 0.03, 0.0, 0.5, 0.0, 0.0, 0.0], 0.005)
    gain = (v / 16.0) ** 1.216
    assert f[0] == pytest.approx(5.25 * G0 * gain) and f[1] == pytest.approx(-4.1 * G0 * gain)
    assert f[2] == 0.0  # inside the dead band
    assert f[4] == pytest.approx(5.25 * G0 * gain * ((0.5 - 0.0625) / 0.9375) ** 2, rel=2e-3)
    assert truth.battery.current > 1.5 + 24.0  # the thrust drew current


def test_power_file_holds_the_batterys_voltage_as_the_driver_reads_it():
    from rovd.drivers.power import PowerDriver
    from rovd.hil.emulators.power import FilePort

    emu = make_emulators(_bench())["power"]
    drv = PowerDriver("loop://", divider=11.0, scale_mv=0.125)
    got = _run(emu, drv, 2.0)
    assert len(got) == pytest.approx(20, abs=1)
    assert np.mean([m.values["voltage"] for _, m in got]) == pytest.approx(16.0, abs=0.01)
    port = FilePort()
    try:
        port.write(b"11636\n")
        assert Path(port.name).read_bytes() == b"11636\n" and port.master is None
    finally:
        port.close()


def test_fault_specs_of_the_new_kinds():
    from rovd.hil.config import parse_fault

    assert parse_fault("bottom_lock:dvl@30+10") == {
        "kind": "bottom_lock",
        "start_s": 30.0,
        "duration_s": 10.0,
        "sensor": "dvl",
    }
    burst = parse_fault("outlier:usbl@45+5=5")
    assert burst["magnitude"] == 5.0 and burst["probability"] == 1.0
    for bad in ("dropout:dvl@3=4", "outlier:usbl@1+2=-1", "bottom_lock:dvl"):
        with pytest.raises(ValueError):
            parse_fault(bad)
    with pytest.raises(ValueError, match="DVL's"):
        _bench(faults=[{"kind": "bottom_lock", "sensor": "usbl", "start_s": 1.0}])
    with pytest.raises(ValueError, match="does not emulate"):
        _bench(faults=[{"kind": "dropout", "sensor": "sharps", "start_s": 1.0}])
