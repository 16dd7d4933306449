"""The daemon's own tick against the bench plant on simulated time (no ptys, no CAN)."""

import numpy as np
import pytest
from rovd.hil.config import load_hil_config
from rovd.hil.lockstep import LockstepRun, norms

from rovd import DOFS
from rovd.config import RovdConfig, deep_merge, load_config


def trial(controller: str, seconds: float = 40.0, extra: dict | None = None):
    bench, vehicle_path = load_hil_config("config/hil.toml")
    over = {
        "control": {"dof": {d: {"controller": controller} for d in DOFS}},
        "trajectory": {d: {"kind": "hold"} for d in ("x2", "x3", "x4")},
    }
    over = deep_merge(over, extra or {})
    vehicle = RovdConfig.model_validate(deep_merge(load_config(vehicle_path).model_dump(), over))
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    rec = run.run(seconds)
    return run, rec, norms(rec)


@pytest.fixture(scope="module")
def nl():
    return trial("NL")


def test_lockstep_nl_tracks_and_beats_pd(nl):
    run, rec, n_nl = nl
    _, _, n_pd = trial("PD")
    assert n_nl["x1"]["seconds"] > 30
    assert n_nl["x1"]["x_err"] < 0.01
    assert n_nl["x1"]["x_err"] < 0.3 * n_pd["x1"]["x_err"]
    # Every tick went through the backend, as on the vehicle.
    assert run.backend.sent == len(rec["t"])
    # Enabled once every sensor is fresh and the gyro is anchored, then active throughout.
    first = int(np.argmax(rec["active"]))
    assert rec["t"][first] < 5.0 and rec["active"][first:].all()


def test_lockstep_is_deterministic(nl):
    _, rec, _ = nl
    _, rec2, _ = trial("NL")
    np.testing.assert_array_equal(rec["eta"], rec2["eta"])


def test_lockstep_loss_of_a_sensor_disables_its_dofs():
    bench, vehicle_path = load_hil_config(
        "config/hil.toml", {"faults": [{"kind": "dropout", "sensor": "sharps", "start_s": 10.0}]}
    )
    vehicle = load_config(vehicle_path)
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    rec = run.run(15.0)
    late = rec["t"] > 11.0
    assert np.all(rec["tau"][late, 0] == 0.0) and np.all(rec["tau"][late, 1] == 0.0)
    assert np.any(rec["tau"][late, 2] != 0.0)  # heave still held on the depth sensor


def test_a_stall_past_the_drives_command_timeout_is_reported_not_a_fault(caplog):
    """A tick 0.2 s late: below the overrun limit (0.25 s), no failsafe; past the drives' own
    command timeout (0.1 s), so they zeroed the thrusters meanwhile: the operator is told."""
    from rovd.control.core import Mode
    from rovd.runtime.clock import Tick

    bench, vehicle_path = load_hil_config("config/hil.toml")
    run = LockstepRun(load_config(vehicle_path), bench, enable=list(DOFS))
    run.run(8.0)
    d = run.daemon
    last = run.clock.advance()
    d.step(last)
    period = run.clock.period
    with caplog.at_level("WARNING", logger="rovd"):
        res = d.step(Tick(last.index + 20, last.deadline + 20 * period, last.now + 0.2, 19))
    assert res.mode is Mode.ACTIVE
    stalls = [r.getMessage() for r in caplog.records if "loop stalled" in r.getMessage()]
    assert len(stalls) == 1 and "past the drives' command timeout (100 ms)" in stalls[0]
