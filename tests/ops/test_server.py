"""The command server and telemetry over real ZeroMQ sockets (ipc:// in a temp dir), CURVE+ZAP."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import time

import pytest
import zmq
import zmq.asyncio
import zmq.auth

from rovd.control.core import Mode
from rovd.ops.operations import Operations
from rovd.ops.sdnotify import SdNotifier
from rovd.ops.telemetry import TOPIC, decode

from .conftest import FakeDaemon, FakeState, make_cfg

WAIT_S = 5.0  # generous bound on a reply that must come; never a timing assertion


def ops_for(jhurov_path, tmp_path, **ops) -> tuple[FakeDaemon, Operations]:
    ops.setdefault("command_endpoint", f"ipc://{tmp_path}/cmd.sock")
    ops.setdefault("telemetry_endpoint", None)
    cfg = make_cfg(jhurov_path, **ops)
    daemon = FakeDaemon(cfg)
    return daemon, Operations(daemon, cfg, notifier=SdNotifier(None))


async def ask(sock: zmq.asyncio.Socket, body: dict | bytes) -> dict:
    await sock.send(body if isinstance(body, bytes) else json.dumps(body).encode())
    return json.loads(await asyncio.wait_for(sock.recv(), WAIT_S))


async def ticker(ops: Operations, stop: asyncio.Event, state=None) -> None:
    """A stand-in for the control loop: a tick boundary every millisecond."""
    t = 0.0
    state = FakeState() if state is None else state
    while not stop.is_set():
        t += 0.01
        ops.before_tick(state, t)
        await asyncio.sleep(0.001)


def test_requests_over_ipc(jhurov_path, tmp_path):
    daemon, ops = ops_for(jhurov_path, tmp_path)

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        c = ctx.socket(zmq.REQ)
        c.connect(f"ipc://{tmp_path}/cmd.sock")
        try:
            r = await ask(c, {"cmd": "status"})  # read-only: answered without a tick
            assert r["ok"] and r["state"]["mode"] == "off"
            r = await ask(c, b"{oops")
            assert r["error"]["code"] == "bad_json"
            # A change waits for a tick boundary: no tick, no reply yet.
            await c.send(json.dumps({"cmd": "enable", "dofs": "x1"}).encode())
            assert await c.poll(100) == 0 and daemon.core.mode is Mode.OFF
            ops.before_tick(FakeState(), 1.0)
            r = json.loads(await asyncio.wait_for(c.recv(), WAIT_S))
            assert r["ok"] and r["state"]["enabled"] == ["x1"]
            stop = asyncio.Event()
            t = asyncio.create_task(ticker(ops, stop))
            r = await ask(c, {"cmd": "estop", "reason": "test"})
            assert r["state"]["mode"] == "fault"
            r = await ask(c, {"cmd": "gains", "dof": "x1", "kp": -1})
            assert r["error"] == {
                "code": "bad_request",
                "field": "kp",
                "message": "kp: Input should be greater than 0 (got -1)",
            }
            stop.set()
            await t
        finally:
            c.close(linger=0)
            ctx.term()
            ops.stopping("test over")
            await ops.close()

    asyncio.run(main())


def test_flood_is_bounded_busy_and_every_request_answered(jhurov_path, tmp_path):
    _, ops = ops_for(jhurov_path, tmp_path, max_pending=8, max_requests_per_tick=3)

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        c = ctx.socket(zmq.DEALER)
        c.connect(f"ipc://{tmp_path}/cmd.sock")
        n = 50
        try:
            for i in range(n):
                body = {"cmd": "heartbeat", "session": "flood-session", "seq": i + 1}
                await c.send_multipart([b"", json.dumps(body).encode()])
            # Wait until all have been taken in (every request is answered: busy or later).
            while ops.server.received < n:
                await asyncio.sleep(0.005)
            assert len(ops.queue) == 8
            ops.before_tick(FakeState(), 1.0)
            assert len(ops.queue) == 5  # at most max_requests_per_tick applied per tick
            while ops.queue:
                ops.before_tick(FakeState(), 1.0)
            replies = []
            for _ in range(n):
                frames = await asyncio.wait_for(c.recv_multipart(), WAIT_S)
                replies.append(json.loads(frames[-1]))
            codes = [r["error"]["code"] if not r["ok"] else "ok" for r in replies]
            assert codes.count("ok") == 8 and codes.count("busy") == n - 8
        finally:
            c.close(linger=0)
            ctx.term()
            ops.stopping("test over")
            await ops.close()

    asyncio.run(main())


def test_queued_requests_refused_when_stopping(jhurov_path, tmp_path):
    daemon, ops = ops_for(jhurov_path, tmp_path)

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        c = ctx.socket(zmq.REQ)
        c.connect(f"ipc://{tmp_path}/cmd.sock")
        try:
            await c.send(json.dumps({"cmd": "enable"}).encode())
            while not ops.queue:
                await asyncio.sleep(0.005)
            ops.stopping("SIGTERM")
            r = json.loads(await asyncio.wait_for(c.recv(), WAIT_S))
            assert r["error"]["code"] == "stopping" and daemon.core.mode is Mode.OFF
        finally:
            c.close(linger=0)
            ctx.term()
            await ops.close()

    asyncio.run(main())


# ---- CURVE with a ZAP handler ---------------------------------------------------------------


@pytest.fixture
def keys(tmp_path):
    d = tmp_path / "keys"
    d.mkdir()
    _, server_secret = zmq.auth.create_certificates(d, "server")
    server_public, _ = zmq.auth.load_certificate(server_secret)
    good = zmq.curve_keypair()
    bad = zmq.curve_keypair()
    return server_secret, server_public, good, bad


def curve_ops(jhurov_path, tmp_path, keys, endpoint):
    server_secret, _, good, _ = keys
    curve = {
        "enabled": True,
        "server_secret_file": str(server_secret),
        "client_public_keys": [good[0].decode()],
    }
    return ops_for(jhurov_path, tmp_path, command_endpoint=endpoint, curve=curve)


async def curve_client(ctx, endpoint, server_public, pair) -> zmq.asyncio.Socket:
    c = ctx.socket(zmq.REQ)
    c.curve_serverkey = server_public
    c.curve_publickey, c.curve_secretkey = pair
    c.connect(endpoint)
    return c


@pytest.mark.parametrize("transport", ["ipc", "tcp"])
def test_curve_admits_listed_key_and_refuses_others(jhurov_path, tmp_path, keys, transport):
    _, server_public, good, bad = keys
    if transport == "ipc":
        endpoint = f"ipc://{tmp_path}/curve.sock"
    else:
        with zmq.Context() as probe_ctx, probe_ctx.socket(zmq.REP) as probe:
            port = probe.bind_to_random_port("tcp://127.0.0.1")
        endpoint = f"tcp://127.0.0.1:{port}"
    _, ops = curve_ops(jhurov_path, tmp_path, keys, endpoint)

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        ok_c = await curve_client(ctx, endpoint, server_public, good)
        bad_c = await curve_client(ctx, endpoint, server_public, bad)
        plain = ctx.socket(zmq.REQ)
        plain.connect(endpoint)
        try:
            r = await ask(ok_c, {"cmd": "status"})
            assert r["ok"]
            for c in (bad_c, plain):
                # A REQ without an admitted connection may refuse to queue (no pipe while its
                # handshake is being refused): either way nothing can reach the daemon.
                with contextlib.suppress(zmq.Again):
                    await c.send(json.dumps({"cmd": "estop"}).encode(), flags=zmq.NOBLOCK)
            # The refused handshakes never deliver a request: after the admitted client's
            # next round trip (which the server handles in order) nothing else has arrived.
            r = await ask(ok_c, {"cmd": "status"})
            assert r["ok"] and r["state"]["mode"] == "off"
            assert await bad_c.poll(300) == 0 and await plain.poll(300) == 0
            assert ops.server.received == 2 and not ops.queue
        finally:
            for c in (ok_c, bad_c, plain):
                c.close(linger=0)
            ctx.term()
            ops.stopping("test over")
            await ops.close()

    asyncio.run(main())


def test_non_loopback_tcp_needs_curve(jhurov_path):
    with pytest.raises(ValueError, match="enable curve"):
        make_cfg(jhurov_path, command_endpoint="tcp://0.0.0.0:5570")
    with pytest.raises(ValueError, match="enable curve"):
        make_cfg(jhurov_path, telemetry_endpoint="tcp://*:5571")
    with pytest.raises(ValueError, match="client_public_keys"):
        make_cfg(jhurov_path, curve={"enabled": True, "server_secret_file": "/x"})
    assert make_cfg(jhurov_path, command_endpoint="tcp://127.0.0.1:5570").ops.curve.enabled is False


# ---- telemetry ------------------------------------------------------------------------------


def test_telemetry_records_with_decimation(jhurov_path, tmp_path):
    ep = f"ipc://{tmp_path}/tel.sock"
    daemon, ops = ops_for(jhurov_path, tmp_path, command_endpoint=None, telemetry_endpoint=ep,
                          telemetry_decimation=3)  # fmt: skip
    state = FakeState()

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        sub = ctx.socket(zmq.SUB)
        sub.subscribe(TOPIC)
        sub.connect(ep)
        daemon.core.enable(["x1"], state, 0.0)
        got = []
        try:
            t = 0.0
            # PUB drops records until the subscription has propagated: tick until some arrive.
            for _ in range(5000):
                t += 0.01
                res = daemon.core.step(t, 0.01, state)
                ops.after_tick(res, state, 1e-4, 0, 2e-5, ["kvh"])
                while await sub.poll(0):
                    got.append(await sub.recv())
                if len(got) >= 3:
                    break
                await asyncio.sleep(0.001)
        finally:
            sub.close(linger=0)
            ctx.term()
            ops.stopping("test over")
            await ops.close()
        return got

    got = asyncio.run(main())
    assert len(got) >= 3
    recs = [decode(f) for f in got]
    assert all(f.startswith(TOPIC) for f in got)
    assert all(r["seq"] % 3 == 0 for r in recs)
    gaps = {b["seq"] - a["seq"] for a, b in itertools.pairwise(recs)}
    assert gaps == {3}
    r = recs[-1]
    assert r["mode"] == "active" and r["enabled"] == [True, False, False, False]
    for key in ("x_d", "v_d", "x", "v", "dx", "dv", "tau", "tau_ff", "tau_p", "tau_d"):
        assert len(r[key]) == 4
    assert len(r["currents"]) == 5 and len(r["psi"]) == 4 and len(r["psi"][0]) == 4
    assert r["stale"] == ["kvh"] and r["lateness_us"] == pytest.approx(100.0)
    assert r["tau"][0] == pytest.approx(r["tau_ff"][0] + r["tau_p"][0] + r["tau_d"][0])


def test_requests_spread_over_ticks_by_budget(jhurov_path, tmp_path):
    """With a tiny apply budget one request is applied per tick; each is still answered."""
    _, ops = ops_for(jhurov_path, tmp_path, command_endpoint=None, apply_budget_s=1e-9)
    replies: list[dict] = []
    for i in range(4):
        body = {"cmd": "trajectory", "dof": "x1", "spec": {"kind": "hold", "setpoint": 0.1 * i}}
        ops.submit(json.dumps(body).encode(), replies.append)
    ops.submit(b'{"cmd": "status"}', replies.append)  # read-only: at once
    assert len(replies) == 1 and len(ops.queue) == 4
    for k in range(4):
        ops.before_tick(FakeState(), float(k))
        assert len(ops.queue) == 3 - k
    assert [r["ok"] for r in replies] == [True] * 5
    assert replies[-1]["state"]["dof"]["x1"]["trajectory"]["setpoint"] == pytest.approx(0.3)


def test_a_second_daemon_on_the_same_ipc_path_is_refused(jhurov_path, tmp_path):
    _, first = ops_for(jhurov_path, tmp_path)
    _, second = ops_for(jhurov_path, tmp_path)

    async def main():
        await first.start()
        try:
            with pytest.raises(RuntimeError, match="another process is listening"):
                await second.start()
        finally:
            first.stopping("test over")
            await first.close()
            await second.close()
        # The first one's socket file is left behind, stale: a new daemon may take it.
        _, third = ops_for(jhurov_path, tmp_path)
        await third.start()
        assert third.server is not None
        third.stopping("test over")
        await third.close()

    asyncio.run(main())


def test_telemetry_under_curve_reaches_only_listed_keys(jhurov_path, tmp_path, keys):
    server_secret, server_public, good, bad = keys
    ep = f"ipc://{tmp_path}/tel-curve.sock"
    curve = {
        "enabled": True,
        "server_secret_file": str(server_secret),
        "client_public_keys": [good[0].decode()],
    }
    daemon, ops = ops_for(jhurov_path, tmp_path, command_endpoint=None, telemetry_endpoint=ep,
                          curve=curve)  # fmt: skip
    state = FakeState()

    async def main():
        await ops.start()
        ctx = zmq.asyncio.Context()
        subs = {}
        for name, pair in (("good", good), ("bad", bad)):
            s = ctx.socket(zmq.SUB)
            s.curve_serverkey = server_public
            s.curve_publickey, s.curve_secretkey = pair
            s.subscribe(TOPIC)
            s.connect(ep)
            subs[name] = s
        got = {"good": 0, "bad": 0}
        try:
            t = 0.0
            for _ in range(5000):  # until the admitted subscriber has several records
                t += 0.01
                ops.after_tick(daemon.core.step(t, 0.01, state), state, 0.0, 0, 0.0, [])
                for name, s in subs.items():
                    while await s.poll(0):
                        await s.recv()
                        got[name] += 1
                if got["good"] >= 5:
                    break
                await asyncio.sleep(0.001)
        finally:
            for s in subs.values():
                s.close(linger=0)
            ctx.term()
            ops.stopping("test over")
            await ops.close()
        return got

    got = asyncio.run(main())
    assert got["good"] >= 5 and got["bad"] == 0


# ---- hostile clients over the socket --------------------------------------------------------


async def _client(tmp_path, kind=zmq.REQ):
    ctx = zmq.asyncio.Context()
    c = ctx.socket(kind)
    c.setsockopt(zmq.LINGER, 0)
    c.connect(f"ipc://{tmp_path}/cmd.sock")
    return ctx, c


def _serve(jhurov_path, tmp_path, body, **ops):
    """Start Operations, run ``body(ops, daemon)``, stop; returns what body returns."""
    daemon, ops_ = ops_for(jhurov_path, tmp_path, **ops)

    async def main():
        await ops_.start()
        try:
            return await body(ops_, daemon)
        finally:
            ops_.stopping("test over")
            await ops_.close()

    return asyncio.run(main())


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        (b"[" * 5000, "bad_request"),
        (b'{"cmd": "status"}' + b" " * (100 * 1024), "too_large"),  # over 64 KiB
        (b'{"cmd": "status", "cmd": "estop"}', "bad_request"),
    ],
)
def test_hostile_request_gets_a_reply_and_the_server_lives(jhurov_path, tmp_path, payload, code):
    async def body(ops, daemon):
        ctx, c = await _client(tmp_path)
        try:
            r = await ask(c, payload)
            assert r["ok"] is False and r["error"]["code"] == code
            for _ in range(3):  # the server goes on answering, e-stop included
                assert (await ask(c, {"cmd": "status"}))["ok"]
            r = await ask(c, {"cmd": "estop"})
            assert r["ok"] and daemon.core.mode is Mode.FAULT
        finally:
            c.close(linger=0)
            ctx.term()

    _serve(jhurov_path, tmp_path, body)


def test_a_crash_while_admitting_is_answered_internal(jhurov_path, tmp_path, monkeypatch):
    async def body(ops, daemon):
        real = ops.handler.admit

        def crash_once(raw):
            if b"boom" in raw:
                raise RecursionError("simulated decoder bug")
            return real(raw)

        monkeypatch.setattr(ops.handler, "admit", crash_once)
        ctx, c = await _client(tmp_path)
        try:
            r = await ask(c, {"cmd": "status", "client": "boom"})
            assert r["error"]["code"] == "internal"
            assert (await ask(c, {"cmd": "status"}))["ok"]
        finally:
            c.close(linger=0)
            ctx.term()

    _serve(jhurov_path, tmp_path, body)


def test_receive_task_restarted_after_a_failure(jhurov_path, tmp_path, monkeypatch):
    async def body(ops, daemon):
        sock = ops.server.sock
        real = sock.recv_multipart
        calls = {"n": 0}

        async def flaky(*a, **k):
            calls["n"] += 1
            if calls["n"] == 1:
                raise RuntimeError("simulated socket failure")
            return await real(*a, **k)

        monkeypatch.setattr(sock, "recv_multipart", flaky)
        ctx, c = await _client(tmp_path)
        try:
            # The first receive fails; the supervisor restarts the task, which answers this.
            assert (await ask(c, {"cmd": "status"}))["ok"]
            assert ops.server.restarts >= 1 and ops.server.failed is None
            assert daemon.core.mode is not Mode.FAULT
        finally:
            c.close(linger=0)
            ctx.term()

    _serve(jhurov_path, tmp_path, body)


def test_server_that_cannot_be_restarted_faults_the_vehicle(jhurov_path, tmp_path, monkeypatch):
    monkeypatch.setattr("rovd.ops.server.MAX_RESTARTS", 2)

    async def body(ops, daemon):
        daemon.core.enable(["x1"], FakeState(), 0.0)
        assert daemon.core.mode is Mode.ACTIVE

        async def broken(*a, **k):
            raise zmq.ZMQError(zmq.ENOTSOCK, "simulated dead socket")

        monkeypatch.setattr(ops.server.sock, "recv_multipart", broken)
        ops.server._tasks[0].cancel()  # restart the receive task on the broken socket
        with contextlib.suppress(asyncio.CancelledError):
            await ops.server._tasks[0]
        ops.server._tasks[0] = asyncio.create_task(
            ops.server._supervise("receive", ops.server._receive)
        )
        await asyncio.wait_for(ops.server._tasks[0], WAIT_S)
        assert ops.server.failed is not None
        assert daemon.core.mode is Mode.FAULT
        assert daemon.core.reason.startswith("command server down")
        res = daemon.core.step(0.01, 0.01, FakeState())
        assert not res.currents.any()

    _serve(jhurov_path, tmp_path, body)


def test_estop_overtakes_a_flood(jhurov_path, tmp_path):
    """With the queue full, an e-stop is applied at once (no tick), never ``busy``, and the
    changes queued before it are refused (a queued reset must not undo it)."""

    async def body(ops, daemon):
        daemon.core.enable(["x1"], FakeState(), 0.0)
        ctx, c = await _client(tmp_path, zmq.DEALER)
        n = 20
        try:
            await c.send_multipart([b"", json.dumps({"cmd": "reset"}).encode()])
            for _ in range(n):
                await c.send_multipart([b"", json.dumps({"cmd": "heartbeat"}).encode()])
            while ops.server.received < n + 1:
                await asyncio.sleep(0.005)
            assert len(ops.queue) == 8  # full: the rest were refused busy
            await c.send_multipart([b"", json.dumps({"cmd": "estop", "reason": "t"}).encode()])
            replies = []
            while len(replies) < n + 2:
                frames = await asyncio.wait_for(c.recv_multipart(), WAIT_S)
                replies.append(json.loads(frames[-1]))
            estop = [r for r in replies if r["cmd"] == "estop"]
            assert estop[0]["ok"] and estop[0]["state"]["mode"] == "fault"
            assert daemon.core.mode is Mode.FAULT and not ops.queue  # no tick has run
            superseded = [r for r in replies if not r["ok"] and r["error"]["code"] == "refused"]
            assert len(superseded) == 8 and any(r["cmd"] == "reset" for r in superseded)
            ops.before_tick(FakeState(), 1.0)
            assert daemon.core.mode is Mode.FAULT
        finally:
            c.close(linger=0)
            ctx.term()

    _serve(jhurov_path, tmp_path, body, max_pending=8)


def test_client_dying_mid_request(jhurov_path, tmp_path):
    """A client that sends a change and goes away before the reply: the change is applied,
    the reply is dropped by ZeroMQ, and the server answers the next client."""

    async def body(ops, daemon):
        ctx, c = await _client(tmp_path)
        await c.send(json.dumps({"cmd": "enable", "dofs": "x1"}).encode())
        while not ops.queue:
            await asyncio.sleep(0.005)
        c.close(linger=0)
        ops.before_tick(FakeState(), 1.0)
        await asyncio.sleep(0.05)  # let the send task try the dead envelope
        try:
            ctx2, c2 = await _client(tmp_path)
            r = await ask(c2, {"cmd": "status"})
            assert r["ok"] and r["state"]["enabled"] == ["x1"]
            c2.close(linger=0)
            ctx2.term()
        finally:
            ctx.term()

    _serve(jhurov_path, tmp_path, body)


def test_replayed_request_over_the_socket(jhurov_path, tmp_path):
    async def body(ops, daemon):
        stop = asyncio.Event()
        t = asyncio.create_task(ticker(ops, stop))
        ctx, c = await _client(tmp_path)
        msg = {"cmd": "gains", "dof": "x2", "kd": 300.0, "session": "console-1", "seq": 1}
        try:
            assert (await ask(c, msg))["ok"]
            r = await ask(c, msg)  # captured and sent again
            assert r["error"]["code"] == "stale_seq"
            assert (await ask(c, {"cmd": "estop", **{k: msg[k] for k in ("session", "seq")}}))["ok"]
        finally:
            stop.set()
            await t
            c.close(linger=0)
            ctx.term()

    _serve(jhurov_path, tmp_path, body)


def test_slow_subscriber_gets_the_latest_record(jhurov_path, tmp_path):
    """rovctl's SUB socket conflates: after a burst it reads the newest record, not a backlog,
    and every record says when it was made."""
    from rovd.cli.client import Client

    ep = f"ipc://{tmp_path}/tel.sock"
    daemon, ops = ops_for(jhurov_path, tmp_path, command_endpoint=None, telemetry_endpoint=ep)
    state = FakeState()
    client = Client("", 1.0, None)

    async def main():
        await ops.start()
        sub = client.subscribe(ep)
        try:
            t = 0.0
            for _ in range(5000):  # until the subscription has propagated
                t += 0.01
                ops.after_tick(daemon.core.step(t, 0.01, state), state, 0.0, 0, 0.0, [])
                if sub.poll(1):
                    break
            for _ in range(500):  # a burst the reader does not keep up with
                t += 0.01
                ops.after_tick(daemon.core.step(t, 0.01, state), state, 0.0, 0, 0.0, [])
            await asyncio.sleep(0.3)  # let ZeroMQ's I/O thread deliver what it will
            got = []
            while sub.poll(100):
                got.append(decode(sub.recv()))
            return got, ops.ticks
        finally:
            sub.close(linger=0)
            client.close()
            ops.stopping("test over")
            await ops.close()

    got, last = asyncio.run(main())
    assert got and got[-1]["seq"] == last
    assert len(got) <= 5  # the latest, not the ~500 queued behind it
    assert abs(got[-1]["wall"] - time.time()) < 60.0 and got[-1]["t"] == pytest.approx(last * 0.01)
