"""Shared set-up of the PWM backend tests: the JHUROV's five thrusters as throttle ESCs on an
emulated PCA9685 in a temporary directory."""

from __future__ import annotations

from pathlib import Path

from rovd.drivers.pwm.emulator import EmulatedPwmChip

from rovd.config import ThrustersConfig

CHANNELS = [3, 0, 7, 12, 5]
"""Deliberately not 0..4: a channel is the config's, not the thruster's index."""


def pwm_thrusters(thr_cfg: ThrustersConfig, chip: Path, **pwm: object) -> ThrustersConfig:
    """``thr_cfg`` with backend ``pwm`` on ``chip``, every limit a throttle of 1. No command
    timeout unless given: a test reading the files after a send may take longer than 0.1 s on
    a loaded host, and the guard would have written neutral meanwhile."""
    data = thr_cfg.model_dump()
    data["backend"] = "pwm"
    data["pwm"] = {"chip": str(chip), "channels": CHANNELS, "command_timeout": 0.0, **pwm}
    for u in data["unit"]:
        u["current_limit"] = 1.0
    return ThrustersConfig.model_validate(data)


def pulses(chip: EmulatedPwmChip) -> list[float]:
    """Each thruster's pulse now [µs], in configuration order."""
    return [chip.pulse_us(c) for c in CHANNELS]
