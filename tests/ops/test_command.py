"""Every command and every refusal of the command handler, against a real ControlCore."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from rovd import DOFS
from rovd.control.commands import GainRamp
from rovd.control.core import Mode
from rovd.ops.handler import CommandHandler
from rovd.ops.messages import command_schema

from .conftest import FakeDaemon, FakeState, make_cfg


def req(**body) -> str:
    return json.dumps(body)


def frozen_view(daemon: FakeDaemon, handler: CommandHandler) -> dict:
    """Everything a request could change, for before/after comparisons."""
    core, ctl = daemon.core, daemon.core.controller
    return copy.deepcopy(
        {
            "snapshot": handler.snapshot(),
            "cfg": core.cfg.model_dump(mode="json"),
            "refs": [id(r) for r in core.refs],
            "psi": ctl.psi.tolist(),
            "kp": ctl.kp.tolist(),
            "kd": ctl.kd.tolist(),
            "gamma": np.asarray(ctl.gamma).tolist(),
            "eps_eff": ctl.eps_eff.tolist(),
            "mode": core.mode.value,
            "ramping": [core.settings(d).ramping for d in DOFS],
        }
    )


def run_ticks(daemon, handler, state, t0: float, t1: float, dt: float = 0.01) -> list:
    """Step the core (and the handler's per-tick work) from t0 to t1; the τ of each tick."""
    taus = []
    t = t0
    while t < t1 - 1e-9:
        t += dt
        handler.tick(t)
        taus.append(daemon.core.step(t, dt, state).tau.copy())
    return taus


# ---- the commands ---------------------------------------------------------------------------


def test_status_reports_state_and_daemon(handler, state):
    r = handler.handle(req(cmd="status"), state, 0.0)
    assert r["ok"] and r["cmd"] == "status"
    assert r["state"]["mode"] == "off"
    assert r["state"]["daemon"]["ticks"] == 0
    assert r["state"]["dof"]["x1"]["law"] == "NL"
    assert r["state"]["dof"]["x3"]["kp"] == 600.0


def test_enable_disable_per_dof_and_all(handler, daemon, state):
    r = handler.handle(req(cmd="enable", dofs=["x1", "x3"]), state, 0.0)
    assert r["ok"] and r["state"]["enabled"] == ["x1", "x3"] and r["state"]["mode"] == "active"
    r = handler.handle(req(cmd="disable", dofs="x1"), state, 0.0)
    assert r["state"]["enabled"] == ["x3"]
    r = handler.handle(req(cmd="enable"), state, 0.0)
    assert r["state"]["enabled"] == ["x1", "x2", "x3", "x4"]
    r = handler.handle(req(cmd="disable", dofs="all"), state, 0.0)
    assert r["state"]["enabled"] == [] and r["state"]["mode"] == "off"


def test_enable_is_bumpless_from_the_state(handler, daemon):
    st = FakeState(x=np.array([1.0, -2.0, 3.0, 0.5]))
    handler.handle(req(cmd="enable"), st, 5.0)
    ref = [daemon.core.refs[i].sample(5.0) for i in range(4)]
    assert np.allclose([float(r.x) for r in ref], st.x)


def test_enable_refused_with_invalid_state_changes_nothing(handler, daemon):
    st = FakeState(valid=np.array([True, False, True, True]))
    before = frozen_view(daemon, handler)
    r = handler.handle(req(cmd="enable", dofs=["x1", "x2"]), st, 0.0)
    assert not r["ok"] and r["error"]["code"] == "refused" and r["error"]["field"] == "dofs"
    assert "x2" in r["error"]["message"]
    assert frozen_view(daemon, handler) == before


def test_enable_refused_without_a_state_estimate(handler):
    r = handler.handle(req(cmd="enable"), None, 0.0)
    assert r["error"]["code"] == "refused" and "state" in r["error"]["message"]


def test_estop_latches_until_reset(handler, daemon, state):
    handler.handle(req(cmd="enable"), state, 0.0)
    r = handler.handle(req(cmd="estop", reason="diver in the water"), state, 0.0)
    assert r["ok"] and r["state"]["mode"] == "fault"
    assert r["state"]["reason"] == "e-stop: diver in the water"
    assert not daemon.core.enabled.any()
    res = daemon.core.step(0.01, 0.01, state)
    assert np.all(res.currents == 0)
    r = handler.handle(req(cmd="enable"), state, 0.02)
    assert r["error"]["code"] == "refused" and "reset" in r["error"]["message"]
    assert daemon.core.mode is Mode.FAULT
    assert handler.handle(req(cmd="reset"), state, 0.03)["state"]["mode"] == "off"
    assert handler.handle(req(cmd="enable"), state, 0.04)["state"]["mode"] == "active"


def test_controller_switch_nl_to_anl_keeps_tau(handler, daemon, state):
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    taus = run_ticks(daemon, handler, state, 0.0, 2.0)
    r = handler.handle(req(cmd="controller", dofs="x1", law="ANL"), state, 2.0)
    assert r["ok"] and r["state"]["dof"]["x1"]["law"] == "ANL"
    # Ψ̂ starts from the model NL was using, so τ goes on without a step.
    assert r["state"]["dof"]["x1"]["psi"] == list(daemon.cfg.vehicle.model["x1"].psi)
    after = run_ticks(daemon, handler, state, 2.0, 2.01)
    assert abs(after[0][0] - taus[-1][0]) < 0.05 * (abs(taus[-1][0]) + 1.0)
    assert daemon.core.cfg.control.dof["x1"].controller == "ANL"


def test_controller_pd_then_adaptive_starts_from_zero(handler, daemon, state):
    handler.handle(req(cmd="controller", dofs="all", law="PD"), state, 0.0)
    r = handler.handle(req(cmd="controller", dofs=["x2"], law="εANL"), state, 0.0)
    assert r["state"]["dof"]["x2"]["law"] == "εANL"
    assert r["state"]["dof"]["x2"]["psi"] == [0.0, 0.0, 0.0, 0.0]
    assert daemon.core.controller.eps_eff[1] == 1.0  # εANL uses the configured ε
    assert r["state"]["dof"]["x1"]["law"] == "PD"


def _off_target(handler, daemon, setpoint: float = 0.2):
    """x1 enabled with its reference settled 0.2 m from a vehicle held at 0."""
    st = FakeState()
    handler.handle(
        req(cmd="trajectory", dof="x1", spec={"kind": "hold", "setpoint": setpoint}), st, 0.0
    )
    handler.handle(req(cmd="enable", dofs="x1"), st, 0.0)
    run_ticks(daemon, handler, st, 0.0, 10.0)
    return st


def test_gains_ramp_so_tau_does_not_jump(handler, daemon):
    st = _off_target(handler, daemon)
    taus = run_ticks(daemon, handler, st, 10.0, 10.1)
    # Table XI's set A, inside the region (the higher sets C, D are not: see test_stability).
    r = handler.handle(req(cmd="gains", dof="x1", kp=250.0, kd=141.4), st, 10.1)
    assert r["ok"] and r["state"]["dof"]["x1"]["ramping"]
    taus += run_ticks(daemon, handler, st, 10.1, 12.0)
    steps = np.abs(np.diff([t[0] for t in taus]))
    jump = -250.0 * 0.2  # what an instant change of kp would add to τ_p
    assert steps.max() < 0.02 * abs(jump)
    assert taus[-1][0] == pytest.approx(taus[0][0] + jump, rel=1e-3)
    assert daemon.core.controller.kp[0] == 250.0 and daemon.core.controller.kd[0] == 141.4
    assert not daemon.core.settings("x1").ramping
    assert daemon.core.cfg.control.dof["x1"].kp == 250.0


def test_gains_without_ramp_do_jump(jhurov_path):
    """The control for the test above: with gain_ramp_s = 0 the same change steps τ."""
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None, gain_ramp_s=0.0)
    daemon = FakeDaemon(cfg)
    handler = CommandHandler(daemon, cfg.ops)
    st = _off_target(handler, daemon)
    taus = run_ticks(daemon, handler, st, 10.0, 10.1)
    assert handler.handle(req(cmd="gains", dof="x1", kp=250.0), st, 10.1)["ok"]
    taus += run_ticks(daemon, handler, st, 10.1, 10.2)
    assert np.abs(np.diff([t[0] for t in taus])).max() > 40.0  # 250 N/m x 0.2 m at once


def test_gains_gamma_eps_apply_at_once(handler, daemon, state):
    handler.handle(req(cmd="controller", dofs="x4", law="EANL"), state, 0.0)
    r = handler.handle(req(cmd="gains", dof="x4", gamma=[1.0, 2.0, 0.0, 3.0], eps=0.5), state, 0)
    assert r["state"]["dof"]["x4"]["gamma"] == [1.0, 2.0, 0.0, 3.0]
    assert daemon.core.controller.eps_eff[3] == 0.5
    assert np.allclose([g[3] for g in daemon.core.controller.params().gamma], [1.0, 2.0, 0.0, 3.0])


def test_trajectory_switch_is_continuous(handler, daemon, state):
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    run_ticks(daemon, handler, state, 0.0, 30.0)  # well into the sinusoid
    before = daemon.core.refs[0].sample(30.0)
    assert abs(float(before.v)) > 0.01  # moving, so continuity is a real check
    spec = {"kind": "move", "target": 1.5, "v_max": 0.3, "a_max": 0.2}
    r = handler.handle(req(cmd="trajectory", dof="x1", spec=spec), state, 30.0)
    assert r["ok"] and r["state"]["dof"]["x1"]["trajectory"]["target"] == 1.5
    after = daemon.core.refs[0].sample(30.0)
    for a, b in zip(before, after, strict=True):
        assert float(a) == pytest.approx(float(b), abs=1e-9)
    run_ticks(daemon, handler, state, 30.0, 80.0)
    assert float(daemon.core.refs[0].sample(80.0).x) == pytest.approx(1.5)


def test_trajectory_on_a_disabled_dof_is_used_at_enable(handler, daemon, state):
    spec = {"kind": "hold", "setpoint": 0.7}
    handler.handle(req(cmd="trajectory", dof="x3", spec=spec), state, 0.0)
    handler.handle(req(cmd="enable", dofs="x3"), state, 0.0)
    run_ticks(daemon, handler, state, 0.0, 60.0)
    assert float(daemon.core.refs[2].sample(60.0).x) == pytest.approx(0.7)


def test_sinusoid_trajectory_accepted(handler, daemon, state):
    spec = {"kind": "sinusoid", "amplitude": 0.3, "omega": 0.5}
    r = handler.handle(req(cmd="trajectory", dof="x2", spec=spec), state, 0.0)
    assert r["ok"] and r["state"]["dof"]["x2"]["trajectory"]["omega"] == 0.5


def test_params_get_set_reset(handler, daemon, state):
    handler.handle(req(cmd="controller", dofs="x1", law="AEL"), state, 0.0)
    r = handler.handle(req(cmd="params", action="set", dof="x1", psi=[1, 2, 3, 4]), state, 0.0)
    assert r["ok"] and r["state"]["dof"]["x1"]["psi"] == [1.0, 2.0, 3.0, 4.0]
    r = handler.handle(req(cmd="params"), state, 0.0)
    assert r["state"]["dof"]["x1"]["psi"] == [1.0, 2.0, 3.0, 4.0]
    r = handler.handle(req(cmd="params", action="reset"), state, 0.0)
    assert r["state"]["dof"]["x1"]["psi"] == [0.0, 0.0, 0.0, 0.0]  # psi0 of jhurov.toml


def test_params_save_and_load(jhurov_path, tmp_path, state):
    path = tmp_path / "estimates.json"
    cfg = make_cfg(
        jhurov_path, command_endpoint=None, telemetry_endpoint=None, params_file=str(path)
    )
    daemon = FakeDaemon(cfg)
    h = CommandHandler(daemon, cfg.ops)
    h.handle(req(cmd="controller", dofs="all", law="ANL"), state, 0.0)
    h.handle(req(cmd="params", action="set", dof="x3", psi=[1600, 1700, 0, -30]), state, 0.0)
    r = h.handle(req(cmd="params", action="save"), state, 0.0)
    assert r["ok"] and json.loads(path.read_text())["psi"]["x3"] == [1600, 1700, 0, -30]
    fresh = FakeDaemon(cfg)
    h2 = CommandHandler(fresh, cfg.ops)
    h2.handle(req(cmd="controller", dofs="all", law="ANL"), state, 0.0)
    r = h2.handle(req(cmd="params", action="load"), state, 0.0)
    assert r["ok"] and r["state"]["loaded"] == ["x1", "x2", "x3", "x4"]
    assert fresh.core.controller.psi[2].tolist() == [1600, 1700, 0, -30]


def test_params_load_refuses_a_bad_file_and_changes_nothing(jhurov_path, tmp_path, state):
    path = tmp_path / "estimates.json"
    path.write_text(json.dumps({"vehicle": "JHUROV", "psi": {"x1": [1, 2, 3, "x"]}}))
    cfg = make_cfg(
        jhurov_path, command_endpoint=None, telemetry_endpoint=None, params_file=str(path)
    )
    daemon = FakeDaemon(cfg)
    h = CommandHandler(daemon, cfg.ops)
    h.handle(req(cmd="controller", dofs="all", law="ANL"), state, 0.0)
    before = frozen_view(daemon, h)
    r = h.handle(req(cmd="params", action="load"), state, 0.0)
    assert r["error"]["code"] == "refused" and "psi.x1.3" in r["error"]["message"]
    assert frozen_view(daemon, h) == before


def test_config_is_the_running_config(handler, state):
    handler.handle(req(cmd="gains", dof="x2", kd=321.0), state, 0.0)
    r = handler.handle(req(cmd="config"), state, 0.0)
    assert r["state"]["config"]["control"]["dof"]["x2"]["kd"] == 321.0
    assert r["state"]["config"]["vehicle"]["name"] == "JHUROV"


# ---- refusals: every one changes nothing ----------------------------------------------------

BAD = [
    ("{not json", "bad_json", None),
    (b"\xff\xfe", "bad_json", None),
    ("[1, 2]", "bad_request", None),
    ('{"dofs": "x1"}', "bad_request", "cmd"),
    (req(cmd="fly"), "unknown_command", "cmd"),
    (req(cmd=7), "unknown_command", "cmd"),
    (req(cmd="status", extra=1), "bad_request", "extra"),
    (req(cmd="enable", dofs=["x1", "x5"]), "bad_request", "dofs.1"),
    (req(cmd="enable", dofs=[]), "bad_request", "dofs"),
    (req(cmd="disable", dofs=7), "bad_request", "dofs"),
    (req(cmd="gains", dof="x7", kp=1.0), "bad_request", "dof"),
    (req(cmd="gains", dof="x1", kp="500"), "bad_request", "kp"),
    (req(cmd="gains", dof="x1", kp=True), "bad_request", "kp"),
    ('{"cmd": "gains", "dof": "x1", "kp": NaN}', "bad_request", "kp"),
    ('{"cmd": "gains", "dof": "x1", "kd": Infinity}', "bad_request", "kd"),
    ('{"cmd": "gains", "dof": "x1", "kd": 1e999}', "bad_request", "kd"),
    (req(cmd="gains", dof="x1", kp=-5.0), "bad_request", "kp"),
    (req(cmd="gains", dof="x1", kp=0.0), "bad_request", "kp"),
    (req(cmd="gains", dof="x1", kp=1e9), "bad_request", "kp"),
    (req(cmd="gains", dof="x1", kd=-1), "bad_request", "kd"),
    (req(cmd="gains", dof="x1", eps=-0.1), "bad_request", "eps"),
    (req(cmd="gains", dof="x1", eps=1e4), "bad_request", "eps"),
    (req(cmd="gains", dof="x1", gamma=[1, 2, -3, 4]), "bad_request", "gamma.2"),
    (req(cmd="gains", dof="x1", gamma=[1, 2, 3]), "bad_request", "gamma"),
    (req(cmd="gains", dof="x1", gamma=[1, 2, 3, 4, 5]), "bad_request", "gamma"),
    (req(cmd="gains", dof="x1"), "bad_request", None),
    (req(cmd="controller", dofs="x1", law="PID"), "bad_request", "law"),
    (req(cmd="controller", dofs="x1"), "bad_request", "law"),
    (req(cmd="trajectory", dof="x1", spec={"kind": "spiral"}), "bad_request", "spec"),
    (
        req(cmd="trajectory", dof="x1", spec={"kind": "sinusoid", "amplitude": 0.5, "omega": -1}),
        "bad_request",
        "spec.omega",
    ),
    (
        req(cmd="trajectory", dof="x1", spec={"kind": "move", "target": 1.0, "v_max": 0.1}),
        "bad_request",
        "spec.a_max",
    ),
    (
        '{"cmd": "trajectory", "dof": "x1", "spec": {"kind": "hold", "setpoint": NaN}}',
        "bad_request",
        "spec.setpoint",
    ),
    (req(cmd="params", action="set", dof="x1"), "bad_request", "psi"),
    (req(cmd="params", action="set", psi=[1, 2, 3, 4]), "bad_request", "dof"),
    (req(cmd="params", action="burn"), "bad_request", "action"),
    (req(cmd="params", action="save"), "refused", "action"),  # no params_file configured
    (req(cmd="params", action="set", dof="x1", psi=[1, 2, 3, 4]), "refused", "dof"),  # NL
    (req(cmd="status", seq=-1), "bad_request", "seq"),
    (req(cmd="status", seq=1.5), "bad_request", "seq"),
]


@pytest.mark.parametrize(("raw", "code", "field"), BAD)
def test_bad_request_is_refused_and_changes_nothing(handler, daemon, state, raw, code, field):
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)  # a live state to disturb
    before = frozen_view(daemon, handler)
    r = handler.handle(raw, state, 0.0)
    assert r["ok"] is False
    assert r["error"]["code"] == code
    assert r["error"]["field"] == field
    assert r["error"]["message"]
    if field and code != "refused":  # a refusal names the value (x1), not the key
        assert r["error"]["message"].startswith(field.split(".")[0])
    assert frozen_view(daemon, handler) == before
    run_ticks(daemon, handler, state, 0.0, 0.05)  # and nothing pending takes effect later
    assert handler.snapshot()["dof"] == before["snapshot"]["dof"]


def test_params_on_an_enabled_dof_refused(handler, daemon, state):
    handler.handle(req(cmd="controller", dofs="x1", law="ANL"), state, 0.0)
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    before = frozen_view(daemon, handler)
    r = handler.handle(req(cmd="params", action="reset", dof="x1"), state, 0.0)
    assert r["error"] == {
        "code": "refused",
        "field": "dof",
        "message": "x1 is enabled: disable it first (a new Ψ̂ steps τ)",
    }
    assert frozen_view(daemon, handler) == before


# ---- sequence numbers -------------------------------------------------------------------------


def test_replayed_and_stale_requests_refused(handler, daemon, state):
    op = {"client": "op", "session": "op-session-1"}
    assert handler.handle(req(cmd="enable", dofs="x1", seq=10, **op), state, 0)["ok"]
    before = frozen_view(daemon, handler)
    r = handler.handle(req(cmd="disable", seq=10, **op), state, 0.0)  # replay
    assert r["error"]["code"] == "stale_seq" and r["error"]["field"] == "seq"
    r = handler.handle(req(cmd="disable", seq=3, **op), state, 0.0)  # stale
    assert r["error"]["code"] == "stale_seq"
    assert frozen_view(daemon, handler) == before
    # Another session has its own sequence, even under the same client name.
    other = {"client": "op", "session": "op-session-2"}
    assert handler.handle(req(cmd="gains", dof="x2", kd=300.0, seq=1, **other), state, 0)["ok"]
    assert handler.handle(req(cmd="disable", seq=11, **op), state, 0.0)["ok"]


def test_require_seq(jhurov_path, state):
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None, require_seq=True)
    h = CommandHandler(FakeDaemon(cfg), cfg.ops)
    assert h.handle(req(cmd="enable"), state, 0.0)["error"]["code"] == "missing_seq"
    assert h.handle(req(cmd="status"), state, 0.0)["ok"]  # reading needs no seq
    r = h.handle(req(cmd="enable", seq=1), state, 0.0)  # a seq counts within a session
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == "session"
    assert h.handle(req(cmd="enable", session="console-1", seq=1), state, 0.0)["ok"]
    # The operator can always e-stop: no seq needed, even here.
    assert h.handle(req(cmd="estop"), state, 0.0)["state"]["mode"] == "fault"


# ---- operator heartbeat ---------------------------------------------------------------------


@pytest.mark.parametrize("action", ["hold", "disable"])
def test_heartbeat_loss_triggers_the_action_once(jhurov_path, action):
    cfg = make_cfg(
        jhurov_path,
        command_endpoint=None,
        telemetry_endpoint=None,
        heartbeat={"timeout_s": 0.5, "action": action},
    )
    daemon = FakeDaemon(cfg)
    h = CommandHandler(daemon, cfg.ops)
    st = FakeState()
    h.handle(req(cmd="enable", dofs="x1"), st, 0.0)
    run_ticks(daemon, h, st, 0.0, 20.0)  # no heartbeat yet: the link is not armed
    assert daemon.core.mode is Mode.ACTIVE and not h.heartbeat_lost
    h.handle(req(cmd="heartbeat"), st, 20.0)
    run_ticks(daemon, h, st, 20.0, 20.4)
    assert not h.heartbeat_lost
    ref_before = daemon.core.refs[0]
    run_ticks(daemon, h, st, 20.4, 20.6)
    assert h.heartbeat_lost
    if action == "disable":
        assert daemon.core.mode is Mode.OFF and not daemon.core.enabled.any()
    else:
        assert daemon.core.mode is Mode.ACTIVE and daemon.core.refs[0] is not ref_before
        run_ticks(daemon, h, st, 20.6, 40.0)
        r = daemon.core.refs[0].sample(40.0)
        assert float(r.v) == 0.0  # stopped and holding
    status = h.handle(req(cmd="status"), st, 40.0)["state"]["heartbeat"]
    assert status["lost"] and status["seen"]


# ---- the published schema --------------------------------------------------------------------


def test_published_schema_is_current(root):
    published = json.loads((root / "docs" / "command_schema.json").read_text())
    assert published == json.loads(json.dumps(command_schema()))


def test_gain_ramp_ends_exactly_on_a_tiny_gain():
    """Found by the fuzzer: kp0 + a*(kp1 - kp0) cancels to 0 for kp1 tiny beside kp0, and a
    later gains request failed on kp = 0. (The ramp itself, beside the command path: the
    stability region may refuse a kp that small, with no restoring force left.)"""
    ramp = GainRamp(0.0, 1.0, 2000.0, 5e-324, 100.0, 100.0)
    assert ramp.at(1.0) == (5e-324, 100.0, True)
    assert all(ramp.at(t)[0] > 0 for t in np.linspace(0.0, 1.0, 101))
