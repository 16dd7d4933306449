"""The identification commands: structured refusals outside identification mode, a trial
started and shown in every reply, an e-stop ending it, and rovctl's requests."""

from __future__ import annotations

import json

from rovd.cli.rovctl import build_parser, build_request


def send(handler, state, now, **body):
    return handler.handle(json.dumps(body), state, now)


def test_identify_is_refused_with_a_structured_error_unless_the_mode_is_on(handler, state):
    assert send(handler, state, 0.0, cmd="enable", dofs="all")["ok"]
    r = send(handler, state, 0.1, cmd="identify", dof="x1", profile="surge")
    assert not r["ok"] and r["cmd"] == "identify"
    assert r["error"]["code"] == "refused" and r["error"]["field"] == "profile"
    assert "identification mode is off" in r["error"]["message"]
    st = send(handler, state, 0.2, cmd="status")["state"]
    assert st["identify"] == {
        "mode": False,
        "trial": None,
        "profiles": ["chirp", "heave", "surge", "sway", "yaw"],
    }


def test_a_trial_runs_in_identification_mode_and_an_e_stop_ends_it(handler, state):
    assert send(handler, state, 0.0, cmd="trajectory", dof="x4", spec={"kind": "hold"})["ok"]
    assert send(handler, state, 0.0, cmd="enable", dofs="all")["ok"]
    assert send(handler, state, 0.1, cmd="identify_mode", on=True)["state"]["identify"]["mode"]
    r = send(handler, state, 0.2, cmd="identify", dof="x4", profile="yaw")
    assert r["ok"], r
    trial = r["state"]["identify"]["trial"]
    assert trial["dof"] == "x4" and trial["profile"] == "yaw" and trial["kind"] == "thrust"
    assert trial["ends_t"] == 0.2 + 60.4
    r = send(handler, state, 0.3, cmd="identify", dof="x1", profile="surge")
    assert r["error"]["message"] == "a trial is running on x4 ('yaw')"
    r = send(handler, state, 0.4, cmd="estop", reason="diver in the water")
    st = r["state"]
    assert st["mode"] == "fault" and st["identify"]["trial"] is None
    assert st["identify"]["mode"] is False


def test_bad_identify_requests_name_their_field(handler, state):
    r = send(handler, state, 0.0, cmd="identify", dof="x1")
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == "profile"
    r = send(handler, state, 0.0, cmd="identify", dof="x1", profile="surge", stop=True)
    assert r["error"]["code"] == "bad_request"
    r = send(handler, state, 0.0, cmd="identify", dof="x1", profile="../../etc")
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == "profile"
    r = send(handler, state, 0.0, cmd="identify_mode", on="yes")
    assert r["error"]["code"] == "bad_request" and r["error"]["field"] == "on"
    r = send(handler, state, 0.0, cmd="identify", dof="x1", stop=True)
    assert r["error"]["message"] == "no identification trial running on x1"


def test_rovctl_builds_the_identify_requests():
    p = build_parser()

    def req(*argv):
        return build_request(p.parse_args(list(argv)))

    assert req("identify", "x1", "--profile", "surge") == {
        "cmd": "identify",
        "dof": "x1",
        "profile": "surge",
    }
    assert req("identify", "x3", "--stop") == {"cmd": "identify", "dof": "x3", "stop": True}
    assert req("identify-mode", "on") == {"cmd": "identify_mode", "on": True}
    assert req("identify-mode", "off") == {"cmd": "identify_mode", "on": False}


def test_rovctl_status_table_shows_the_mode_and_the_trial(handler, state):
    from rovd.cli.rovctl import render

    assert send(handler, state, 0.0, cmd="trajectory", dof="x4", spec={"kind": "hold"})["ok"]
    assert send(handler, state, 0.0, cmd="enable", dofs="all")["ok"]
    off = render(send(handler, state, 0.05, cmd="status"))
    assert "identification" not in off  # mode off, no trial: nothing to say
    on = render(send(handler, state, 0.1, cmd="identify_mode", on=True))
    assert "identification mode on; no trial" in on
    running = render(send(handler, state, 0.2, cmd="identify", dof="x4", profile="yaw"))
    assert "identification mode on; trial 'yaw' (thrust) on x4 until t=60.6" in running
