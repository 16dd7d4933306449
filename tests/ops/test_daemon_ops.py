"""The hooks in ``Daemon``: a real daemon (emulated amplifiers on a virtual CAN bus, no sensors)
answers commands, sends READY/STATUS/WATCHDOG/STOPPING to a bound notify socket, publishes
telemetry, and refuses what is still queued when it stops."""

from __future__ import annotations

import asyncio
import json
import socket

import zmq
import zmq.asyncio
from rovd.hil.amplifier import AmplifierEmulator

from rovd.config.base import deep_merge
from rovd.ops.operations import Operations
from rovd.ops.telemetry import decode
from rovd.runtime.daemon import Daemon

from .conftest import make_cfg
from .test_sdnotify import drain

WAIT_S = 5.0


def test_daemon_with_operations(jhurov_path, tmp_path, monkeypatch):
    channel = f"rovd-ops-{tmp_path.name}"
    cmd, tel = f"ipc://{tmp_path}/cmd.sock", f"ipc://{tmp_path}/tel.sock"
    base = make_cfg(jhurov_path, command_endpoint=cmd, telemetry_endpoint=tel)
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": channel}},
        # Not a timing test: a loaded machine must not trip the overrun failsafe here.
        "daemon": {"run_for_s": 3.0, "overrun_limit_s": 5.0, "realtime": {"gc_freeze": False}},
    }
    cfg = type(base).model_validate(deep_merge(base.model_dump(), over))
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(tmp_path / "notify.sock"))
    notify.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify.sock"))
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    amps = AmplifierEmulator(
        [u.node_id for u in cfg.thrusters.unit], interface="virtual", channel=channel
    )
    amps.start()
    daemon = Daemon(cfg)

    async def operator() -> list[dict]:
        ctx = zmq.asyncio.Context()
        replies = []
        sub = ctx.socket(zmq.SUB)
        sub.subscribe(b"tick")
        try:
            while not isinstance(daemon.ops, Operations) or daemon.ops.server is None:
                await asyncio.sleep(0.01)
            sub.connect(tel)
            c = ctx.socket(zmq.REQ)
            c.connect(cmd)
            for body in ({"cmd": "status"}, {"cmd": "enable"}, {"cmd": "estop"}):
                await c.send(json.dumps(body).encode())
                replies.append(json.loads(await asyncio.wait_for(c.recv(), WAIT_S)))
            replies.append(decode(await asyncio.wait_for(sub.recv(), WAIT_S)))
            # A request racing the stop still gets a reply.
            daemon.request_stop("test")
            await c.send(json.dumps({"cmd": "reset"}).encode())
            replies.append(json.loads(await asyncio.wait_for(c.recv(), WAIT_S)))
            c.close(linger=0)
        finally:
            sub.close(linger=0)
            ctx.term()
        return replies

    async def main():
        op = asyncio.create_task(operator())
        code = await daemon.run()
        return code, await op

    try:
        code, replies = asyncio.run(main())
    finally:
        amps.stop()
    status, enable, estop, record, late = replies
    assert code == 0
    assert status["ok"] and status["state"]["daemon"]["amplifiers"]
    assert enable["error"]["code"] == "refused"  # no sensors: no valid state
    assert estop["ok"] and estop["state"]["mode"] == "fault"
    assert record["currents"] == [0.0] * 5
    # Answered either way: applied in the last tick, or refused as the daemon stops.
    assert late["ok"] or late["error"]["code"] == "stopping"
    msgs = drain(notify)
    notify.close()
    assert msgs[0].startswith("READY=1\nSTATUS=off")
    assert msgs[-1].startswith("STOPPING=1")
    assert "WATCHDOG=1" in msgs
    assert "STATUS=fault: e-stop: operator e-stop" in msgs
