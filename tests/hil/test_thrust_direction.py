"""A thruster that pushes the wrong way, on the lock-step bench: found, named, taken out before
the true vehicle is 0.1 m or 2° off; and never a false alarm on the paper's trajectories."""

import logging

import numpy as np
import pytest
from rovd.hil.config import ActuatorConfig, HilConfig, load_hil_config
from rovd.hil.experiments.specs import TABLE_XI, TRAJ_B
from rovd.hil.lockstep import LockstepRun
from rovd.hil.plant import ThrusterTruth

from rovd import DOFS
from rovd.config import RovdConfig, deep_merge, load_config
from rovd.control.allocation import Allocator

FAULT_T = 20.0
LATERAL = 3  # node id


def vehicle(over: dict) -> RovdConfig:
    _, path = load_hil_config("config/hil.toml")
    return RovdConfig.model_validate(deep_merge(load_config(path).model_dump(), over))


def bench(seed: int, faults: list | None = None) -> HilConfig:
    b, _ = load_hil_config("config/hil.toml")
    return HilConfig.model_validate({**b.model_dump(), "seed": seed, "faults": faults or []})


TABLE_VI = {}  # the vehicle config's own trajectories: Table VI on every DOF
CAMPAIGN = {"trajectory": {"x4": {"kind": "sinusoid", "amplitude": 0.3, "omega": 0.3925}}}
HOLD = {"trajectory": {d: {"kind": "hold"} for d in DOFS}}


def gains(kp: float, kd: float, law: str) -> dict:
    a, w = TRAJ_B
    return {
        "trajectory": {
            **{d: {"kind": "hold"} for d in ("x2", "x3", "x4")},
            "x1": {"kind": "sinusoid", "amplitude": a, "omega": w},
        },
        # C and D lie outside the stability region: run as the gains experiment runs them
        "control": {"dof": {"x1": {"controller": law, "kp": kp, "kd": kd, "gain_region": "warn"}}},
    }


def run(over: dict, seed: int, seconds: float, faults: list | None = None):
    r = LockstepRun(vehicle(over), bench(seed, faults), enable=list(DOFS))
    return r, r.run(seconds)


def test_reversed_thrust_is_physics_the_amplifier_does_not_see():
    truth = ThrusterTruth.of(
        Allocator(load_config("config/jhurov.toml").thrusters), ActuatorConfig()
    )
    i = np.array([2.0, -2.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(truth.step(i, 0.01), [20.0, -15.0, 20.0, 0.0, 0.0])
    truth.set_reversed(2, True)  # phases swapped: the rotor runs as under -i
    np.testing.assert_allclose(truth.step(i, 0.01), [20.0, -15.0, -15.0, 0.0, 0.0])
    assert truth.reversed == [2]
    truth.set_reversed(2, False)
    np.testing.assert_allclose(truth.step(i, 0.01), [20.0, -15.0, 20.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("over", "seed"), [(TABLE_VI, 1), (TABLE_VI, 2), (CAMPAIGN, 1), (HOLD, 1)], ids=str
)
def test_reversed_lateral_thruster_is_named_before_the_vehicle_is_off(over, seed, caplog):
    fault = [{"kind": "thruster_reversed", "node": LATERAL, "start_s": FAULT_T}]
    with caplog.at_level(logging.WARNING, logger="rovd"):
        faulty, rec = run(over, seed, FAULT_T + 8.0, fault)
    _, healthy = run(over, seed, FAULT_T + 8.0)
    d = faulty.daemon
    st = d.status()["thrust_check"]
    assert st["doubt"] is not None, "the reversed thruster was not found"
    assert st["doubt"]["thrusters"] == ["lateral"]
    assert st["doubt"]["dofs"] == ["x2", "x4"]
    # The daemon says so: a WARNING naming the thruster, its DOFs out with the reason.
    said_so = [r.getMessage() for r in caplog.records]
    named = [m for m in said_so if "lateral pushes the wrong way" in m]
    assert any(m.startswith("thrust check: thruster lateral") for m in named)
    assert any(m.startswith("x2 disabled: thruster lateral") for m in named)
    assert d.core.mode.value == "active" and d.core.enabled.tolist() == [True, False, True, False]
    # Detected from the fault's start on, before the true vehicle was 0.1 m or 2° from where
    # the same run without the fault is (the same seed: identical until the fault).
    t = rec["t"]
    said = st["doubt"]["since"] + d.cfg.daemon.thrust_check.hold_s
    assert FAULT_T < said < FAULT_T + 4.0
    upto = (t >= FAULT_T) & (t <= said + 0.011)  # the next tick sends zero force on x2, x4
    off = rec["eta"][upto] - healthy["eta"][upto]
    assert np.hypot(off[:, 0], off[:, 1]).max() < 0.1
    assert np.degrees(np.abs(off[:, 3])).max() < 2.0
    assert np.all(rec["tau"][t > said + 0.02][:, [1, 3]] == 0.0)  # x2, x4: zero force after


def test_the_verdict_is_in_every_reply_and_the_operator_reset_clears_it():
    import json

    from rovd.ops.handler import CommandHandler

    fault = [{"kind": "thruster_reversed", "node": LATERAL, "start_s": 8.0}]
    r, _ = run(HOLD, 1, 16.0, fault)
    d = r.daemon
    h = CommandHandler(d, d.cfg.ops)
    now = d._prev_now
    state = d.estimator.state(now)

    def cmd(**body):
        return h.handle(json.dumps(body), state, now)

    st = cmd(cmd="status")["state"]
    assert set(st["dof_faults"]) == {"x2", "x4"}
    assert "thruster lateral pushes the wrong way" in st["dof_faults"]["x2"]
    assert st["daemon"]["thrust_check"]["doubt"]["thrusters"] == ["lateral"]
    refused = cmd(cmd="enable", dofs="x2")
    assert not refused["ok"] and "x2: thruster lateral" in refused["error"]["message"]
    assert cmd(cmd="reset")["ok"]
    assert cmd(cmd="enable", dofs="x2,x4")["ok"]
    st = cmd(cmd="status")["state"]
    assert st["dof_faults"] == {} and st["daemon"]["thrust_check"]["doubt"] is None
    assert d.core.enabled.all()


FALSE_ALARM_RUNS = [
    *[(f"table-vi-seed{s}", TABLE_VI, s, 60.0) for s in (1, 2, 3)],
    *[(f"campaign-seed{s}", CAMPAIGN, s, 60.0) for s in (1, 4)],
    *[(f"hold-seed{s}", HOLD, s, 60.0) for s in (1, 2)],
    *[
        (f"gains-{k}-{law}", gains(kp, kd, law), 1, 48.0)
        for k, (kp, kd) in TABLE_XI.items()
        for law in ("PD", "NL")
    ],
]


@pytest.mark.parametrize(
    ("over", "seed", "seconds"),
    [r[1:] for r in FALSE_ALARM_RUNS],
    ids=[r[0] for r in FALSE_ALARM_RUNS],
)
def test_no_false_alarm_on_the_papers_trajectories(over, seed, seconds):
    r, rec = run(over, seed, seconds)
    d = r.daemon
    assert d.status()["thrust_check"]["doubt"] is None
    first = int(np.argmax(rec["active"]))
    assert rec["active"][first:].all()
    assert d.core.enabled.all()


def test_the_bench_reverses_a_thruster_from_its_config_its_cli_and_its_control_socket(tmp_path):
    from rovd.hil.bench import Bench
    from rovd.hil.config import parse_fault
    from rovd.hil.faults.benchproc import FaultBench

    spec = parse_fault("thruster_reversed:3@10+5")
    assert spec == {"kind": "thruster_reversed", "start_s": 10.0, "duration_s": 5.0, "node": 3}
    veh = load_config("config/jhurov.toml")
    b = Bench(bench(1, [spec]), veh)
    b._apply_faults(9.9)
    assert b.thrust.reversed == []
    b._apply_faults(10.0)
    assert b.thrust.reversed == [2]  # node 3 is the third thruster, "lateral"
    b._apply_faults(15.0)
    assert b.thrust.reversed == []
    fb = FaultBench(bench(1), veh, tmp_path / "links", tmp_path / "control.sock")
    try:
        assert fb.handle({"op": "amp", "node": 3, "do": "reverse"})["ok"]
        assert fb.thrust.reversed == [2]
        assert fb.handle({"op": "amp", "node": 3, "do": "unreverse"})["ok"]
        assert fb.thrust.reversed == []
    finally:
        for p in [*fb.ports.values(), *b.ports.values()]:
            p.close()
