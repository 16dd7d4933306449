"""Hostile and broken requests against the handler: nested, huge, duplicated, forged sequence
numbers, unrealisable trajectories, changes that fail half-way. Each gets a reply and changes
nothing; the operator can always e-stop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rovd.control import commands as commands_module
from rovd.control.core import Mode
from rovd.ops.handler import CommandHandler
from rovd.ops.messages import MAX_REQUEST_BYTES, parse_request

from .conftest import FakeDaemon, FakeState, make_cfg
from .test_command import frozen_view, req, run_ticks

HOSTILE = [
    (b"[" * 5000, "bad_request"),
    (b"{" * 5000, "bad_request"),
    (b'{"a":' * 5000, "bad_request"),
    (b'{"cmd": "status", "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "too_large"),
    (b'{"cmd": "status"}' + b" " * MAX_REQUEST_BYTES, "too_large"),
    (b'{"cmd": "status", "seq": 1' + b"0" * 5000 + b"}", "bad_json"),  # over-long integer
    (b'{"cmd": "status", "client": "' + "é".encode() * 100 + b'"}', "bad_request"),
    (b'{"cmd": "\\ud800"}', "unknown_command"),
    (b'{"cmd": ["status"]}', "unknown_command"),
    (b"\x00\x01\x02", "bad_json"),
    (b"", "bad_json"),
    (b"null", "bad_request"),
    (b'"status"', "bad_request"),
]


@pytest.mark.parametrize(("raw", "code"), HOSTILE)
def test_any_input_gets_a_reply_and_changes_nothing(handler, daemon, state, raw, code):
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    before = frozen_view(daemon, handler)
    r = handler.handle(raw, state, 0.0)
    assert r["ok"] is False and r["error"]["code"] == code and r["error"]["message"]
    assert len(r["error"]["message"]) < 400  # an echo of the input stays short
    assert frozen_view(daemon, handler) == before


def test_nested_brackets_leave_the_handler_working(handler, state):
    for raw in (b"[" * 5000, b"[" * 50_000):
        assert handler.handle(raw, state, 0.0)["error"]["code"] == "bad_request"
    assert handler.handle(req(cmd="estop"), state, 0.0)["state"]["mode"] == "fault"


@pytest.mark.parametrize(
    ("raw", "field"),
    [
        ('{"cmd": "gains", "dof": "x1", "kp": 1.0, "kp": 1e4}', "kp"),
        ('{"cmd": "enable", "cmd": "disable"}', "cmd"),
        ('{"cmd": "trajectory", "dof": "x1", "spec": {"kind": "hold", "kind": "move"}}', "kind"),
    ],
)
def test_a_key_given_twice_is_refused(handler, daemon, state, raw, field):
    before = frozen_view(daemon, handler)
    r = handler.handle(raw, state, 0.0)
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == field
    assert "twice" in r["error"]["message"]
    assert frozen_view(daemon, handler) == before


@pytest.mark.parametrize("enabled", [False, True])
@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"kind": "sinusoid", "amplitude": 1e300, "omega": 0.5}, "spec.amplitude"),
        ({"kind": "sinusoid", "amplitude": 0.5, "omega": 1e300}, "spec.omega"),
        ({"kind": "sinusoid", "amplitude": 0.5, "omega": 0.5, "offset": 1e300}, "spec.offset"),
        ({"kind": "hold", "setpoint": 1e300}, "spec.setpoint"),
        ({"kind": "move", "target": 1e300, "v_max": 0.1, "a_max": 0.1}, "spec.target"),
        ({"kind": "move", "target": 1.0, "v_max": 1e300, "a_max": 0.1}, "spec.v_max"),
    ],
)
def test_absurd_trajectories_refused_not_internal(handler, daemon, state, enabled, spec, field):
    if enabled:
        handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    before = frozen_view(daemon, handler)
    r = handler.handle(req(cmd="trajectory", dof="x1", spec=spec), state, 0.0)
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == field
    assert frozen_view(daemon, handler) == before


def test_unrealisable_reference_refused_and_changes_nothing(handler, daemon, state, monkeypatch):
    """Whatever slips past the bounds and fails to build is refused, not applied half-way."""
    handler.handle(req(cmd="enable", dofs="x3"), state, 0.0)
    before = frozen_view(daemon, handler)

    def broken(*a, **k):
        raise OverflowError("math range error")

    monkeypatch.setattr("rovd.control.references.Move", broken)
    spec = {"kind": "hold", "setpoint": 3.0}
    r = handler.handle(req(cmd="trajectory", dof="x3", spec=spec), state, 1.0)
    assert r["error"]["code"] == "refused" and r["error"]["field"] == "spec"
    assert frozen_view(daemon, handler) == before


# ---- sinusoid without an offset ---------------------------------------------------------------


def test_sinusoid_without_offset_on_an_enabled_dof_is_centred_where_it_is(handler, daemon):
    st = FakeState(x=np.array([0.0, 0.0, 2.1, 0.0]))
    handler.handle(req(cmd="trajectory", dof="x3", spec={"kind": "hold"}), st, 0.0)
    handler.handle(req(cmd="enable", dofs="x3"), st, 0.0)
    spec = {"kind": "sinusoid", "amplitude": 0.2, "omega": 0.524}
    r = handler.handle(req(cmd="trajectory", dof="x3", spec=spec), st, 1.0)
    assert r["ok"], r
    assert r["state"]["dof"]["x3"]["trajectory"]["offset"] is None
    ref = daemon.core.refs[2]
    xs = [float(ref.sample(t).x) for t in np.arange(ref.switch_t, ref.switch_t + 13.0, 0.05)]
    assert min(xs) == pytest.approx(1.9, abs=1e-3) and max(xs) == pytest.approx(2.3, abs=1e-3)


def test_refused_trajectory_is_not_kept(handler, daemon, state, monkeypatch):
    """A trajectory refused inside must not linger in status/config, nor run at the next
    enable (it did: the spec was stored before the reference failed)."""
    spec = {"kind": "hold", "setpoint": 2.0}  # inside the depth band
    handler.handle(req(cmd="trajectory", dof="x3", spec=spec), state, 0.0)
    handler.handle(req(cmd="enable", dofs="x3"), state, 0.0)
    before = frozen_view(daemon, handler)

    def broken(*a, **k):
        raise ValueError("simulated failure")

    monkeypatch.setattr(commands_module, "build_reference", broken)
    sin = {"kind": "sinusoid", "amplitude": 0.3, "omega": 0.5}
    r = handler.handle(req(cmd="trajectory", dof="x3", spec=sin), state, 1.0)
    assert not r["ok"]
    monkeypatch.undo()
    assert frozen_view(daemon, handler) == before
    assert handler.snapshot()["dof"]["x3"]["trajectory"] == spec
    handler.handle(req(cmd="disable", dofs="x3"), state, 2.0)
    handler.handle(req(cmd="enable", dofs="x3"), state, 3.0)
    run_ticks(daemon, handler, state, 3.0, 40.0)
    assert float(daemon.core.refs[2].sample(40.0).v) == 0.0  # still holding, no sinusoid


# ---- transactions ------------------------------------------------------------------------------


def test_a_change_failing_half_way_is_undone(handler, daemon, state, monkeypatch):
    """``controller x1,x2`` where x2 fails after x1 was switched: x1 is switched back."""
    handler.handle(req(cmd="enable", dofs="x1"), state, 0.0)
    before = frozen_view(daemon, handler)
    real = daemon.core.set_law

    def flaky(dof, law):
        if dof == "x2":
            raise RuntimeError("simulated failure")
        real(dof, law)

    monkeypatch.setattr(daemon.core, "set_law", flaky)
    r = handler.handle(req(cmd="controller", dofs=["x1", "x2"], law="ANL"), state, 0.0)
    assert r["error"]["code"] == "internal"
    assert frozen_view(daemon, handler) == before
    assert handler.snapshot()["dof"]["x1"]["law"] == "NL"


def test_an_enable_failing_half_way_is_undone(handler, daemon, state, monkeypatch):
    before = frozen_view(daemon, handler)
    real = commands_module.build_reference
    calls = []

    def flaky(*a, **k):
        calls.append(a)
        if len(calls) == 3:  # x3, after x1 and x2 were enabled
            raise ZeroDivisionError("simulated failure")
        return real(*a, **k)

    monkeypatch.setattr(commands_module, "build_reference", flaky)
    r = handler.handle(req(cmd="enable", dofs="all"), state, 0.0)
    assert not r["ok"]
    assert frozen_view(daemon, handler) == before
    assert daemon.core.mode is Mode.OFF and not daemon.core.enabled.any()
    assert np.all(daemon.core.step(0.01, 0.01, state).currents == 0)


# ---- sequence numbers --------------------------------------------------------------------------


def test_one_forged_seq_locks_nobody_out(handler, state):
    # The attack of the report: a huge seq under rovctl's client name.
    forged = req(cmd="status", client="rovctl:root@vm", seq=10**18)
    assert handler.handle(forged, state, 0.0)["error"]["field"] in ("seq", "session")
    forged = req(cmd="status", client="rovctl:root@vm", session="guessed-id", seq=2**31 - 1)
    assert handler.handle(forged, state, 0.0)["ok"]  # read-only: never advances a session
    forged = req(cmd="heartbeat", client="rovctl:root@vm", session="guessed-id", seq=2**31 - 1)
    assert handler.handle(forged, state, 0.0)["ok"]  # that session is now used up ...
    # ... but every other session, under the same client name, goes on.
    me = {"client": "rovctl:root@vm", "session": "0123456789abcdef"}
    assert handler.handle(req(cmd="enable", dofs="x1", seq=1, **me), state, 0.0)["ok"]
    assert handler.handle(req(cmd="disable", seq=2, **me), state, 0.0)["ok"]


@pytest.mark.parametrize("seq", [0, -1, 2**31, 10**30])
def test_absurd_seq_refused(handler, daemon, state, seq):
    before = frozen_view(daemon, handler)
    r = handler.handle(req(cmd="enable", session="console-1", seq=seq), state, 0.0)
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == "seq"
    assert frozen_view(daemon, handler) == before


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"seq": 10**30},
        {"seq": -5},
        {"session": "s", "seq": 0},
        {"client": "rovctl:root@vm", "session": "console-1", "seq": 1},  # stale below
        # a malformed body does not take the e-stop away either
        {"reason": "x" * 500},
        {"reason": 5},
        {"seq": "abc"},
        {"bogus": True, "session": ["no"]},
    ],
)
def test_estop_accepted_whatever_its_seq(jhurov_path, state, extra):
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None, require_seq=True)
    daemon = FakeDaemon(cfg)
    h = CommandHandler(daemon, cfg.ops)
    assert h.handle(req(cmd="enable", dofs="x1", session="console-1", seq=5), state, 0.0)["ok"]
    r = h.handle(req(cmd="estop", **extra), state, 0.0)
    assert r["ok"] and r["state"]["mode"] == "fault"
    assert np.all(daemon.core.step(0.01, 0.01, state).currents == 0)
    # and it neither used up nor moved the session
    assert h.sessions.last("console-1") == 5


def test_read_only_and_refused_requests_do_not_advance_seq(handler, state):
    s = {"session": "console-1"}
    assert handler.handle(req(cmd="status", seq=50, **s), state, 0.0)["ok"]
    assert handler.handle(req(cmd="config", seq=60, **s), state, 0.0)["ok"]
    handler.handle(req(cmd="estop"), state, 0.0)
    r = handler.handle(req(cmd="enable", seq=1, **s), state, 0.0)  # refused: in fault
    assert r["error"]["code"] == "refused"
    r = handler.handle(req(cmd="gains", dof="x1", kp=-1.0, seq=1, **s), state, 0.0)
    assert r["error"]["code"] == "bad_request"
    assert handler.handle(req(cmd="reset", seq=1, **s), state, 0.0)["ok"]  # seq 1 still free
    assert handler.handle(req(cmd="reset", seq=1, **s), state, 0.0)["error"]["code"] == (
        "stale_seq"
    )


def test_session_table_is_bounded(jhurov_path, state):
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None, max_sessions=3)
    h = CommandHandler(FakeDaemon(cfg), cfg.ops)
    for k in range(100):
        assert h.handle(req(cmd="heartbeat", session=f"session-{k:04d}", seq=1), state, 0)["ok"]
    assert len(h.sessions) == 3
    assert h.sessions.last("session-0099") == 1 and h.sessions.last("session-0000") is None


def test_two_queued_changes_with_one_seq(handler):
    """Admission reserves a seq: the second of two identical queued requests is a replay."""
    raw = req(cmd="heartbeat", session="console-1", seq=7)
    first = handler.admit(raw)
    with pytest.raises(Exception, match="stale"):
        handler.admit(raw)
    handler.release(first, applied=False)  # refused at the tick: seq 7 is free again
    handler.admit(raw)


def test_parse_request_on_str_and_bytes():
    assert parse_request('{"cmd": "status"}').cmd == "status"
    assert parse_request(json.dumps({"cmd": "status"}).encode()).cmd == "status"
