"""``rovd commission`` against the daemon on the lock-step bench: a correct vehicle passes, a
reversed thruster is found and named; the command goes through the real command handler and,
for the CLI, over a real socket."""

import json
import threading

import numpy as np
import pytest
import zmq
from rovd.hil.config import HilConfig, load_hil_config
from rovd.hil.lockstep import LockstepRun

from rovd import DOFS
from rovd.cli import commission as cli
from rovd.config import RovdConfig, deep_merge, load_config
from rovd.ops.handler import CommandHandler

HOLD = {"trajectory": {d: {"kind": "hold"} for d in DOFS}}
START = 10.0  # [s] the test starts once the vehicle holds station


class Bench:
    """The lock-step daemon and bench, stepped tick by tick, with the command handler."""

    def __init__(self, over: dict, faults: list | None = None, seed: int = 1, enable=DOFS):
        b, path = load_hil_config("config/hil.toml")
        vehicle = RovdConfig.model_validate(deep_merge(load_config(path).model_dump(), over))
        bench = HilConfig.model_validate({**b.model_dump(), "seed": seed, "faults": faults or []})
        self.run = LockstepRun(vehicle, bench, enable=list(enable))
        self.d = self.run.daemon
        self.handler = CommandHandler(self.d, self.d.cfg.ops)
        self.t_bench = 0.0
        self.now = 0.0

    def advance(self, seconds: float) -> None:
        r = self.run
        h = r.clock.period / r.substeps
        for _ in range(round(seconds / r.clock.period)):
            tick = r.clock.advance()
            self.d.step(tick)
            self.now = tick.now
            self.t_bench = r.advance_bench(np.asarray(r.backend.applied), self.t_bench, h)

    def command(self, body: dict) -> dict:
        state = self.d.estimator.state(self.now)
        return self.handler.handle(json.dumps(body), state, self.now)


def slot(j: int) -> float:
    """When thruster j's pulse starts, for a test started at START (the defaults)."""
    c = RovdConfig.model_validate(load_config("config/jhurov.toml").model_dump()).daemon
    c = c.commission
    return START + j * (c.settle_s + c.pulse_s + c.tail_s) + c.settle_s


def commission(b: Bench) -> dict:
    b.advance(START)
    assert b.command({"cmd": "commission", "action": "start"})["ok"]
    for _ in range(60):
        b.advance(1.0)
        rep = b.command({"cmd": "commission", "action": "status"})["state"]["commission"]
        if rep["state"] != "running":
            return rep
    raise AssertionError("the test did not end")


def verdicts(rep: dict) -> dict[str, str]:
    return {r["thruster"]: r["verdict"] for r in rep["results"]}


def test_a_correct_vehicle_passes():
    b = Bench(HOLD)
    rep = commission(b)
    v = verdicts(rep)
    assert rep["state"] == "done" and rep["passed"], rep
    assert v["aft_port"] == v["aft_starboard"] == v["lateral"] == "ok"
    # Heave at 5 A is below the depth filter's noise: never a verdict by chance.
    assert v["vertical_port"] in ("ok", "unclear") and v["vertical_starboard"] in ("ok", "unclear")
    for r in rep["results"]:
        if r["verdict"] == "ok":
            assert 0.5 <= r["gain"] <= 1.6
    assert b.d.core.mode.value == "active" and b.d.core.enabled.all()  # held throughout
    table = cli.render(rep)
    assert "lateral" in table and "PASS" in table


def test_a_reversed_thruster_is_found_and_named():
    # The online check is off here so that the test's own verdict is what names it (with the
    # check on, the lateral's DOFs are taken out first; see test_thrust_direction).
    over = deep_merge(HOLD, {"daemon": {"thrust_check": {"enabled": False}}})
    fault = [{"kind": "thruster_reversed", "node": 3, "start_s": slot(2) - 0.1}]
    rep = commission(Bench(over, fault))
    v = verdicts(rep)
    assert v["aft_port"] == v["aft_starboard"] == "ok"
    assert v["lateral"] == "reversed", rep
    lateral = next(r for r in rep["results"] if r["thruster"] == "lateral")
    assert lateral["gain"] < 0
    assert lateral["expected"][1] > 0 > lateral["measured"][1]  # sway: pushed +, moved -
    assert not rep["passed"]
    assert "reversed" in cli.render(rep) and "NOT PASSED" in cli.render(rep)


def test_commission_is_refused_unless_every_dof_holds():
    b = Bench(HOLD, enable=["x1"])
    b.advance(START)
    r = b.command({"cmd": "commission", "action": "start"})
    assert not r["ok"] and "every DOF enabled" in r["error"]["message"]
    assert b.command({"cmd": "commission"})["state"]["commission"] is None


@pytest.fixture
def served(tmp_path):
    """The lock-step daemon's command handler on a real ipc socket; every request advances
    the simulation by half a second first (the CLI polls every 0.5 s of its own time)."""
    b = Bench(HOLD)
    b.advance(START)
    endpoint = f"ipc://{tmp_path}/command.sock"
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REP)
    sock.bind(endpoint)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            if sock.poll(50):
                raw = sock.recv()
                b.advance(0.5)
                sock.send(json.dumps(b.command(json.loads(raw))).encode())

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    yield endpoint
    stop.set()
    th.join(2)
    sock.close(0)
    ctx.term()


def test_the_cli_runs_the_test_over_the_socket(served, capsys):
    from rovd.cli.app import main

    rc = main(["commission", "--endpoint", served, "--poll", "0.01", "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["state"] == "done" and rep["passed"]
    assert [r["thruster"] for r in rep["results"]][:3] == ["aft_port", "aft_starboard", "lateral"]
