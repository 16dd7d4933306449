"""rovctl's light path: ``estop``, ``reset`` and ``status`` take only the endpoints from the
configuration (found as every rovd command finds it), import neither pydantic nor numpy, and a
bad value elsewhere in the file never keeps an e-stop from being sent."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import zmq

from rovd.cli import rovctl
from rovd.config.endpoints import COMMAND_ENDPOINT, EndpointsError, read_endpoints

HEAVY = ("pydantic", "numpy", "rovd.config.base", "rovd.config.root", "rovd.control.core")


class Server:
    """A REP socket that answers every request ok and keeps what it got."""

    def __init__(self, tmp_path: Path):
        self.endpoint = f"ipc://{tmp_path}/cmd.sock"
        self.got: list[dict] = []
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.REP)
        self.sock.bind(self.endpoint)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            if self.sock.poll(20):
                req = json.loads(self.sock.recv())
                self.got.append(req)
                self.sock.send(json.dumps({"ok": True, "cmd": req["cmd"], "state": {}}).encode())

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.sock.close(linger=0)
        self.ctx.term()


@pytest.fixture
def server(tmp_path):
    s = Server(tmp_path)
    yield s
    s.close()


def config(tmp_path: Path, endpoint: str, rest: str = "") -> Path:
    p = tmp_path / "rovd.toml"
    p.write_text(f'[ops]\ncommand_endpoint = "{endpoint}"\n\n{rest}')
    return p


@pytest.mark.parametrize("via", ["--endpoint", "--config"])
@pytest.mark.parametrize(
    "command", [["estop", "diver", "in", "the", "water"], ["reset"], ["status"]]
)
def test_the_light_commands_import_neither_pydantic_nor_numpy(server, tmp_path, command, via):
    where = server.endpoint if via == "--endpoint" else str(config(tmp_path, server.endpoint))
    code = (
        "import json, sys\n"
        "from rovd.cli.rovctl import main\n"
        "rc = main(sys.argv[1:])\n"
        f"print(json.dumps([rc, [m for m in {HEAVY!r} if m in sys.modules]]))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, via, where, "--json", *command],
        capture_output=True,
        text=True,
        timeout=60,
    )
    rc, heavy = json.loads(r.stdout.strip().splitlines()[-1])
    assert rc == 0, r.stderr
    assert heavy == []
    assert [g["cmd"] for g in server.got] == [command[0]]
    if command[0] == "estop":
        assert server.got[0]["reason"] == "diver in the water"


def test_an_estop_is_sent_whatever_is_wrong_outside_ops(server, tmp_path, capsys):
    # A value the daemon refuses: estop goes; a command that needs the models says why.
    cfg = config(tmp_path, server.endpoint, "[control.dof.x1]\nkp = -1.0\n")
    assert rovctl.main(["--config", str(cfg), "--json", "estop"]) == 0
    assert rovctl.main(["--config", str(cfg), "enable", "x1"]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and "control.dof.x1.kp" in err
    assert [g["cmd"] for g in server.got] == ["estop"]  # enable sent nothing
    # Not even TOML outside [ops]: estop goes, with a warning naming the file.
    cfg = config(tmp_path, server.endpoint, "[daemon]\nrun_for_s = = 3\n[[sensors.x]]\n")
    assert rovctl.main(["--config", str(cfg), "--json", "estop"]) == 0
    assert f"rovctl: warning: {cfg}: not valid TOML outside [ops]" in capsys.readouterr().err
    assert [g["cmd"] for g in server.got] == ["estop", "estop"]


def test_an_endpoint_that_cannot_be_read_is_a_clear_error(server, tmp_path, capsys):
    cfg = config(tmp_path, "http://127.0.0.1:80")
    assert rovctl.main(["--config", str(cfg), "estop"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rovctl: {cfg}: ops.command_endpoint: must be an ipc://")
    cfg.write_text('[ops]\ncommand_endpoint = "ipc://x\n')  # TOML broken inside [ops]
    assert rovctl.main(["--config", str(cfg), "estop"]) == 2
    assert "[ops]: not valid TOML" in capsys.readouterr().err
    assert rovctl.main(["--config", str(tmp_path / "none.toml"), "estop"]) == 2
    assert "none.toml: cannot read" in capsys.readouterr().err
    assert server.got == []


def test_estop_and_the_full_commands_find_the_same_config(
    server, tmp_path, monkeypatch, jhurov_path
):
    # $ROVD_CONFIG, as for `rovd run`: the light path and the validated one agree.
    text = jhurov_path.read_text().replace(
        f'command_endpoint = "{COMMAND_ENDPOINT}"', f'command_endpoint = "{server.endpoint}"'
    )
    assert server.endpoint in text
    cfg = tmp_path / "vehicle.toml"
    cfg.write_text(text)
    monkeypatch.setenv("ROVD_CONFIG", str(cfg))
    assert rovctl.main(["--json", "estop"]) == 0
    assert rovctl.main(["--json", "enable", "x1"]) == 0
    assert [g["cmd"] for g in server.got] == ["estop", "enable"]


def test_read_endpoints_defaults_and_types(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[vehicle]\nname = 'x'\n")
    e = read_endpoints(p)
    assert (e.command, e.telemetry, e.note) == (
        COMMAND_ENDPOINT,
        "ipc://{runtime}/telemetry.sock",
        "",
    )
    p.write_text("[ops]\ncommand_endpoint = 5\n")
    with pytest.raises(EndpointsError, match=r"ops\.command_endpoint: must be a string"):
        read_endpoints(p)
    p.write_text("ops = 3\n")
    with pytest.raises(EndpointsError, match="ops: must be a table"):
        read_endpoints(p)
    p.write_text('[ops]\ntelemetry_endpoint = "tcp://127.0.0.1"\n')
    with pytest.raises(EndpointsError, match="needs a port"):
        read_endpoints(p)
