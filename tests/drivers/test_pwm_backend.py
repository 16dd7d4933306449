"""The sysfs PWM backend against an emulated PCA9685 (the kernel's rules over plain files):
neutral on every path that does not command, pulses for commands, and every fault it can see."""

from __future__ import annotations

import asyncio
import errno
import math
import random
import time

import pytest
from rovd.drivers.can import StartupError, ThrusterError, make_backend
from rovd.drivers.pwm.backend import PwmBackend
from rovd.drivers.pwm.emulator import EmulatedPwmChip
from rovd.drivers.pwm.pulse import PulseShape

from .can.harness import wait_until
from .pwm_rig import CHANNELS, pulses, pwm_thrusters

NEUTRAL = [1500.0] * 5


@pytest.fixture
def rig(tmp_path, thr_cfg):
    chip = EmulatedPwmChip(tmp_path)
    cfg = pwm_thrusters(thr_cfg, chip.path)
    backend = make_backend(cfg, files=chip.files)
    yield chip, backend
    backend.close()


def test_pulse_shape_maps_throttle_to_width_and_clips():
    s = PulseShape(2_500_000, 1_500_000, 400_000)
    assert [s.pulse_ns(u) for u in (-1.0, -0.5, 0.0, 0.25, 1.0)] == [
        1_100_000,
        1_300_000,
        1_500_000,
        1_600_000,
        1_900_000,
    ]
    assert s.pulse_ns(7.0) == 1_900_000 and s.pulse_ns(-1e9) == 1_100_000
    assert s.throttle(1_600_000) == 0.25
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="non-finite"):
            s.pulse_ns(bad)
    with pytest.raises(ValueError, match="fit in the period"):
        PulseShape(1_000_000, 1_500_000, 400_000)


def test_constructed_writes_nothing_and_refuses_to_send(rig):
    chip, backend = rig
    assert isinstance(backend, PwmBackend)
    assert not any(chip.path.glob("pwm[0-9]*"))  # no channel exported, nothing written
    assert {s.state for s in backend.status()} == {"NOT STARTED"}
    with pytest.raises(ThrusterError, match="not started"):
        backend.send([0.5] * 5)
    assert not any(chip.path.glob("pwm[0-9]*"))


def test_start_exports_configures_and_holds_neutral(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    for c in CHANNELS:
        assert chip.value(c, "period") == "2500000"
        assert chip.value(c, "duty_cycle") == "1500000"
        assert chip.value(c, "enable") == "1"
        assert chip.value(c, "polarity") == "normal"
    assert sorted(int(p.name[3:]) for p in chip.path.glob("pwm[0-9]*")) == sorted(CHANNELS)
    assert {s.state for s in backend.status()} == {"NEUTRAL"}
    assert backend.faults(0.0) == []
    assert backend.diagnostics()["guard"] == "running"


def test_commands_become_pulses_clipped_at_full_throttle(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    sent = backend.send([0.5, -0.25, 1.0, -1.0, 0.0])
    assert list(sent) == [0.5, -0.25, 1.0, -1.0, 0.0]
    assert pulses(chip) == [1700.0, 1400.0, 1900.0, 1100.0, 1500.0]
    sent = backend.send([2.0, -3.0, 1.0000001, 0.1, -0.1])
    assert list(sent) == [1.0, -1.0, 1.0, 0.1, -0.1]
    assert pulses(chip) == [1900.0, 1100.0, 1900.0, 1540.0, 1460.0]
    assert [s.state for s in backend.status()] == ["COMMANDING"] * 5
    assert backend.faults(0.0) == []


def test_not_enabled_is_neutral(rig):
    # enable=False is what the loop sends off, after an e-stop and in a fault
    chip, backend = rig
    asyncio.run(backend.start())
    backend.send([0.8] * 5)
    assert pulses(chip) == [1820.0] * 5
    assert list(backend.send([0.8] * 5, enable=False)) == [0.0] * 5
    assert pulses(chip) == NEUTRAL
    assert [chip.value(c, "enable") for c in CHANNELS] == ["1"] * 5  # armed, still


def test_nan_is_never_written(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    backend.send([0.25] * 5)
    before = [chip.value(c, "duty_cycle") for c in CHANNELS]
    for bad in ([math.nan, 0, 0, 0, 0], [0, 0, 0, 0, math.inf], [0.1] * 4):
        with pytest.raises(ValueError):
            backend.send(bad)
        assert [chip.value(c, "duty_cycle") for c in CHANNELS] == before


def test_stop_is_neutral_idempotent_and_final(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    backend.send([-0.6] * 5)
    asyncio.run(backend.stop())
    assert pulses(chip) == NEUTRAL
    assert [chip.value(c, "enable") for c in CHANNELS] == ["1"] * 5
    assert backend.diagnostics()["guard"] is None  # ended with the backend
    asyncio.run(backend.stop())
    with pytest.raises(ThrusterError):
        backend.send([0.5] * 5)
    backend.zero()  # after stop: writes nothing
    assert pulses(chip) == NEUTRAL and {s.state for s in backend.status()} == {"STOPPED"}


def test_an_exception_in_the_loop_ends_neutral(rig):
    chip, backend = rig

    async def loop():
        async with backend:
            backend.send([0.9] * 5)
            assert pulses(chip) == [1860.0] * 5
            raise RuntimeError("the loop broke")

    with pytest.raises(RuntimeError, match="the loop broke"):
        asyncio.run(loop())
    assert pulses(chip) == NEUTRAL


def test_read_back_mismatch_is_a_fault_and_neutral_follows(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    chip.stick(7, 1_777_000)  # thruster 3 (node 3) is on channel 7
    backend.send([0.5] * 5)
    faults = backend.faults(0.0)
    assert len(faults) == 1
    assert "ESC 3 (PWM channel 7" in faults[0] and "reads back 1777000 ns" in faults[0]
    assert backend.errors["readback_mismatch"] == 1
    backend.send([0.5] * 5)  # a fault held: neutral for every channel
    assert backend.errors["unhealthy_zeroed"] == 1
    assert [p for i, p in enumerate(pulses(chip)) if i != 2] == [1500.0] * 4
    assert [s.fault for s in backend.status()] == [False, False, True, False, False]
    chip.heal()
    assert backend.faults(0.0) == faults  # held until the operator's reset
    backend.reinit()
    assert backend.faults(0.0) == []
    backend.send([0.5] * 5)
    assert pulses(chip) == [1700.0] * 5


def test_an_output_disabled_behind_the_backend_is_a_fault(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    (chip.path / "pwm12" / "enable").write_text("0\n")  # someone else's echo 0 > enable
    backend.send([0.1] * 5)
    (fault,) = backend.faults(0.0)
    assert "ESC 4 (PWM channel 12" in fault and "output disabled" in fault
    backend.reinit()  # the reset enables it again
    assert chip.value(12, "enable") == "1" and backend.faults(0.0) == []


def test_a_failing_write_is_a_fault_naming_the_channel(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    chip.fail(0, "duty_cycle", errno.EREMOTEIO)  # the PCA9685 stopped answering on I2C
    backend.send([0.3] * 5)
    (fault,) = backend.faults(0.0)
    assert "ESC 2 (PWM channel 0" in fault and "EREMOTEIO" in fault and "chip is gone" in fault
    assert backend.status()[1].error_code == errno.EREMOTEIO
    assert backend.errors["io_error"] == 1


def test_the_chip_gone_is_a_fault_on_every_channel_and_nothing_raises(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    backend.send([0.3] * 5)
    chip.unbind()
    backend.send([0.3] * 5)  # never raises in the loop
    faults = backend.faults(0.0)
    assert len(faults) == 5
    assert all("chip is gone" in f for f in faults)
    assert [f"PWM channel {c} " in f for f, c in zip(faults, CHANNELS, strict=True)] == [True] * 5
    assert {s.state for s in backend.status()} == {"FAULT"}
    backend.reinit()  # nothing to bring back: the faults come back at once
    assert len(backend.faults(0.0)) == 5
    asyncio.run(backend.stop())


def test_status_claims_no_feedback_the_hardware_lacks(rig):
    _chip, backend = rig
    asyncio.run(backend.start())
    backend.send([0.2] * 5)
    for s in backend.status():
        assert math.isnan(s.current) and s.heartbeat_age == math.inf
        assert not s.lost and s.nmt == "n/a" and s.status_age >= 0.0
    assert backend.lost(1e9) == []  # no heartbeat: never lost, whatever the time
    d = backend.diagnostics()
    assert "no current, speed or heartbeat" in d["feedback"]
    assert d["channels"][1] == {"channel": 3, "pulse_us": 1580.0, "enable": True, "fault": None}


def test_the_guard_exiting_is_a_fault(rig):
    _chip, backend = rig
    asyncio.run(backend.start())
    backend._guard.kill()
    backend._guard.wait(timeout=5)
    (fault,) = backend.faults(0.0)
    assert "neutral guard exited" in fault


def test_startup_reconfigures_what_a_previous_run_left(tmp_path, thr_cfg):
    # a 50 Hz run left every channel enabled at 20 ms with 1.8 ms pulses
    chip = EmulatedPwmChip(tmp_path, exported=tuple(CHANNELS))
    for c in CHANNELS:
        chip.files.write(str(chip.path / f"pwm{c}" / "period"), "20000000")
        chip.files.write(str(chip.path / f"pwm{c}" / "duty_cycle"), "1800000")
        chip.files.write(str(chip.path / f"pwm{c}" / "enable"), "1")
    backend = make_backend(pwm_thrusters(thr_cfg, chip.path), files=chip.files, guard=False)
    asyncio.run(backend.start())
    try:
        assert [chip.value(c, "period") for c in CHANNELS] == ["2500000"] * 5
        assert pulses(chip) == NEUTRAL and backend.faults(0.0) == []
    finally:
        backend.close()


def test_startup_errors_name_the_cause(tmp_path, thr_cfg):
    chip = EmulatedPwmChip(tmp_path, npwm=8)  # channel 12 does not exist
    backend = make_backend(pwm_thrusters(thr_cfg, chip.path), files=chip.files, guard=False)
    with pytest.raises(StartupError, match=r"has 8 channels: no channel \[12\]"):
        asyncio.run(backend.start())
    missing = make_backend(pwm_thrusters(thr_cfg, tmp_path / "pwmchip9"), guard=False)
    with pytest.raises(StartupError, match="pwmchip9: not readable"):
        asyncio.run(missing.start())


def test_one_period_per_pca9685(tmp_path, thr_cfg):
    # channel 15 (a camera servo, not ours) runs at 20 ms: the shared prescaler refuses 2.5 ms
    chip = EmulatedPwmChip(tmp_path / "a", exported=(15,))
    chip.files.write(str(chip.path / "pwm15" / "period"), "20000000")
    chip.files.write(str(chip.path / "pwm15" / "enable"), "1")
    backend = make_backend(pwm_thrusters(thr_cfg, chip.path), files=chip.files, guard=False)
    with pytest.raises(StartupError, match="one period for all its channels"):
        asyncio.run(backend.start())
    assert chip.value(15, "period") == "20000000"  # the servo untouched
    # configured for the servo's period, the same chip starts
    chip2 = EmulatedPwmChip(tmp_path / "b", exported=(15,))
    chip2.files.write(str(chip2.path / "pwm15" / "period"), "20000000")
    chip2.files.write(str(chip2.path / "pwm15" / "enable"), "1")
    cfg = pwm_thrusters(thr_cfg, chip2.path, period_ns=20_000_000)
    ok = make_backend(cfg, files=chip2.files, guard=False)
    asyncio.run(ok.start())
    ok.send([1.0] * 5)
    assert pulses(chip2) == [1900.0] * 5 and ok.faults(0.0) == []
    ok.close()


def test_the_emulated_kernel_keeps_its_rules(tmp_path):
    chip = EmulatedPwmChip(tmp_path, npwm=4)
    f, p = chip.files, chip.path
    with pytest.raises(OSError) as e:
        f.write(str(p / "export"), "4")
    assert e.value.errno == errno.EINVAL
    f.write(str(p / "export"), "1")
    with pytest.raises(OSError) as e:
        f.write(str(p / "export"), "1")
    assert e.value.errno == errno.EBUSY
    cases = [
        ("duty_cycle", "6000000", errno.EINVAL),  # above the 5 ms period
        ("enable", "2", errno.EINVAL),
        ("period", "abc", errno.EINVAL),
        ("polarity", "upside-down", errno.EINVAL),
    ]
    for name, value, code in cases:
        with pytest.raises(OSError) as e:
            f.write(str(p / "pwm1" / name), value)
        assert e.value.errno == code, name
    f.write(str(p / "pwm1" / "duty_cycle"), "1000000")
    with pytest.raises(OSError) as e:
        f.write(str(p / "pwm1" / "period"), "900000")  # below the duty cycle
    assert e.value.errno == errno.EINVAL
    f.write(str(p / "pwm1" / "enable"), "1")
    with pytest.raises(OSError) as e:
        f.write(str(p / "pwm1" / "polarity"), "inversed")  # only while disabled
    assert e.value.errno == errno.EBUSY
    f.write(str(p / "unexport"), "1")
    assert not (p / "pwm1").exists()


def test_the_guard_stands_in_for_a_command_timeout(tmp_path, thr_cfg):
    chip = EmulatedPwmChip(tmp_path)
    cfg = pwm_thrusters(thr_cfg, chip.path, command_timeout=0.2)
    backend = make_backend(cfg, files=chip.files)
    asyncio.run(backend.start())
    try:
        t0 = time.monotonic()
        backend.send([0.5] * 5)
        assert wait_until(lambda: _all_neutral(chip), timeout=10)  # the loop went quiet
        assert time.monotonic() - t0 >= 0.2
        backend.send([0.5] * 5)  # the next setpoint takes over again
        assert pulses(chip) == [1700.0] * 5 and backend.faults(0.0) == []
        assert backend.diagnostics()["guard"] == "running"
    finally:
        backend.close()
    assert pulses(chip) == NEUTRAL


def _all_neutral(chip: EmulatedPwmChip) -> bool:
    try:
        return pulses(chip) == NEUTRAL
    except ValueError:  # a torn read of a plain file the guard is writing
        return False


def test_random_commands_only_ever_write_pulses_of_the_range(rig):
    chip, backend = rig
    asyncio.run(backend.start())
    rng = random.Random(7)
    seen = set()
    for _ in range(300):
        u = [rng.choice([rng.uniform(-3, 3), rng.uniform(-1, 1), 0.0, 1e300]) for _ in range(5)]
        if rng.random() < 0.2:
            u[rng.randrange(5)] = rng.choice([math.nan, math.inf, -math.inf])
            with pytest.raises(ValueError):
                backend.send(u)
        else:
            backend.send(u, enable=rng.random() < 0.8)
        for c in CHANNELS:
            text = chip.value(c, "duty_cycle")
            assert text.isdigit() and 1_100_000 <= int(text) <= 1_900_000, text
            seen.add(int(text))
    assert len(seen) > 100 and {1_100_000, 1_500_000, 1_900_000} <= seen
    assert backend.faults(0.0) == []
