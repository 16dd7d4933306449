"""The supervision times that count in control ticks reach what uses them: the daemon's CiA 402
backend (status period, enable timeout) and the bench's emulated drives (timer resolution)."""

from __future__ import annotations

from rovd.config import load_config
from rovd.config.base import deep_merge


def _cfg(jhurov_path, can: dict):
    base = load_config(jhurov_path)
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": "rovd-settings", **can}},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
    }
    return type(base).model_validate(deep_merge(base.model_dump(), over))


def test_status_period_and_enable_timeout_come_from_the_config(jhurov_path):
    from rovd.runtime.daemon import Daemon

    default = Daemon(_cfg(jhurov_path, {})).backend
    assert (default.status_period, default.enable_timeout) == (0.05, 1.0)  # as before
    slow = Daemon(_cfg(jhurov_path, {"status_period": 0.5, "enable_timeout": 10.0})).backend
    assert (slow.status_period, slow.enable_timeout) == (0.5, 10.0)


def test_the_bench_drives_tick_at_the_configured_resolution(root):
    from rovd.hil.bench import Bench
    from rovd.hil.config import load_hil_config

    cfg, vehicle_path = load_hil_config(str(root / "config" / "hil.toml"))
    vehicle = load_config(vehicle_path)
    slow = cfg.model_copy(update={"can": cfg.can.model_copy(update={"tick_s": 0.01})})
    for c, tick in ((cfg, 0.001), (slow, 0.01)):  # the default as before, then the setting
        bench = Bench(c, vehicle)
        try:
            assert bench.amps.tick == tick
        finally:
            for port in bench.ports.values():
                port.close()
