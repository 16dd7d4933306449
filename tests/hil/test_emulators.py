"""Sensor emulators speak what the daemon's drivers read, with Table V noise and the faults."""

import math

import numpy as np
import pytest
from rovd.drivers import sensor_driver_class
from rovd.hil.cli import parse_fault
from rovd.hil.config import HilConfig
from rovd.hil.sensors import PtyPort, Truth, make_emulators

from rovd.config import load_config


def run(cfg: HilConfig, seconds: float, eta=(1.0, -2.0, 3.0, 0.4)):
    emus = make_emulators(cfg)
    for emu in emus.values():
        emu.start_streaming()
    vcfg = load_config("config/jhurov.toml")
    drivers = {}
    for n in emus:
        s = vcfg.sensors.get(n)
        kw = s.driver_kwargs()
        if n == "ln200":
            kw["initial_heading"] = 0.0
        drivers[n] = sensor_driver_class(n)(s.port, **kw)
    got = {n: [] for n in emus}
    raw = {n: b"" for n in emus}
    for k in range(round(seconds * cfg.rate_hz)):
        t = k / cfg.rate_hz
        truth = Truth(t, np.array(eta), np.zeros(4))
        for n, e in emus.items():
            data = e.poll(truth)
            raw[n] += data
            got[n] += drivers[n].feed(data, t)
    return got, drivers, raw


@pytest.fixture
def cfg():
    return HilConfig(
        plant={"x0": (1.0, -2.0, 3.0, 0.4)},
        sensors={"paro": {"water_density": 998.0}, "ln200": {"drift_deg_per_min": 0.0}},
    )


def test_rates_and_values_round_trip_through_the_drivers(cfg):
    got, drivers, _ = run(cfg, 5.0)
    assert len(got["sharps"]) == pytest.approx(50, abs=1)  # 10 Hz
    assert len(got["paro"]) == pytest.approx(40, abs=1)  # 8 Hz
    assert len(got["kvh"]) >= 95 and len(got["ln200"]) == pytest.approx(100, abs=1)  # 20 Hz
    xs = np.array([[m.values["x"], m.values["y"], m.values["z"]] for m in got["sharps"]])
    np.testing.assert_allclose(xs.mean(axis=0), [1.0, -2.0, 3.0], atol=0.003)
    assert 0.003 < xs[:, 0].std() < 0.008  # 5 mm (Table V)
    depth = np.array([m.values["depth"] for m in got["paro"]])
    assert depth.mean() == pytest.approx(3.0, abs=0.005)  # 10 ppm of 700 m = 7 mm noise
    ln = np.array([m.values["heading"] for m in got["ln200"]])
    # The gyro reports heading changes from its start (the gyro reset anchors it to the KVH):
    # the vehicle holds 0.4 rad, so the integrated heading stays at its initial 0.
    assert np.abs(ln).max() < math.radians(0.05)  # 0.01 deg noise
    kvh = np.array([m.values["heading"] for m in got["kvh"]])
    assert kvh.mean() == pytest.approx(0.4, abs=math.radians(0.5))  # 1 deg noise
    assert all(
        d.health.rejected == {} or sum(d.health.rejected.values()) == 0 for d in drivers.values()
    )


def test_gyro_drift_accumulates_at_the_configured_rate():
    cfg = HilConfig(
        plant={"x0": (0, 0, 2.0, 0.0)},
        sensors={"ln200": {"drift_deg_per_min": 6.0, "sigma_deg": 0.0}},
    )
    got, _, _ = run(cfg, 10.0, eta=(0, 0, 2.0, 0.0))
    assert got["ln200"][-1].values["heading"] == pytest.approx(math.radians(1.0), rel=0.02)


def test_dropout_and_frozen_faults(cfg):
    cfg = cfg.model_copy(
        update={
            "faults": [
                HilConfig.model_validate({"faults": [parse_fault("dropout:sharps@1+2")]}).faults[0],
                HilConfig.model_validate({"faults": [parse_fault("frozen:paro@0+10")]}).faults[0],
            ]
        }
    )
    got, _, _ = run(cfg, 5.0)
    ts = np.array([m.t for m in got["sharps"]])
    assert not np.any((ts > 1.05) & (ts < 2.95))  # silent for the dropout
    assert len(got["sharps"]) == pytest.approx(30, abs=2)


def test_garbage_is_rejected_and_valid_frames_still_come_through(cfg):
    f = HilConfig.model_validate({"faults": [parse_fault("garbage:sharps@0")]}).faults[0]
    got, drivers, raw = run(cfg.model_copy(update={"faults": [f]}), 5.0)
    assert len(got["sharps"]) >= 40  # most fixes recovered between the garbage
    assert drivers["sharps"].health.accepted == len(got["sharps"])
    assert len(raw["sharps"]) > 50 * 70  # garbage was really in the stream


def test_outliers_are_injected(cfg):
    f = parse_fault("outlier:sharps@0")
    f["probability"] = 0.5
    fault = HilConfig.model_validate({"faults": [f]}).faults[0]
    got, _, _ = run(cfg.model_copy(update={"faults": [fault]}), 5.0)
    xs = np.array([m.values["x"] for m in got["sharps"]])
    assert np.sum(np.abs(xs - 1.0) > 0.3) >= 10


@pytest.mark.parametrize("bad", ["dropout", "dropout:sharps", "melt:sharps@3", "dropout:x@a"])
def test_bad_fault_specs_are_refused(bad):
    with pytest.raises(ValueError, match="KIND:TARGET@START"):
        parse_fault(bad)


def test_amplifier_loss_spec():
    assert parse_fault("amplifier_loss:3@20+5") == {
        "kind": "amplifier_loss",
        "start_s": 20.0,
        "duration_s": 5.0,
        "node": 3,
    }


def test_pty_port_carries_bytes_and_counts_overflow():
    import os

    p = PtyPort()
    fd = os.open(p.name, os.O_RDWR | os.O_NOCTTY)
    try:
        p.write(b"$abc\r\n")
        assert os.read(fd, 100) == b"$abc\r\n"
        for _ in range(2000):  # nobody reads: the line buffer fills, bytes are dropped
            p.write(b"x" * 100)
        assert p.dropped > 0
    finally:
        os.close(fd)
        p.close()


# -- the emulated CiA 402 amplifiers behave like drives: no shortcut for any sender -----------


@pytest.fixture
def amps():
    from rovd.hil import rogue
    from rovd.hil.amplifier import AmplifierEmulator

    from tests.drivers.can.harness import Recorder, fresh_channel

    ch = fresh_channel()
    emu = AmplifierEmulator([1, 2], channel=ch)
    emu.start()
    bus = rogue.make_bus("virtual", ch)
    rec = Recorder(ch)
    yield emu, bus, rec
    emu.stop()
    bus.shutdown()
    rec.close()


def test_emulated_drive_applies_targets_only_when_operational_and_enabled(amps):
    from rovd.hil import rogue

    from tests.drivers.can.harness import wait_until

    emu, bus, _rec = amps
    rogue.rpdo_flood(bus, [1, 2], duration=0.05, walk=True)  # pre-operational: all ignored
    assert emu.state(1) == "SWITCH ON DISABLED" and emu.applied_current(1) == 0.0
    rogue.nmt(bus, "start", 1)
    assert wait_until(lambda: emu.nmt_state(1) == "OPERATIONAL")
    rogue.rpdo_flood(bus, [1, 2], duration=0.05)  # 0x0F alone cannot leave SWITCH ON DISABLED
    assert emu.state(1) == "SWITCH ON DISABLED" and emu.applied_current(1) == 0.0
    rogue.rpdo_flood(bus, [1, 2], duration=0.05, walk=True)  # the full walk does
    assert emu.state(1) == "OPERATION ENABLED" and emu.applied_current(1) == 10.0
    assert emu.state(2) == "SWITCH ON DISABLED" and emu.applied_current(2) == 0.0


def test_emulated_quick_stop_ends_in_switch_on_disabled(amps):
    from rovd.hil import rogue

    from tests.drivers.can.harness import wait_until

    emu, bus, _rec = amps
    rogue.nmt(bus, "start", 1)
    assert wait_until(lambda: emu.nmt_state(1) == "OPERATIONAL")
    rogue.rpdo_flood(bus, [1], duration=0.02, walk=True)
    rogue.rpdo_flood(bus, [1], controlword=0x02, target=0, duration=0.02)
    assert wait_until(lambda: emu.state(1) == "SWITCH ON DISABLED")
    rogue.rpdo_flood(bus, [1], duration=0.02)  # enable operation does not revive it
    assert emu.state(1) == "SWITCH ON DISABLED" and emu.applied_current(1) == 0.0


def test_emulated_nmt_reset_reboots_with_default_configuration(amps):
    from rovd.hil import rogue

    from tests.drivers.can.harness import wait_until

    emu, bus, rec = amps
    node = emu._drives[2].node
    node.sdo[0x1017].raw = 50
    rogue.nmt(bus, "start", 2)
    assert wait_until(lambda: emu.nmt_state(2) == "OPERATIONAL")
    rec.drain()
    rogue.nmt(bus, "reset", 2)
    assert wait_until(lambda: emu.nmt_state(2) == "PRE-OPERATIONAL")
    assert node.sdo[0x1017].raw == 100
    assert any(m.arbitration_id == 0x702 and bytes(m.data) == b"\x00" for m in rec.drain())
    assert emu.nmt_state(1) == "PRE-OPERATIONAL"  # only the node addressed


def test_start_streaming_is_the_depth_sensors_p4_without_a_serial_line():
    cfg = HilConfig()
    truth = Truth(0.0, np.array([0.0, 0.0, 5.0, 0.0]), np.zeros(4))
    emus = make_emulators(cfg)
    assert emus["paro"].poll(truth) == b""  # waits for the host's start-up commands
    for emu in emus.values():
        emu.start_streaming()
    later = Truth(1.0, truth.eta, truth.nu)
    assert emus["paro"].poll(later).startswith(b"*0001")
    assert emus["kvh"].poll(later).startswith(b"$HCHDT")  # the others stream as before


def test_emulator_records_its_own_stalls_so_a_bench_run_can_be_judged_void():
    import time

    from rovd.hil.amplifier import STALL_REPORT_S, AmplifierEmulator

    from tests.drivers.can.harness import fresh_channel, wait_until

    skew = [0.0]
    emu = AmplifierEmulator([1], channel=fresh_channel(), clock=lambda: time.monotonic() + skew[0])
    emu.start()
    try:
        time.sleep(0.05)
        assert emu.stalls == []  # a thread that keeps its 1 ms tick records nothing
        skew[0] = 0.25  # the host froze for 0.25 s, as the emulator's clock sees it
        assert wait_until(lambda: emu.stalls)
        (_, gap), *rest = emu.stalls
        assert rest == [] and 0.25 <= gap < 0.25 + STALL_REPORT_S
    finally:
        emu.stop()


def test_steady_cpu_counts_from_the_loop_line_on(tmp_path):
    """The steady-state CPU figure waits for the daemon's loop line, then measures a window."""
    import os
    import threading
    import time

    from rovd.hil.experiments.trial import SteadyCpu, cpu_seconds

    log = tmp_path / "rovd.log"
    log.write_text("INFO rovd: starting\n")
    sc = SteadyCpu({"me": os.getpid()}, log, settle_s=0.0, length_s=0.3)
    sc.start()
    time.sleep(0.2)
    assert sc.is_alive() and not sc.percent  # no loop line yet: nothing measured
    log.write_text("INFO rovd: starting\nINFO rovd: control loop at 100 Hz\n")
    stop = threading.Event()
    threading.Timer(0.6, stop.set).start()
    c0 = cpu_seconds(os.getpid())
    while not stop.is_set():  # this process burns CPU while the window is open
        pass
    sc.join(timeout=2.0)
    assert cpu_seconds(os.getpid()) > c0
    assert sc.percent["me"] > 0


def test_offset_fault_adds_a_constant_to_what_the_sensor_reports(cfg):
    """SHARPS x + 0.8 m from 1 s to 3 s, KVH heading + 30 deg from 1 s; y and the rest as is."""
    faults = [
        parse_fault("offset:sharps.x@1+2=0.8"),
        parse_fault("offset:kvh@1=30"),
        parse_fault("offset:paro@1+2=-0.25"),
    ]
    fs = HilConfig.model_validate({"faults": faults}).faults
    got, _, _ = run(cfg.model_copy(update={"faults": fs}), 4.0)
    x0 = cfg.plant.x0

    def at(name, key, lo, hi):
        return np.array([m.values[key] for m in got[name] if lo <= m.t < hi])

    assert np.allclose(at("sharps", "x", 0.0, 0.95), x0[0], atol=0.03)
    assert np.allclose(at("sharps", "x", 1.05, 2.95), x0[0] + 0.8, atol=0.03)
    assert np.allclose(at("sharps", "x", 3.05, 4.0), x0[0], atol=0.03)
    assert np.allclose(at("sharps", "y", 1.05, 2.95), x0[1], atol=0.03)
    assert np.allclose(at("paro", "depth", 1.2, 2.9), x0[2] - 0.25, atol=0.03)
    h = np.degrees(at("kvh", "heading", 1.05, 4.0))
    assert np.allclose((h - np.degrees(x0[3]) + 180.0) % 360.0 - 180.0, 30.0, atol=4.0)


def test_offset_spec_needs_its_value():
    for bad in ("offset:kvh@1", "dropout:kvh@1=3"):
        with pytest.raises(ValueError, match="=OFFSET"):
            parse_fault(bad)
    assert parse_fault("offset:sharps.y@2+0.6=-0.8")["axis"] == "y"
