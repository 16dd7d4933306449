"""``[thrusters.pwm]`` and the throttle backends' checks: bad input refused with the field named."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from rovd.config import ConfigError, ThrustersConfig, load_config
from rovd.config.pwm import PwmConfig

from .pwm_rig import CHANNELS, pwm_thrusters


def test_defaults_are_a_t200_at_400_hz():
    p = PwmConfig()
    assert (p.period_ns, p.neutral_us, p.range_us, p.polarity) == (
        2_500_000,
        1500.0,
        400.0,
        "normal",
    )
    assert p.tolerance_ns == 611  # one step of a 12-bit counter over 2.5 ms, rounded up
    assert PwmConfig(readback_tolerance_ns=0).tolerance_ns == 0
    assert p.command_timeout == 0.1  # as thrusters.can.command_timeout: the guard stands in


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"channels": [1, 2, 1]}, "must be unique"),
        ({"channels": [-1]}, "greater than or equal to 0"),
        ({"period_ns": 1_000_000}, r"1100\.\.1900 µs .* inside the period"),
        ({"neutral_us": 300.0}, "inside the period"),
        ({"range_us": 0.0}, "greater than 0"),
        ({"polarity": "upside-down"}, "normal"),
        ({"period_ns": 20_000_000, "range_us": 2000.0}, "inside the period"),
        ({"chip_path": "/x"}, "Extra inputs"),
        ({"command_timeout": -0.1}, "greater than or equal to 0"),
    ],
)
def test_bad_pwm_tables_are_refused(fields, match):
    with pytest.raises(ValidationError, match=match):
        PwmConfig(**fields)


def test_the_backend_needs_a_channel_per_thruster_and_throttle_limits(tmp_path, thr_cfg):
    cfg = pwm_thrusters(thr_cfg, tmp_path)
    assert cfg.pwm.channels == CHANNELS
    data = cfg.model_dump()
    data["pwm"]["channels"] = CHANNELS[:4]
    with pytest.raises(ValidationError, match="one channel per thruster"):
        ThrustersConfig.model_validate(data)
    data = cfg.model_dump()
    data["unit"][2]["current_limit"] = 10.0  # amperes on a throttle backend
    with pytest.raises(ValidationError, match=r"\['lateral'\].*at most 1"):
        ThrustersConfig.model_validate(data)


def test_other_backends_ignore_the_pwm_table(thr_cfg):
    assert thr_cfg.backend == "cia402" and thr_cfg.pwm.channels == []  # the JHUROV: unchanged


def test_the_tables_load_from_toml(jhurov_path, tmp_path):
    vesc = tmp_path / "vesc.toml"
    vesc.write_text('[thrusters]\nbackend = "vesc"\n[thrusters.vesc]\ncommand = "current"\n')
    assert load_config(jhurov_path, [vesc]).thrusters.vesc.command == "current"
    pwm = tmp_path / "pwm.toml"
    pwm.write_text(
        '[thrusters]\nbackend = "pwm"\n[thrusters.pwm]\nchip = "/sys/class/pwm/pwmchip2"\n'
        "channels = [0, 1, 2, 3, 4]\nperiod_ns = 20_000_000\n"
    )
    # the JHUROV's thrusters take amperes: a throttle backend refuses them, naming the file
    with pytest.raises(ConfigError, match=r"pwm\.toml.*at most 1"):
        load_config(jhurov_path, [pwm])


T200 = {  # a throttle table: dead band ±0.1 (1460..1540 µs), at 16 V
    "voltage": 16.0,
    "command": [-1.0, -0.1, 0.1, 1.0],
    "thrust": [-40.0, 0.0, 0.0, 51.0],
}


def _curve_thrusters(thr_cfg, **top):
    data = thr_cfg.model_dump()
    for u in data["unit"]:
        for key in ("k_t", "k_t_reverse", "current_limit", "rated_current"):
            u.pop(key)
        u["curve"] = T200
    data.update(top)
    return ThrustersConfig.model_validate(data)


def test_throttle_curve_thrusters_fit_both_throttle_backends(tmp_path, thr_cfg):
    pwm = _curve_thrusters(
        thr_cfg, backend="pwm", pwm={"chip": str(tmp_path), "channels": CHANNELS}
    )
    assert [u.current_limit for u in pwm.unit] == [1.0] * 5  # the table's largest |command|
    duty = _curve_thrusters(thr_cfg, backend="vesc", vesc={"command": "duty"})
    assert duty.vesc.command == "duty"
