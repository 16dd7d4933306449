"""rovctl against live Operations (a thread running the server and a tick loop)."""

from __future__ import annotations

import asyncio
import json
import threading
import time

import pytest

from rovd.cli import rovctl
from rovd.cli.client import Client
from rovd.ops.operations import Operations
from rovd.ops.sdnotify import SdNotifier

from .conftest import FakeDaemon, FakeState, make_cfg


class Live:
    """Operations on ipc:// endpoints in a background event loop, ticking every 2 ms."""

    def __init__(self, jhurov_path, tmp_path):
        self.cmd = f"ipc://{tmp_path}/cmd.sock"
        self.tel = f"ipc://{tmp_path}/tel.sock"
        cfg = make_cfg(jhurov_path, command_endpoint=self.cmd, telemetry_endpoint=self.tel)
        self.daemon = FakeDaemon(cfg)
        self.ops = Operations(self.daemon, cfg, notifier=SdNotifier(None))
        self.started = threading.Event()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    async def _main(self) -> None:
        await self.ops.start()
        self.started.set()
        state, t = FakeState(), 0.0
        while not self.stop.is_set():
            t += 0.01
            self.ops.before_tick(state, t)
            res = self.daemon.core.step(t, 0.01, state)
            self.ops.after_tick(res, state, 1e-4, 0, 1e-5, [])
            await asyncio.sleep(0.002)
        self.ops.stopping("test over")
        await self.ops.close()


@pytest.fixture
def live(jhurov_path, tmp_path):
    lv = Live(jhurov_path, tmp_path)
    lv.thread.start()
    assert lv.started.wait(10)
    yield lv
    lv.stop.set()
    lv.thread.join(10)


def ctl(live, *args: str) -> int:
    return rovctl.main(["--endpoint", live.cmd, "--telemetry", live.tel, "--timeout", "5", *args])


def test_status_table(live, capsys):
    assert ctl(live, "status") == 0
    out = capsys.readouterr().out
    assert out.startswith("mode off (not enabled); enabled: none")
    assert "x3   off  NL" in out and "sin A=0.2" in out


def test_drive_a_session(live, capsys):
    assert ctl(live, "enable", "x1,x2") == 0
    assert "enabled: x1,x2" in capsys.readouterr().out
    assert ctl(live, "controller", "x1", "ANL") == 0
    assert ctl(live, "gains", "x2", "--kp", "700", "--gamma", "1,2,0,3") == 0
    assert ctl(live, "traj", "x1", "move", "1.0", "--v-max", "0.2", "--a-max", "0.1") == 0
    assert ctl(live, "traj", "x2", "hold") == 0
    assert ctl(live, "traj", "x3", "sinusoid", "0.1", "0.5", "--phase", "0.3") == 0
    capsys.readouterr()
    assert ctl(live, "--json", "status") == 0
    st = json.loads(capsys.readouterr().out)["state"]
    assert st["dof"]["x1"]["law"] == "ANL"
    assert st["dof"]["x2"]["gamma"] == [1.0, 2.0, 0.0, 3.0]
    assert st["dof"]["x1"]["trajectory"]["target"] == 1.0
    assert st["dof"]["x3"]["trajectory"]["phase"] == 0.3
    assert ctl(live, "params") == 0
    assert ctl(live, "estop", "test", "stop") == 0
    assert "mode fault (e-stop: test stop)" in capsys.readouterr().out
    assert ctl(live, "enable") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rovctl: refused (refused): in fault (e-stop: test stop); reset first"]
    assert ctl(live, "reset") == 0
    assert ctl(live, "heartbeat", "--once") == 0
    capsys.readouterr()
    assert ctl(live, "config") == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["vehicle"]["name"] == "JHUROV" and cfg["control"]["dof"]["x2"]["kp"] == 700.0


def test_refused_request_is_one_line_and_nonzero(live, capsys):
    assert ctl(live, "gains", "x1", "--kp", "-3") == 1
    cap = capsys.readouterr()
    assert (
        cap.err == "rovctl: refused (bad_request): kp: Input should be greater than 0 (got -3.0)\n"
    )
    assert cap.out == ""
    assert ctl(live, "controller", "x9", "PD") == 1
    assert "dofs.0" in capsys.readouterr().err


def test_watch_prints_live_records(live, capsys):
    assert ctl(live, "enable", "x4") == 0
    capsys.readouterr()
    assert ctl(live, "watch", "--count", "2") == 0
    out = capsys.readouterr().out
    assert out.count("mode active") == 2 and "currents [A]:" in out and "x4   on" in out
    assert ctl(live, "--json", "watch", "--count", "3") == 0
    recs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(recs) == 3 and all(r["enabled"][3] for r in recs)


def test_missing_daemon_is_one_line_exit_3(tmp_path, capsys):
    code = rovctl.main(["--endpoint", f"ipc://{tmp_path}/none.sock", "status"])
    assert code == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is rovd running?" in err


def test_bad_command_line_values(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        rovctl.main(["--endpoint", f"ipc://{tmp_path}/x.sock", "gains", "x1", "--gamma", "1,2"])
    assert e.value.code == 2
    assert "--gamma: needs 4 values" in capsys.readouterr().err


def test_sinusoid_without_offset_is_sent_without_one(live, capsys):
    a = rovctl.build_parser().parse_args(["traj", "x3", "sinusoid", "0.2", "0.524"])
    assert "offset" not in rovctl.build_request(a)["spec"]
    a = rovctl.build_parser().parse_args(["traj", "x3", "sinusoid", "0.2", "0.5", "--offset", "2"])
    assert rovctl.build_request(a)["spec"]["offset"] == 2.0
    # And the daemon runs it about where x3 is, enabled or not.
    assert ctl(live, "enable", "x3") == 0
    assert ctl(live, "traj", "x3", "sinusoid", "0.2", "0.524") == 0
    capsys.readouterr()
    assert ctl(live, "--json", "status") == 0
    assert json.loads(capsys.readouterr().out)["state"]["dof"]["x3"]["trajectory"]["offset"] is None


def test_seq_does_not_follow_the_wall_clock(live, monkeypatch):
    """A backward step of the wall clock between two rovctl runs locks nobody out."""
    real_ns, real_t = time.time_ns, time.time
    assert ctl(live, "heartbeat", "--once") == 0
    monkeypatch.setattr(time, "time_ns", lambda: real_ns() - 3600 * 10**9)
    monkeypatch.setattr(time, "time", lambda: real_t() - 3600.0)
    assert ctl(live, "heartbeat", "--once") == 0
    assert ctl(live, "enable", "x1") == 0
    assert ctl(live, "estop") == 0


def test_each_client_is_a_session_counting_from_one(monkeypatch):
    sent = []

    class Sock:
        def connect(self, ep):
            pass

        def send(self, data):
            sent.append(json.loads(data))

        def poll(self, ms):
            return 1

        def recv(self):
            return b'{"ok": true}'

        def close(self, linger=0):
            pass

    c = Client("tcp://127.0.0.1:1", 1.0, None)
    monkeypatch.setattr(c, "_socket", lambda kind: Sock())
    for _ in range(3):
        c.request({"cmd": "heartbeat"})
    c.close()
    d = Client("tcp://127.0.0.1:1", 1.0, None)
    assert [m["seq"] for m in sent] == [1, 2, 3]
    assert len({m["session"] for m in sent}) == 1 and sent[0]["session"] != d.session
    d.close()


def test_options_after_the_command_name(live, capsys):
    # `rovctl status --json` as well as `rovctl --json status`; a global option given before
    # the command is not reset by the command's own (absent) copy of it.
    assert rovctl.main(["--endpoint", live.cmd, "status", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    assert rovctl.main(["status", "--endpoint", live.cmd, "--timeout", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    a = rovctl.build_parser().parse_args(["--json", "--timeout", "7", "traj", "x1", "hold"])
    assert a.json is True and a.timeout == 7.0
    a = rovctl.build_parser().parse_args(["traj", "x1", "hold", "0.5", "--json"])
    assert a.json is True and a.setpoint == 0.5 and a.timeout == 2.0


def test_every_command_has_help_and_the_exit_codes(capsys):
    parser = rovctl.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, rovctl.argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    assert set(helps) == set(sub.choices) and all(helps.values())
    with pytest.raises(SystemExit):
        parser.parse_args(["status", "--help"])
    assert "exit status: 0 done" in capsys.readouterr().out


def test_gains_outside_the_stability_region_are_refused_with_the_bound(live, capsys):
    """The finding's command: within the typo guards (<= 1e5), outside the region."""
    assert ctl(live, "gains", "x1", "--kp", "1e5", "--kd", "1e5") == 1
    cap = capsys.readouterr()
    assert cap.err.startswith("rovctl: refused (refused): gains: x1: outside the stability region")
    assert cap.out == ""
    assert ctl(live, "--json", "status") == 0
    st = json.loads(capsys.readouterr().out)["state"]
    assert st["dof"]["x1"]["kp"] == 500.0  # nothing changed
    assert 500.0 < st["gain_limits"]["x1"]["kp_max"] < 1e5
