"""python-can and the CiA 402 backend on the kernel's own CAN stack (vcan0 in ``.ci/vm.py``).

What only a kernel shows: frame queues per socket, no self-echo on ``receive_own_messages=False``
(so the backend must not need :class:`rovd.drivers.can.bus.DropOwnFrames` there), ENOBUFS from a
full transmit queue, ENETDOWN from an interface that is down.
"""

from __future__ import annotations

import asyncio
import subprocess
import time

import can
import pytest
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import DropOwnFrames, make_bus
from rovd.drivers.can.cia402 import Cia402Backend
from rovd.hil.amplifier import AmplifierEmulator

from rovd.config import load_config
from tests.drivers.can.harness import enable

from .rates import DRIVE_TICK_S, ROOT, backend_kwargs

NODES = [1, 2, 3, 4, 5]


def ip(*args: str) -> None:
    """``ip`` or ``tc`` on the guest's own network (the VM has no other)."""
    subprocess.run(list(args), check=True, capture_output=True, text=True)


WAIT_S = 20.0
"""Bound on waiting for the emulated drives: generous, the host may be busy."""


def wait_for(cond, timeout: float = WAIT_S) -> bool:
    """Poll ``cond`` until true or ``timeout`` [s] (a bound on waiting, not a timing claim)."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


class Ids(can.Listener):
    """Records the id of every frame the backend's own bus receives."""

    def __init__(self) -> None:
        self.ids: list[int] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.ids.append(msg.arbitration_id)


@pytest.fixture
def thr():
    """The vehicle's thrusters on vcan0 with the VM's supervision times."""
    return load_config(ROOT / "config/jhurov.toml", [ROOT / ".ci/vcan-vm.toml"]).thrusters


@pytest.fixture
def rig(thr, vcan):
    """(backend started against five emulated amplifiers on vcan0, emulator, monitor bus)."""
    emu = AmplifierEmulator(NODES, interface="socketcan", channel=vcan, tick=DRIVE_TICK_S)
    monitor = make_bus("socketcan", vcan)
    # Only RPDO1s (0x201-0x27F) reach the monitor: the kernel's filter, so that TPDOs and
    # heartbeats do not overflow its socket's queue while the test is not reading it.
    monitor.set_filters([{"can_id": od.RPDO1_BASE, "can_mask": 0x780, "extended": False}])
    emu.start()
    backend = Cia402Backend(thr.unit, thr.can, **backend_kwargs())
    try:
        asyncio.run(backend.start())
        # The drives start out of operation; the loop walks them in by sending with enable.
        enable(backend, timeout=30.0)
        yield backend, emu, monitor
    finally:
        backend.close()
        emu.stop()
        monitor.shutdown()
        if _has_root_qdisc(vcan):
            ip("tc", "qdisc", "del", "dev", vcan, "root")
        ip("ip", "link", "set", vcan, "up")


def _has_root_qdisc(dev: str) -> bool:
    out = subprocess.run(["tc", "qdisc", "show", "dev", dev], capture_output=True, text=True)
    return "tbf" in out.stdout


def test_two_buses_exchange_frames_and_neither_hears_itself(vcan):
    a = make_bus("socketcan", vcan)
    b = make_bus("socketcan", vcan)
    try:
        for k in range(20):
            a.send(can.Message(arbitration_id=0x100 + k, data=bytes([k]), is_extended_id=False))
        got = [b.recv(timeout=5.0) for _ in range(20)]
        assert [m.arbitration_id for m in got if m is not None] == [0x100 + k for k in range(20)]
        assert [m.data[0] for m in got if m is not None] == list(range(20))
        assert all(m.channel == vcan for m in got if m is not None)
        assert a.recv(timeout=0.5) is None  # the kernel does not echo to the sender's socket
        assert b.recv(timeout=0.2) is None  # and delivers each frame once
    finally:
        a.shutdown()
        b.shutdown()


def test_backend_drives_the_amplifiers_and_never_sees_its_own_frames(rig):
    backend, emu, monitor = rig
    net = backend._network
    assert net is not None
    # socketcan does not echo: no own-frame filter and no ledger of echoes due, so nothing of
    # ours is dropped, and nothing of ours comes back to be counted twice.
    assert not any(isinstance(lst, DropOwnFrames) for lst in net.listeners)
    assert backend.diagnostics()["own_frames_sent"] == {}
    heard = Ids()
    assert net.notifier is not None
    net.notifier.add_listener(heard)
    own = {0x000, od.HEARTBEAT_BASE + backend.bus_params.master_node_id}
    own |= {od.RPDO1_BASE + n for n in NODES} | {od.SDO_RX_BASE + n for n in NODES}
    while monitor.recv(timeout=0) is not None:  # start-up traffic
        pass
    currents = [1.0, -2.0, 3.0, -4.0, 5.0]
    sends = 40
    for _ in range(sends):
        backend.send(currents)
        time.sleep(0.05)
    assert wait_for(
        lambda: all(emu.applied_current(n) == c for n, c in zip(NODES, currents, strict=True))
    )
    # TPDO1 carries the actual current back.
    assert wait_for(lambda: [round(s.current, 3) for s in backend.status()] == currents)
    st = backend.status()
    assert all(s.state == "OPERATION ENABLED" and not s.lost for s in st), st
    assert backend.errors == {}, backend.errors
    assert not own & set(heard.ids), sorted(own & set(heard.ids))
    # Had the kernel echoed our frames, the bus watch would count them as a second master on
    # our identifiers, and our heartbeat at twice its rate: neither happened.
    diag = backend.diagnostics()
    assert diag["foreign_frames"] == {}, diag
    assert backend.faults(time.monotonic()) == []
    assert set(heard.ids) >= {od.TPDO1_BASE + n for n in NODES}
    # A third socket sees each of our setpoints exactly once per send.
    frames = []
    while (m := monitor.recv(timeout=0.2)) is not None:
        frames.append(m)
    for n in NODES:
        rpdos = [m for m in frames if m.arbitration_id == od.RPDO1_BASE + n]
        assert len(rpdos) == sends, (n, len(rpdos))


def test_full_transmit_queue_is_counted_and_does_not_stall_the_sender(rig, vcan):
    backend, emu, _monitor = rig
    # A token bucket of ~60 frames/s with room for ~4 frames stands in for a bus that is
    # busier than our setpoints: the queue fills and the kernel answers ENOBUFS.
    ip(
        "tc",
        "qdisc",
        "replace",
        "dev",
        vcan,
        "root",
        "tbf",
        "rate",
        "8kbit",
        "burst",
        "64",
        "limit",
        "64",
    )
    ticks = 200
    for _ in range(ticks):
        backend.send([0.5] * 5)
    # ENOBUFS is the kernel's immediate answer: a send() that waited for room in the queue would
    # never see it. Most of the 1000 setpoints found the queue full and were counted.
    assert backend.errors.get("send_buffer_full", 0) > ticks, backend.errors
    ip("tc", "qdisc", "del", "dev", vcan, "root")
    full = backend.errors["send_buffer_full"]
    for _ in range(20):
        backend.send([0.5] * 5)
        time.sleep(0.05)
    assert backend.errors["send_buffer_full"] == full  # an empty queue takes every frame
    # Our heartbeat may have been among the dropped frames, and a drive that misses it
    # disables itself (0x6007). The loop goes on ticking (a drive left without setpoints would
    # zero itself on its command timeout, which is not what is tested here): status must say
    # what the drives are in, and current flows only while every drive is in operation (one
    # that left makes the wrench unpredictable, so every drive gets zero).
    seen: dict[str, object] = {}

    def tick_agrees() -> bool:
        backend.send([0.5] * 5)
        time.sleep(0.02)
        states = [emu.state(n) for n in NODES]
        want = 0.5 if all(st == "OPERATION ENABLED" for st in states) else 0.0
        seen.update(
            drives=states,
            status=[st.state for st in backend.status()],
            applied=[emu.applied_current(n) for n in NODES],
            want=want,
        )
        return seen["status"] == states and all(a == want for a in seen["applied"])

    assert wait_for(tick_agrees), seen


def _down_then_up(backend, vcan: str) -> None:
    period = backend.bus_params.heartbeat_period
    ip("ip", "link", "set", vcan, "down")
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 6 * period:
            backend.send([1.0] * 5)
            time.sleep(0.05)
        assert backend.errors.get("send_bus_down", 0) > 0, backend.errors
        assert backend.lost(time.monotonic()) == NODES  # no heartbeat crosses a down link
        faults = backend.faults(time.monotonic())
        assert faults and all("lost" in f or "status" in f for f in faults), faults
    finally:
        ip("ip", "link", "set", vcan, "up")


def test_interface_down_is_counted_lost_and_zeroed_then_heard_again(rig, vcan):
    backend, emu, _monitor = rig
    _down_then_up(backend, vcan)
    # The amplifiers heard nothing either: their own command timeout zeroed them.
    assert wait_for(lambda: all(emu.applied_current(n) == 0.0 for n in NODES))
    period = backend.bus_params.heartbeat_period
    assert wait_for(lambda: backend.lost(time.monotonic()) == [], 10 * period + WAIT_S)
    bus_down = backend.errors["send_bus_down"]
    backend.send([1.0] * 5)
    assert backend.errors["send_bus_down"] == bus_down  # the link takes frames again
    # Status says what the drives say, and current flows only through an enabled drive (one
    # that missed our heartbeat for its consumer time has disabled itself, 0x6007).
    for _ in range(10):
        backend.send([1.0] * 5)
        time.sleep(0.05)
    assert wait_for(lambda: [s.state for s in backend.status()] == [emu.state(n) for n in NODES])
    for n in NODES:
        want = 1.0 if emu.state(n) == "OPERATION ENABLED" else 0.0
        assert wait_for(lambda n=n, w=want: emu.applied_current(n) == w), (n, emu.state(n))
