"""The daemon with the PWM backend on an emulated PCA9685: neutral while off, a read-back fault
reaches the mode with the channel named, status says what feedback there is, exit is neutral."""

from __future__ import annotations

import math

from rovd.drivers.can import make_backend
from rovd.drivers.pwm.backend import PwmBackend
from rovd.drivers.pwm.emulator import EmulatedPwmChip

from rovd.config.base import deep_merge
from rovd.control.core import Mode
from rovd.runtime.daemon import Daemon

from .can.test_daemon_can import daemon_cfg, run_through, until
from .pwm_rig import CHANNELS, pulses


def test_the_daemon_drives_escs_through_sysfs_pwm(jhurov_path, tmp_path):
    chip = EmulatedPwmChip(tmp_path / "sys")
    base = daemon_cfg(jhurov_path, "unused", tmp_path, run_for=20.0)
    data = base.model_dump()
    for u in data["thrusters"]["unit"]:  # a throttle of 1 gives the same thrust as 10 A did
        u["k_t"], u["k_t_reverse"] = (
            u["k_t"] * u["current_limit"],
            u["k_t_reverse"] * u["current_limit"],
        )
        u["current_limit"] = 1.0
    over = {"thrusters": {"backend": "pwm", "pwm": {"chip": str(chip.path), "channels": CHANNELS}}}
    cfg = type(base).model_validate(deep_merge(data, over))
    daemon = Daemon(cfg)
    assert isinstance(daemon.backend, PwmBackend)  # the config picks it
    daemon.backend = make_backend(cfg.thrusters, files=chip.files)  # the emulated kernel's I/O
    seen = {}

    async def scenario():
        await until(lambda: daemon.ticks > 5)
        assert daemon.core.mode is Mode.OFF
        seen["off"] = pulses(chip)
        st = daemon.status()
        seen["amps"] = st["amplifiers"]
        seen["backend"] = st["backend"]
        chip.stick(12, 1_650_000)  # thruster 4's output stops following
        await until(lambda: daemon.core.mode is Mode.FAULT)
        seen["reason"] = daemon.core.reason
        seen["fault"] = pulses(chip)

    assert run_through(daemon, scenario) == 0
    assert seen["off"] == [1500.0] * 5
    assert {a["state"] for a in seen["amps"]} == {"NEUTRAL"}
    assert all(math.isnan(a["current"]) and a["heartbeat_age"] == math.inf for a in seen["amps"])
    assert "no current, speed or heartbeat" in seen["backend"]["feedback"]
    assert "ESC 4 (PWM channel 12" in seen["reason"] and "reads back 1650000 ns" in seen["reason"]
    assert [p for i, p in enumerate(seen["fault"]) if i != 3] == [1500.0] * 4
    # after the run: neutral wherever the output follows, the guard ended with the backend
    assert [p for i, p in enumerate(pulses(chip)) if i != 3] == [1500.0] * 4
    assert daemon.backend.diagnostics()["guard"] is None
    assert {s.state for s in daemon.backend.status()} == {"FAULT", "STOPPED"}
