"""The suite is chosen by the vehicle config: settings, the estimator ``make_estimator`` builds
(the daemon's), the sensors a DOF depends on, the supervisor's reason, status, freshness."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from pydantic import ValidationError
from rovd.drivers.measurement import Measurement

from rovd.config import EstimationConfig, load_config
from rovd.control.supervisor import Supervisor
from rovd.estimation import DvlUsblEstimator, Estimator, VehicleState, make_estimator
from rovd.estimation.freshness import FreshnessRule, SensorFreshness
from rovd.runtime.status import belief_status
from tests.estimation.dvl_usbl_sim import Sim, make, run, station


@pytest.fixture(scope="module")
def jhurov():
    from tests.conftest import ROOT

    return load_config(ROOT / "config" / "jhurov.toml")


def _dvl_usbl(cfg):
    return cfg.merged({"estimation": {"suite": "dvl_usbl"}}, "the dvl_usbl suite")


def test_the_default_suite_is_the_jhurovs_and_its_estimator_is_unchanged(jhurov):
    assert jhurov.estimation.suite == "sharps"
    est = make_estimator(jhurov)
    assert type(est) is Estimator
    ref = Estimator.from_config(jhurov)
    ms = [Measurement(0.01 * k, "sharps", {"x": 0.01 * k, "y": 0.0, "z": 5.0}) for k in range(30)]
    ms += [Measurement(0.05 * k, "ln200", {"heading": 0.1 + 1e-4 * k}) for k in range(6)]
    for m in sorted(ms, key=lambda m: m.t):
        est.ingest(m)
        ref.ingest(m)
    a, b = est.state(0.35), ref.state(0.35)
    for name in ("x", "v", "valid", "age", "x_dot"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.degraded == {} and a.why_invalid == {}
    assert 0.0 < a.sigma[0] < 0.005 and a.sigma[3] > 0.0 and np.isnan(a.sigma[2])  # no depth


def test_the_dvl_usbl_suite_builds_its_estimator_with_the_vehicles_bounds(jhurov):
    cfg = _dvl_usbl(jhurov)
    est = make_estimator(cfg)
    assert isinstance(est, DvlUsblEstimator)
    assert est.horizontal.accel_max is not None and est.horizontal.accel_max > 0.0
    assert est.freshness.sensors["usbl"].rule.stale_after_s == cfg.sensors.usbl.stale_after_s
    assert set(est.kf) == {"x1", "x2", "x3", "x4"}
    assert all(hasattr(k, "sigma") and hasattr(k, "restarts") for k in est.kf.values())


def test_the_daemon_builds_the_suites_estimator(jhurov):
    from rovd.runtime.daemon import Daemon

    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": "rovd-suite"}},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
    }
    # the JHUROV's surge gains need its 10 Hz fixes (the suite's default x1 rate is a DVL's 5)
    ten = {d: {"jerk_psd": 0.001, "meas_sigma": 0.005, "fix_rate_hz": 10.0} for d in ("x1", "x2")}
    for suite, kind in (("sharps", Estimator), ("dvl_usbl", DvlUsblEstimator)):
        cfg = jhurov.merged({**over, "estimation": {"suite": suite, "kalman": ten}}, suite)
        assert type(Daemon(cfg).estimator) is kind


def test_settings_are_checked():
    du = EstimationConfig(suite="dvl_usbl").dvl_usbl
    assert (du.usbl_sigma_m, du.usbl_sigma_fraction, du.max_refusals) == (0.1, 0.01, 10)
    with pytest.raises(ValidationError, match="depth from the paro"):
        EstimationConfig(suite="dvl_usbl", depth_source="sharps")
    with pytest.raises(ValidationError, match="history_s must exceed usbl_latency_s"):
        EstimationConfig(suite="dvl_usbl", dvl_usbl={"history_s": 0.5, "usbl_latency_s": 0.8})
    with pytest.raises(ValidationError):
        EstimationConfig(suite="lbl")
    with pytest.raises(ValidationError):
        EstimationConfig(dvl_usbl={"sigma_bound_m": math.nan})


def test_each_suite_names_its_own_sources_rates_and_heading_noise():
    sharps, new = EstimationConfig(), EstimationConfig(suite="dvl_usbl")
    assert sharps.sources()["x1"] == ["sharps", "ln200"] and sharps.sources()["x4"] == ["ln200"]
    assert new.sources()["x1"] == ["dvl", "usbl", "ahrs"] and new.sources()["x3"] == ["paro"]
    assert (sharps.fix_rate("x1"), sharps.fix_rate("x4")) == (10.0, 20.0)
    assert (new.fix_rate("x1"), new.fix_rate("x3"), new.fix_rate("x4")) == (5.0, 8.0, 40.0)
    assert sharps.meas_sigma("x4") == 0.000175
    assert new.meas_sigma("x4") == new.dvl_usbl.ahrs_heading_sigma


def test_the_supervisor_says_the_estimators_reason_first_then_the_suites_sensors(jhurov):
    cfg = _dvl_usbl(jhurov)
    sup = SimpleNamespace(cfg=cfg)
    why = Supervisor._why_invalid
    state = SimpleNamespace(why_invalid={"x1": "position σ 0.61 m above the bound 0.50 m"})
    assert why(sup, "x1", ["dvl"], {}, state) == "position σ 0.61 m above the bound 0.50 m"
    plain = SimpleNamespace(why_invalid={})
    assert why(sup, "x2", ["ahrs", "usbl"], {}, plain) == "usbl stale, ahrs stale"
    assert why(sup, "x1", ["sharps"], {}, plain) == "invalid stale"  # not this suite's sensor
    assert why(SimpleNamespace(cfg=jhurov), "x1", ["sharps"], {}, plain) == "sharps stale"
    given = cfg.merged({"daemon": {"depends_on": {"x1": ["sharps"]}}}, "depends_on")
    assert why(SimpleNamespace(cfg=given), "x1", ["sharps"], {}, plain) == "sharps stale"


def test_status_shows_sigma_degraded_and_the_reason():
    est = make()
    lost = lambda t: t < 30.0  # noqa: E731
    run(est, Sim(truth=station, lock=lost), 40.0)
    st = belief_status(est)
    assert st["suite"] == "dvl_usbl"
    assert 0.0 < st["sigma"]["x1"] < 0.5 and st["sigma"]["x3"] > 0.0
    assert st["degraded"] == {
        "x1": "dvl: no bottom lock, position from USBL fixes alone",
        "x2": "dvl: no bottom lock, position from USBL fixes alone",
    }
    assert st["why_invalid"] == {}
    assert isinstance(est.last_state, VehicleState)


def test_a_dvl_without_lock_is_live_not_frozen():
    f = SensorFreshness("dvl", FreshnessRule(stale_after_s=1.0, frozen_after_s=0.5))
    nan = math.nan  # the one object in every frame: identity must not make it "unchanged"
    for k in range(20):
        f.observe(Measurement(0.1 * k, "dvl", {"vx": nan, "vy": nan, "vz": nan, "valid": 0.0}))
    assert not f.verdict(1.95).stale
    for k in range(20, 40):  # a stuck unit repeating one velocity is frozen
        f.observe(Measurement(0.1 * k, "dvl", {"vx": 0.1, "vy": 0.0, "vz": 0.0, "valid": 1.0}))
    assert f.verdict(3.95).reason == "frozen"


def test_a_repeated_fix_is_not_new_information():
    est = make()
    run(est, Sim(truth=station), 5.0)
    accepted = est.horizontal.accepted
    fix = Measurement(5.5, "usbl", {"x": 3.0, "y": -2.0, "age": 0.5, "quality": 1.0})
    est.ingest(fix)
    est.ingest(Measurement(5.6, "usbl", {**fix.values, "age": 0.6}))  # the same, repeated
    assert est.horizontal.accepted == accepted + 1 and est.counts["usbl_repeats"] == 1
