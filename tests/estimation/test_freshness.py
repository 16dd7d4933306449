"""The one freshness rule: silent or frozen sensors are stale, live ones never, the Kalman gate
never decides it; one default table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rovd.drivers.kvh import KvhDriver, encode_attitude, encode_hdt
from rovd.drivers.ln200 import Ln200Driver, encode_frame
from rovd.drivers.measurement import Measurement
from rovd.drivers.paro import ParoDriver, encode_reply
from rovd.drivers.sharps import SharpsDriver, encode_psimssb
from rovd.hil.config import HilConfig
from rovd.hil.sensors import Truth, make_emulators

from rovd.config import SensorsConfig
from rovd.estimation import Estimator
from rovd.estimation.freshness import FreshnessRule, SensorFreshness

RULES = SensorsConfig().freshness_rules()


def _m(t: float, sensor: str = "sharps", **values: float) -> Measurement:
    return Measurement(t=t, sensor=sensor, values=values)


def test_silent_after_stale_after_s_and_never_before_a_frame() -> None:
    f = SensorFreshness("sharps", FreshnessRule(0.5, 0.35))
    assert f.verdict(0.0).reason == "never" and f.verdict(0.0).stale
    f.observe(_m(10.0, x=1.0, y=2.0, z=3.0))
    assert not f.verdict(10.5).stale
    v = f.verdict(10.51)
    assert v.stale and v.reason == "silent" and v.age_s == pytest.approx(0.51)


def test_frozen_when_values_stand_still_while_frames_keep_coming() -> None:
    f = SensorFreshness("sharps", FreshnessRule(0.5, 0.35))
    for k in range(4):  # identical fixes at 10 Hz: 0.3 s unchanged, not yet frozen
        f.observe(_m(k * 0.1, x=1.0, y=2.0, z=3.0, accuracy=0.005))
    assert not f.verdict(0.3).stale
    f.observe(_m(0.4, x=1.0, y=2.0, z=3.0, accuracy=0.005))
    v = f.verdict(0.4)
    assert v.stale and v.reason == "frozen" and v.unchanged_s == pytest.approx(0.4)
    f.observe(_m(0.5, x=1.001, y=2.0, z=3.0))  # the first changed value ends it
    assert not f.verdict(0.5).stale
    assert f.frozen_events == 1


def test_motion_rule_compass_unchanged_while_the_gyro_turns() -> None:
    f = SensorFreshness("kvh", FreshnessRule(0.25, 2.0, 0.035))
    for k in range(10):  # 0.5 s of a constant compass while the gyro turns at 0.2 rad/s
        f.observe(_m(k * 0.05, "kvh", heading=1.0), reference=0.2 * k * 0.05)
    assert f.verdict(0.45).stale and f.verdict(0.45).reason == "frozen"
    g = SensorFreshness("kvh", FreshnessRule(0.25, 2.0, 0.035))
    for k in range(30):  # at rest the compass may hold one value (well within 2 s)
        g.observe(_m(k * 0.05, "kvh", heading=1.0), reference=1e-4 * k)
    assert not g.verdict(1.45).stale


def _feed_constant(name: str, n: int, period: float) -> Estimator:
    """Feed the same frame bytes n times through the real driver into an estimator."""
    est = Estimator()
    frames = {
        "sharps": (SharpsDriver("loop://"), encode_psimssb(1.0, 2.0, 3.0)),
        "paro": (ParoDriver("loop://"), encode_reply(130_000.0)),
        "kvh": (KvhDriver("loop://"), encode_hdt(1.0) + encode_attitude(0.0, 0.0, 1.0)),
    }
    if name == "ln200":
        d = Ln200Driver("loop://")
        for k in range(n):  # converter alive, the IMU's angle stuck
            d.feed(encode_frame((0.0, 0.0, 0.0), seq=k), k * period)
            est.update({"ln200": d.latest}, k * period)
        return est
    d, frame = frames[name]
    for k in range(n):
        d.feed(frame, k * period)
        est.update({name: d.latest}, k * period)
    return est


@pytest.mark.parametrize(
    ("name", "period"), [("sharps", 0.1), ("paro", 0.125), ("kvh", 0.05), ("ln200", 0.05)]
)
def test_each_sensor_frozen_is_stale_during_the_freeze(name: str, period: float) -> None:
    rule = RULES[name]
    frozen_after = rule["frozen_after_s"]
    n = int(frozen_after / period) + 3
    est = _feed_constant(name, n, period)
    now = (n - 1) * period
    v = est.verdict(name, now)
    assert v.age_s == 0.0  # frames keep arriving: not silent
    assert v.stale and v.reason == "frozen"
    assert name in est.stale_sensors(["sharps", "paro", "kvh", "ln200"], now)


def test_detection_time_of_a_frozen_sharps_is_under_half_a_second() -> None:
    assert RULES["sharps"]["frozen_after_s"] < 0.5


def test_live_emulated_sensors_at_rest_are_never_frozen() -> None:
    """The bench's noise and quantisation: a vehicle standing still for two minutes."""
    cfg = HilConfig()
    emus = make_emulators(cfg)
    emus["paro"].device.streaming = True
    drivers = {
        "sharps": SharpsDriver("loop://"),
        "paro": ParoDriver("loop://", water_density=1025.0),
        "kvh": KvhDriver("loop://"),
        "ln200": Ln200Driver("loop://"),
    }
    est = Estimator()
    eta, nu = np.array([0.0, 0.0, 2.0, 0.0]), np.zeros(4)
    worst = dict.fromkeys(drivers, 0.0)
    for k in range(1, 120 * 200):
        t = k / 200.0
        for n, emu in emus.items():
            data = emu.poll(Truth(t, eta, nu))
            if data:
                drivers[n].feed(data, t)
        if k % 2 == 0:  # the 100 Hz control tick
            est.update({n: d.latest for n, d in drivers.items()}, t)
            if t > 1.0:
                assert est.stale_sensors(drivers, t) == [], t
                for n in drivers:
                    worst[n] = max(worst[n], est.verdict(n, t).unchanged_s)
    for n, w in worst.items():  # not even close to the bound
        assert w < 0.5 * RULES[n]["frozen_after_s"], (n, w)


def test_gate_refusing_fixes_never_makes_a_live_sensor_stale() -> None:
    est = Estimator(accel_max={"x1": 1.0, "x2": 1.0, "x3": 0.3, "x4": 1.5})
    d = SharpsDriver("loop://")
    for k in range(50):  # fixes jumping by a metre every time: the gate refuses most
        t = k * 0.1
        d.feed(encode_psimssb(1.0 * (k % 2), 0.0, 3.0), t)
        s = est.update({"sharps": d.latest}, t)
        assert not est.verdict("sharps", t).stale
    assert est.kf["x1"].rejected > 20  # refused and counted ...
    assert s.age[0] == 0.0  # ... yet the sensor is live: its DOF is valid by the one rule
    assert est.verdict("sharps", 4.9).reason == ""


def test_one_default_table() -> None:
    cfg = SensorsConfig()
    est = Estimator()
    for name, sensor in (("sharps", SharpsDriver), ("paro", ParoDriver)):
        assert not hasattr(sensor, "default_stale_after_s")
        assert est.freshness.sensors[name].rule.stale_after_s == cfg.get(name).stale_after_s
    assert "stale_after_s" not in cfg.paro.driver_kwargs()


def test_status_and_stale_list_agree_with_valid() -> None:
    est = Estimator()
    d = ParoDriver("loop://", max_depth_rate_m_s=None)
    for k in range(8):
        d.feed(encode_reply(120_000.0), k * 0.125)
        s = est.update({"paro": d.latest}, k * 0.125)
    assert not s.valid[2] and est.stale_sensors(["paro"], 0.875) == ["paro"]
    assert est.verdict("paro", 0.875).reason == "frozen"
    assert math.isfinite(s.x[2])
