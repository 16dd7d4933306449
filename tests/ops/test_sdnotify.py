"""sd_notify against real bound AF_UNIX/SOCK_DGRAM sockets (filesystem and abstract)."""

from __future__ import annotations

import os
import socket
import uuid

import pytest

from rovd.ops.operations import Operations
from rovd.ops.sdnotify import SdNotifier

from .conftest import FakeDaemon, FakeState, make_cfg


@pytest.fixture(params=["path", "abstract"])
def receiver(request, tmp_path):
    """A bound datagram socket standing in for systemd; yields (NOTIFY_SOCKET value, socket)."""
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if request.param == "path":
        addr = str(tmp_path / "notify.sock")
        s.bind(addr)
        env = addr
    else:
        name = f"rovd-test-{uuid.uuid4().hex}"
        s.bind("\0" + name)
        env = "@" + name
    s.setblocking(False)
    yield env, s
    s.close()


def drain(s: socket.socket) -> list[str]:
    """Every datagram already delivered (local datagrams arrive before send returns)."""
    out = []
    while True:
        try:
            out.append(s.recv(4096).decode())
        except BlockingIOError:
            return out


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_messages_are_one_datagram_each(receiver):
    env, s = receiver
    n = SdNotifier.from_env({"NOTIFY_SOCKET": env})
    assert n.ready("loop running") and n.status("active: enabled x1") and n.stopping("SIGTERM")
    assert drain(s) == [
        "READY=1\nSTATUS=loop running",
        "STATUS=active: enabled x1",
        "STOPPING=1\nSTATUS=SIGTERM",
    ]


def test_without_systemd_nothing_is_sent():
    n = SdNotifier.from_env({})
    assert not n.enabled and not n.ready("x") and not n.watchdog(True)


def test_watchdog_settings_from_env():
    env = {"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "2000000"}
    assert SdNotifier.from_env(env, pid=42).watchdog_s == 2.0
    assert SdNotifier.from_env({**env, "WATCHDOG_PID": "42"}, pid=42).watchdog_s == 2.0
    assert SdNotifier.from_env({**env, "WATCHDOG_PID": "41"}, pid=42).watchdog_s is None
    assert SdNotifier.from_env({**env, "WATCHDOG_USEC": "junk"}, pid=42).watchdog_s is None


def test_a_vanished_receiver_is_not_fatal(tmp_path):
    n = SdNotifier(str(tmp_path / "nobody.sock"))
    assert n.send("READY=1") is False


def test_watchdog_at_half_interval_from_the_loop_and_a_stall_stops_it(receiver, jhurov_path):
    """Drive Operations.after_tick as Daemon.step does; the clock is the test's."""
    env, s = receiver
    clock = FakeClock()
    notifier = SdNotifier.from_env(
        {"NOTIFY_SOCKET": env, "WATCHDOG_USEC": "1000000"}, pid=os.getpid(), clock=clock
    )
    cfg = make_cfg(jhurov_path, command_endpoint=None, telemetry_endpoint=None)
    daemon = FakeDaemon(cfg)
    ops = Operations(daemon, cfg, notifier=notifier)
    state = FakeState()
    t = 0.0

    def tick(lateness: float = 0.0, missed: int = 0) -> None:
        nonlocal t
        t += 0.01
        clock.t += 1 / 64  # exact in binary: half the watchdog interval is 32 ticks
        res = daemon.core.step(t, 0.01, state)
        ops.after_tick(res, state, lateness, missed, 1e-5, [])

    tick()
    assert drain(s) == ["READY=1\nSTATUS=off: not enabled", "WATCHDOG=1"]
    for _ in range(192):  # 3 s of healthy ticks at 64 Hz: a ping every 0.5 s
        tick()
    msgs = drain(s)
    assert msgs == ["WATCHDOG=1"] * 6

    # The loop stalls: no tick for 5 s, so nothing is sent however long systemd waits.
    clock.t += 5.0
    assert drain(s) == []
    # The first tick after the stall is late past daemon.overrun_limit_s: still no ping.
    tick(lateness=5.0)
    tick(lateness=0.0, missed=30)  # 30 ticks slept through (0.3 s > the 0.25 s limit)
    assert drain(s) == []
    # On time again: pings resume.
    tick()
    assert drain(s) == ["WATCHDOG=1"]

    daemon.core.enable(["x1"], state, t)
    tick()
    assert drain(s) == ["STATUS=active: enabled x1"]
    ops.stopping("SIGTERM")
    assert drain(s) == ["STOPPING=1\nSTATUS=stopping: SIGTERM"]
