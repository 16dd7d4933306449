"""False beliefs through the daemon's own tick on simulated time (``rovd.hil.lockstep``): a
compass with a constant offset (a magnetic deviation, a compass mounted the wrong way round)
and an acoustic multipath jump of the SHARPS below the tracking envelope. Each is measured on
the TRUE vehicle (the plant's state): it may move no more than 0.1 m or 2° between the fault's
start and the daemon's report (the sensor suspect in its status, with a WARNING)."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.lockstep import LockstepRun

from rovd import DOFS, SENSORS
from rovd.config import RovdConfig, deep_merge, load_config
from rovd.ops.telemetry import tick_record
from rovd.records.tick import TickRecord

MAX_MOVE_M = 0.1
MAX_TURN_DEG = 2.0


def _run(faults: list[dict], seconds: float):
    """Every DOF holding station, the faults on the bench; per tick the sensors' suspect
    reasons from the daemon's own status; at the first tick with a suspect sensor, what status,
    telemetry and the run log's record say (``run.first``)."""
    bench, vehicle_path = load_hil_config("config/hil.toml", {"faults": faults})
    over = {"trajectory": {d: {"kind": "hold"} for d in DOFS}}
    vehicle = RovdConfig.model_validate(deep_merge(load_config(vehicle_path).model_dump(), over))
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    suspect: list[dict[str, str]] = []
    step = run.daemon.step

    def spy(tick):
        res = step(tick)
        status = run.daemon.status()
        sensors = status["sensors"]
        suspect.append({n: s.get("suspect", "") for n, s in sensors.items()})
        if not hasattr(run, "first") and any(suspect[-1].values()):
            belief = run.daemon.estimator.belief()
            run.first = {
                "status": status["estimation"],
                "telemetry": tick_record(
                    0, res, run.daemon.estimator.state(tick.now), [], 0, 0, 0, belief
                ),
                "record": TickRecord.of(
                    res, run.daemon.estimator.state(tick.now), 0, 0, 0, 0, 0, belief
                ),
            }
        return res

    run.daemon.step = spy  # type: ignore[method-assign]
    rec = run.run(seconds)
    return run, rec, suspect


def _reported(rec, suspect, sensor: str, start: float) -> int | None:
    """Index of the first tick at or after ``start`` whose status calls ``sensor`` suspect."""
    for k, t in enumerate(rec["t"]):
        if t >= start and suspect[k].get(sensor):
            return k
    return None


def _warnings(caplog, start: str) -> list[str]:
    """The WARNING lines that begin with ``start``."""
    return [
        r.getMessage()
        for r in caplog.records
        if r.levelno == logging.WARNING and r.getMessage().startswith(start)
    ]


@pytest.mark.parametrize("offset_deg", [30.0, 180.0])
def test_compass_offset_is_reported_and_never_re_points_the_vehicle(caplog, offset_deg) -> None:
    """From 20 s on the KVH reads the heading + offset; the next drift reset (61 s: 60 s after
    the alignment) must not turn the vehicle, and the compass is reported suspect at once."""
    caplog.set_level(logging.INFO, logger="rovd")
    start = 20.0
    fault = {"kind": "offset", "sensor": "kvh", "start_s": start, "offset": offset_deg}
    run, rec, suspect = _run([fault], seconds=75.0)  # past the reset and its 10 s blend
    t, psi = rec["t"], np.degrees(rec["eta"][:, 3])
    k0 = int(np.searchsorted(t, start))
    turn = np.abs(psi - psi[k0])
    k = _reported(rec, suspect, "kvh", start)
    end = len(t) if k is None else k + 1
    assert np.max(turn[k0:end]) <= MAX_TURN_DEG  # before the daemon said so
    assert k is not None and t[k] - start < 1.0, "compass offset never reported"
    assert "beyond" in suspect[k]["kvh"]
    assert len(_warnings(caplog, "kvh suspect")) == 1  # once per episode
    first = run.first  # status, telemetry and the run log say so too
    assert first["status"]["suspect"]["kvh"] == suspect[k]["kvh"]
    assert first["telemetry"]["suspect"] == {"kvh": suspect[k]["kvh"]}
    assert first["record"].suspect == [n == "kvh" for n in SENSORS]  # SENSORS order
    # ... and after: the reset at 61 s was refused, the heading is the gyro's alone
    belief = run.daemon.status()["estimation"]
    assert belief["gyro_resets_refused"] >= 1 and belief["gyro_resets"] == 1  # the alignment
    assert abs(belief["compass_disagreement"]) > math.radians(offset_deg / 2)
    assert np.max(turn[k0:]) <= MAX_TURN_DEG
    assert run.daemon.core.enabled[3]  # the heading is still held


@pytest.mark.parametrize("duration", [3.0, 0.6])
def test_sharps_jump_is_reported_before_it_moves_the_vehicle(caplog, duration) -> None:
    """From 12 s the SHARPS x reads 0.8 m too far (multipath) for ``duration`` s: the daemon
    must say so before the true vehicle has moved 0.1 m, and not adopt the jump meanwhile."""
    caplog.set_level(logging.INFO, logger="rovd")
    start = 12.0
    fault = {
        "kind": "offset",
        "sensor": "sharps",
        "axis": "x",
        "start_s": start,
        "duration_s": duration,
        "offset": 0.8,
    }
    run, rec, suspect = _run([fault], seconds=start + duration + 3.0)
    t, eta = rec["t"], rec["eta"]
    k0 = int(np.searchsorted(t, start))
    moved = np.hypot(eta[:, 0] - eta[k0, 0], eta[:, 1] - eta[k0, 1])
    k = _reported(rec, suspect, "sharps", start)
    end = len(t) if k is None else k + 1
    assert np.max(moved[k0:end]) <= MAX_MOVE_M  # before the daemon said so
    # five fixes at 10 Hz the physics calls unreachable, and the tick that reads the fifth
    assert k is not None and t[k] - start <= 0.5 + 1e-9, "jump never reported"
    assert "unreachable" in suspect[k]["sharps"]
    warned = _warnings(caplog, "sharps suspect")
    assert warned and "x1" in warned[0]
    assert _warnings(caplog, "x1 disabled: sharps suspect (x1: 5 fixes in a row unreachable")
    first = run.first  # status, telemetry and the run log say so too, with the refusals
    assert first["status"]["gate_refused"]["x1"] >= 5
    assert first["telemetry"]["suspect"] == {"sharps": suspect[k]["sharps"]}
    assert first["telemetry"]["gate_refused"][0] >= 5
    assert first["record"].suspect == [n == "sharps" for n in SENSORS]
    assert first["record"].refused[0] >= 5
    if duration < 1.0:  # over before any relocation is reachable: one episode, no restart
        assert len(warned) == 1
        assert run.daemon.estimator.kf["x1"].restarts == 0
        assert not suspect[-1]["sharps"]  # consistent again once the jump ended
