"""Sensor faults through the daemon's own tick on simulated time (``rovd.hil.lockstep``): frozen
sensors are flagged during the freeze, a stall's backlog is not taken as fresh, and the Kalman
gate admits manoeuvres the vehicle can make."""

from __future__ import annotations

import numpy as np
import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.lockstep import LockstepRun

from rovd import DOFS
from rovd.config import RovdConfig, deep_merge, load_config
from rovd.control.safe_state import steady_force


def _run(
    faults: list[dict],
    trajectory: dict | None = None,
    seconds: float = 30.0,
    overlay: dict | None = None,
):
    bench, vehicle_path = load_hil_config("config/hil.toml", {"faults": faults})
    over = {"trajectory": {d: {"kind": "hold"} for d in DOFS}}
    over = deep_merge(over, {"trajectory": trajectory or {}, **(overlay or {})})
    vehicle = RovdConfig.model_validate(deep_merge(load_config(vehicle_path).model_dump(), over))
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    status: list[tuple[float, dict]] = []
    step = run.daemon.step

    def spy(tick):  # the daemon's own status after every tick
        res = step(tick)
        status.append((tick.now, run.daemon.status()["sensors"]))
        return res

    run.daemon.step = spy  # type: ignore[method-assign]
    rec = run.run(seconds)
    return run, rec, status


def _psi3() -> tuple[float, ...]:
    _bench, vehicle_path = load_hil_config("config/hil.toml")
    return load_config(vehicle_path).vehicle.model["x3"].psi


def _first_stale(status, sensor: str, after: float) -> tuple[float, str] | None:
    for t, s in status:
        if t >= after and s[sensor]["stale"]:
            return t, s[sensor]["why"]
    return None


@pytest.mark.parametrize(
    ("sensor", "dofs", "bound"),
    [("sharps", (0, 1), 0.6), ("paro", (2,), 0.75), ("ln200", (0, 1, 3), 0.75)],
)
def test_frozen_sensor_is_flagged_during_the_freeze(sensor, dofs, bound) -> None:
    start, length = 12.0, 5.0
    fault = {"kind": "frozen", "sensor": sensor, "start_s": start, "duration_s": length}
    _r, rec, status = _run([fault], seconds=start + 3.0)
    hit = _first_stale(status, sensor, start)
    assert hit is not None and hit[1] == "frozen"
    # the bench's clock starts with the daemon's first tick: detection within the bound
    assert hit[0] - start < bound
    late = rec["t"] > start + bound
    for i in dofs:  # its DOFs are out while the freeze lasts: zero force, but heave, which
        # would sink (b3 < 0), ascends open loop on the model's force (daemon.failsafe): more
        # upward than its weight, and once braked the steady ascent's force
        if i == 2:
            assert np.all(rec["tau"][late, i] < _psi3()[3]), DOFS[i]
            steady = rec["t"] > start + bound + 4.5  # braked from up to 0.1 m/s at 0.05 m/s^2
            np.testing.assert_allclose(rec["tau"][steady, i], steady_force(_psi3(), -0.1))
        else:
            assert np.all(rec["tau"][late, i] == 0.0), DOFS[i]
    others = [i for i in range(4) if i not in dofs]
    assert all(np.any(rec["tau"][late, i] != 0.0) for i in others)


def test_frozen_compass_is_flagged_while_the_vehicle_turns() -> None:
    fault = {"kind": "frozen", "sensor": "kvh", "start_s": 12.0, "duration_s": 5.0}
    x4 = {"x4": {"kind": "sinusoid", "amplitude": 0.5, "omega": 0.785}}
    _r, _rec, status = _run([fault], x4, seconds=16.0)
    hit = _first_stale(status, "kvh", 12.0)
    assert hit is not None and hit[1] == "frozen" and hit[0] < 14.0
    assert _first_stale(status, "kvh", 2.0)[0] >= 12.0  # never before the fault


def test_stall_backlog_is_not_taken_as_fresh() -> None:
    fault = {"kind": "stall", "sensor": "sharps", "start_s": 12.0, "duration_s": 2.0}
    x1 = {"x1": {"kind": "sinusoid", "amplitude": 0.5, "omega": 0.3925}}
    run, rec, status = _run([fault], x1, seconds=16.0)
    hit = _first_stale(status, "sharps", 12.0)
    assert hit is not None and hit[1] == "silent" and hit[0] < 12.7  # during the stall
    drv = run.daemon.drivers["sharps"]
    assert drv.health.accepted >= 155  # the backlog was decoded (every fix is counted) ...
    # ... but the estimate after the burst is the newest fix, the vehicle's position now
    est = run.daemon.estimator
    k = np.searchsorted(rec["t"], 15.0)
    x_est = est.kf["x1"].predict(rec["t"][-1])[0]
    assert abs(x_est - rec["eta"][-1, 0]) < 0.02
    assert not status[k][1]["sharps"]["stale"]


def test_heading_gate_admits_what_the_vehicle_can_do() -> None:
    """x4 sinusoids of 0.75-1.25 rad at 0.785 rad/s with the exact model: beyond the vehicle's
    turn rate, so it saturates; the gate must not refuse the motion it then makes. (The tracking
    envelope would rightly fault the larger one, which the thrusters cannot follow: lifted.)"""
    env = {"max_position_error": [1.0, 1.0, 1.0, 10.0], "thrust_margin": None}
    lifted = {"daemon": {"envelope": env}}
    for amplitude in (0.75, 1.25):
        x4 = {"x4": {"kind": "sinusoid", "amplitude": amplitude, "omega": 0.785}}
        run, _rec, status = _run([], x4, seconds=25.0, overlay=lifted)
        assert run.daemon.core.enabled.all(), amplitude
        kf = run.daemon.estimator.kf["x4"]
        assert kf.restarts == 0 and kf.rejected == 0, (amplitude, kf.rejected)
        assert not any(s["ln200"]["stale"] for t, s in status if t > 5.0)


def test_acoustic_outliers_still_refused_and_counted() -> None:
    fault = {"kind": "outlier", "sensor": "sharps", "start_s": 8.0, "probability": 0.2}
    run, rec, _status = _run([fault], seconds=20.0)
    kf = run.daemon.estimator.kf["x1"]
    assert kf.rejected > 5 and kf.restarts == 0
    assert run.daemon.core.enabled[:2].all()
    assert np.max(np.abs(rec["eta"][rec["t"] > 8.0, 0])) < 0.05
