"""The supply voltage into the thrust curves (rovd.runtime.supply, wired in the daemon's tick):
the power sensor's fresh voltage reaches the allocator; stale or absent, the stated fallback."""

from __future__ import annotations

import asyncio

import pytest
from rovd.drivers.power import encode_raw

from rovd.config import load_config
from rovd.config.base import deep_merge
from rovd.runtime.clock import Tick
from tests.control.test_thrust_curve import t200_like

COMMAND, T200 = t200_like()
THRUST = [3.0 * f for f in T200]  # three T200s' worth: the JHUROV's gains need the force
SCALE = 0.125


def _curve_vehicle(jhurov_path, tmp_path, power: dict):
    """The JHUROV's frame with T200-like curve thrusters and a power sensor."""
    base = load_config(jhurov_path)
    raw = base.model_dump()
    units = []
    for u in raw["thrusters"]["unit"]:
        keep = {k: u[k] for k in ("name", "node_id", "position", "direction")}
        units.append({**keep, "curve": {"voltage": 16.0, "command": COMMAND, "thrust": THRUST}})
    raw["thrusters"]["unit"] = units
    over = {
        "sensors": {
            **{n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
            "power": {
                "enabled": True,
                "port": str(tmp_path / "in_voltage0_raw"),
                "scale_mv": SCALE,
                **power,
            },
        },
        "thrusters": {"backend": "loopback"},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
    }
    return type(base).model_validate(deep_merge(raw, over))


def _daemon(cfg):
    from rovd.runtime.daemon import Daemon

    d = Daemon(cfg)
    asyncio.run(d.backend.start())  # the loopback: no bus, only its started flag
    return d


def _tick(d, k: int, now: float):
    return d.step(Tick(index=k, deadline=now, now=now, missed=0))


def test_the_fresh_voltage_reaches_the_allocator_and_stale_falls_back(jhurov_path, tmp_path):
    d = _daemon(_curve_vehicle(jhurov_path, tmp_path, {"fallback_volts": 13.5}))
    assert d.supply is not None and d.allocator.supply == 13.5  # before any reading
    power = d.drivers["power"]
    t0 = 1000.0
    _tick(d, 0, t0)
    st = d.status()["supply"]
    assert (st["source"], st["volts"], st["why"]) == ("fallback", 13.5, "power never")
    f14 = d.allocator.curves[0].f_max(14.8)
    power.feed(encode_raw(14.8, scale_mv=SCALE), t0 + 0.01)
    _tick(d, 1, t0 + 0.02)
    assert d.allocator.supply == pytest.approx(14.8, abs=1e-3)
    assert d.allocator.f_max[0] == pytest.approx(f14, rel=1e-3)
    assert d.status()["supply"]["source"] == "measured"
    # silent past stale_after_s (1 s): the configured fallback, and status says why
    _tick(d, 2, t0 + 1.5)
    st = d.status()["supply"]
    assert d.allocator.supply == 13.5
    assert (st["source"], st["why"]) == ("fallback", "power silent")
    assert "13.5 V" in st["fallback"]
    # back: measured again
    power.feed(encode_raw(14.6, scale_mv=SCALE), t0 + 1.6)
    _tick(d, 3, t0 + 1.61)
    assert d.allocator.supply == pytest.approx(14.6, abs=1e-3)


def test_without_a_configured_fallback_the_tables_voltage(jhurov_path, tmp_path):
    d = _daemon(_curve_vehicle(jhurov_path, tmp_path, {"enabled": False}))
    _tick(d, 0, 50.0)
    st = d.status()["supply"]
    assert d.allocator.supply is None and st["volts"] is None
    assert st["why"] == "sensors.power is not enabled"
    assert "table voltage" in st["fallback"]
    assert d.allocator.f_max[0] == THRUST[-1]


def test_the_linear_vehicle_has_no_supply_feed(jhurov_path):
    base = load_config(jhurov_path)
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"backend": "loopback"},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
    }
    d = _daemon(type(base).model_validate(deep_merge(base.model_dump(), over)))
    _tick(d, 0, 10.0)
    assert d.supply is None and d.status()["supply"] is None and d.allocator.supply is None
