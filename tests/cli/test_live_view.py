"""``rovd foxglove``: a process of its own that serves the daemon's telemetry to Foxglove.

Run against a telemetry publisher (the daemon's own record format, from a real ControlCore), a
WebSocket client speaking Foxglove's protocol receives the run log's channels and messages."""

from __future__ import annotations

import json
import signal
import struct
import subprocess
import sys
import threading
import time

import pytest
import zmq
from websockets.sync.client import connect

from rovd.config import load_config
from rovd.ops.telemetry import TelemetryPublisher, tick_record
from tests.ops.conftest import FakeDaemon, FakeState, make_cfg

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk serves (the Foxglove app speaks it)


def _records(jhurov_path, n: int = 50) -> list[dict]:
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None)
    d, st = FakeDaemon(cfg), FakeState()
    st.x[:] = [1.0, -2.0, 3.0, 0.5]
    d.core.enable(["x1", "x3"], st, 0.0)
    out = []
    for k in range(1, n + 1):
        res = d.core.step(k / 50, 1 / 50, st)
        out.append(tick_record(k, res, st, [], 1e-4, 2e-4, 0))
    return out


@pytest.fixture
def publisher(tmp_path, jhurov_path):
    """A telemetry PUB socket publishing real records every 20 ms until the test ends."""
    endpoint = f"ipc://{tmp_path}/telemetry.sock"
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PUB)
    sock.bind(endpoint)
    pub = TelemetryPublisher(sock)
    recs = _records(jhurov_path)
    done = threading.Event()

    def loop() -> None:
        k = 0
        while not done.is_set():
            pub.publish({**recs[k % len(recs)], "wall": time.time()})
            k += 1
            done.wait(0.02)

    th = threading.Thread(target=loop, daemon=True)
    th.start()
    yield endpoint, recs
    done.set()
    th.join(5)
    sock.close(linger=0)
    ctx.term()


def _start_bridge(endpoint: str, jhurov_path) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "rovd.cli", "foxglove", "--config", str(jhurov_path),
         "--telemetry", endpoint, "--port", "0", "--run-for", "60"],
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "rovd foxglove: serving ws://127.0.0.1:PORT ..."
    assert "serving ws://127.0.0.1:" in line, line
    port = int(line.split("ws://127.0.0.1:")[1].split()[0])
    return proc, port


def test_a_foxglove_client_receives_the_run_log_channels_live(publisher, jhurov_path):
    endpoint, recs = publisher
    proc, port = _start_bridge(endpoint, jhurov_path)
    try:
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            channels: dict[str, dict] = {}
            deadline = time.monotonic() + 10
            while "/rovd/state" not in channels and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=10))
                if msg["op"] == "advertise":
                    channels.update({c["topic"]: c for c in msg["channels"]})
            expected = {"/rovd/health", "/rovd/state", "/rovd/reference", "/rovd/error",
                        "/rovd/tau", "/rovd/estimates", "/rovd/currents", "/rovd/pose"}  # fmt: skip
            assert expected <= set(channels)
            assert channels["/rovd/pose"]["schemaName"] == "foxglove.PoseInFrame"
            assert channels["/rovd/state"]["encoding"] == "json"
            schema = json.loads(channels["/rovd/currents"]["schema"])
            names = list(schema["properties"]["current_A"]["properties"])
            assert names == [u.name for u in load_config(jhurov_path).thrusters.unit]
            subs = {1: "/rovd/state", 2: "/rovd/currents"}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": channels[t]["id"]} for i, t in subs.items()]}))  # fmt: skip
            got: dict[str, tuple[int, dict]] = {}
            deadline = time.monotonic() + 10
            while len(got) < 2 and time.monotonic() < deadline:
                data = ws.recv(timeout=10)
                if isinstance(data, str):
                    continue  # status, further advertisements
                op, sub_id, log_ns = struct.unpack_from("<BIQ", data)
                assert op == 1  # message data
                got[subs[sub_id]] = (log_ns, json.loads(data[13:]))
            assert set(got) == {"/rovd/state", "/rovd/currents"}
            log_ns, state = got["/rovd/state"]
            sent = next(r for r in recs if r["t"] == state["t"])  # one of the records published
            assert state["x1"]["x"] == sent["x"][0] and state["x3"]["enabled"] is True
            assert state["x2"]["enabled"] is False
            assert abs(log_ns / 1e9 - state["t_utc"]) < 1e-6  # log time: the record's UTC
            assert abs(state["t_utc"] - time.time()) < 30
            _, cur = got["/rovd/currents"]
            assert list(cur["current_A"]) == names
            assert list(cur["current_A"].values()) == sent["currents"]
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "records served" in err


def test_the_daemon_never_loads_the_live_view():
    # The bridge is never inside the control process: the daemon's modules do not import it.
    code = (
        "import sys, rovd.runtime.daemon, rovd.cli.run\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'foxglove'\n"
        "             or m == 'rovd.ops.foxglove')\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_without_the_sdk_the_bridge_says_how_to_install_it(monkeypatch, capsys, jhurov_path):
    import builtins

    from rovd.cli import main

    real = builtins.__import__

    def no_sdk(name, *a, **kw):
        if name.split(".")[0] == "foxglove":
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_sdk)
    rc = main(["foxglove", "--config", str(jhurov_path), "--telemetry", "ipc://@nothing"])
    assert rc == 1
    assert capsys.readouterr().err.strip() == (
        "rovd foxglove: the live view needs foxglove-sdk: pip install 'rovd[foxglove]'"
    )


def test_the_layout_in_docs_is_the_bridges_and_plots_only_fields_that_exist(root, jhurov_path):
    # docs/foxglove_layout.json is what `rovd foxglove --layout` writes for the JHUROV, and
    # every series in it names a field of a topic the bridge and the MCAP run log publish.
    from rovd.ops.foxglove import layout
    from rovd.records.topics import topic_schemas

    names = [u.name for u in load_config(jhurov_path).thrusters.unit]
    text = (root / "docs" / "foxglove_layout.json").read_text()
    assert text == layout(names)
    schemas = {t: s for t, (_, s) in topic_schemas(names).items()}
    paths: list[str] = []

    def walk(node) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                if k in ("value", "topicPath", "topicToRender") and isinstance(v, str):
                    paths.append(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(json.loads(text))
    assert len(paths) > 40
    for path in paths:
        topic, *fields = path.split(".")
        assert topic in schemas, path
        node = schemas[topic]
        for f in fields:
            assert f in node.get("properties", {}), path
            node = node["properties"][f]


def test_without_a_daemon_the_viewers_are_told_and_the_bridge_waits(tmp_path, jhurov_path):
    endpoint = f"ipc://{tmp_path}/nobody.sock"  # no daemon (yet): the bridge keeps waiting
    proc, port = _start_bridge(endpoint, jhurov_path)
    try:
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
            status = None
            deadline = time.monotonic() + 20
            while status is None and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=20))
                if msg["op"] == "status":
                    status = msg
            assert status is not None
            assert status["level"] == 1 and "no telemetry from" in status["message"]  # warning
        assert proc.poll() is None  # still serving, waiting for the daemon
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "0 records served" in err
