"""No other node can drive the thrusters; the backend says what the drives really do.

The CiA 402 backend against the emulated amplifiers and a rogue node (``rovd.hil.rogue``) on one
python-can ``virtual`` bus.
"""

from __future__ import annotations

import asyncio
import threading
import time

import pytest
from rovd.drivers.can import StartupError, make_backend
from rovd.drivers.can import cia402_od as od
from rovd.hil import rogue
from rovd.hil.amplifier import AmplifierEmulator

from .harness import FakeClock, Recorder, enable, fresh_channel, virtual_cfg, wait_until

NODES = [1, 2, 3, 4, 5]


@pytest.fixture
def rig(thr_cfg):
    """(config on a fresh virtual channel, running emulator, recorder, rogue bus)."""
    channel = fresh_channel()
    cfg = virtual_cfg(thr_cfg, channel)
    emu = AmplifierEmulator(NODES, channel=channel)
    rec = Recorder(channel)
    bad = rogue.make_bus("virtual", channel)
    emu.start()
    yield cfg, emu, rec, bad
    emu.stop()
    rec.close()
    bad.shutdown()


def started(cfg, **kw):
    backend = make_backend(cfg, **kw)
    asyncio.run(backend.start())
    return backend


def now(backend) -> float:
    return backend._clock()


def applied(emu) -> list[float]:
    return [emu.applied_current(n) for n in NODES]


def watch_applied(emu, stop: threading.Event, seen: list[float]) -> None:
    """Sample every applied current until ``stop``: the largest |i| lands in ``seen``."""
    while not stop.is_set():
        seen.append(max(abs(i) for i in applied(emu)))
        time.sleep(0.0005)


def flood_while_sampling(emu, fn) -> float:
    """Run the rogue ``fn`` while sampling the applied currents; the largest |i| seen [A]."""
    stop = threading.Event()
    seen: list[float] = []
    t = threading.Thread(target=watch_applied, args=(emu, stop, seen))
    t.start()
    try:
        fn()
    finally:
        stop.set()
        t.join()
    return max(seen)


# -- drives out of operation whenever rovd does not command them ---------------------------


def test_not_commanding_takes_every_drive_out_of_operation(rig):
    cfg, emu, rec, _bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([3.0] * 5)
        assert wait_until(lambda: applied(emu) == [3.0] * 5)
        # e-stop, fault and mode off all reach the backend as "nothing commanded"
        out = backend.send([3.0] * 5, enable=False)
        assert list(out) == [0.0] * 5
        assert all(rec.setpoints(n)[-1] == (od.CW_DISABLE_VOLTAGE, 0) for n in NODES)
        assert wait_until(lambda: all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES))
        assert wait_until(lambda: all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES))
        assert applied(emu) == [0.0] * 5
        assert backend.drive_state == "disabled"
        assert backend.faults(now(backend)) == []
        # and back: enabling again walks the state machine to real current
        enable(backend)
        backend.send([1.5] * 5)
        assert wait_until(lambda: applied(emu) == [1.5] * 5)
    finally:
        asyncio.run(backend.stop())


@pytest.mark.parametrize("walk", [False, True])
def test_rogue_rpdo_flood_while_not_commanding_moves_nothing_and_is_reported(rig, walk):
    cfg, emu, _rec, bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([0.0] * 5, enable=False)
        assert wait_until(lambda: all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES))
        worst = flood_while_sampling(
            emu, lambda: rogue.rpdo_flood(bad, NODES, duration=0.3, walk=walk)
        )
        assert worst == 0.0
        assert all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES)
        faults = backend.faults(now(backend))
        first = "0x0006, target 0" if walk else "0x000F, target 1000"
        assert any(f"foreign RPDO on 0x201 (controlword {first}" in f for f in faults), faults
        assert backend.diagnostics()["errors"]["foreign_rpdo"] > 100
    finally:
        asyncio.run(backend.stop())


def test_second_master_starting_the_drives_is_undone_and_reported(rig):
    cfg, emu, _rec, bad = rig
    backend = started(cfg)
    stop = threading.Event()
    try:
        enable(backend)
        backend.send([0.0] * 5, enable=False)
        t = threading.Thread(target=rogue.second_master, args=(bad, NODES), kwargs={"stop": stop})
        t.start()
        # the loop goes on ticking (not commanding): every tick puts a drive heard
        # OPERATIONAL back to pre-operational and disabled
        faults: list[str] = []
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            backend.send([0.0] * 5, enable=False)
            faults += backend.faults(now(backend))
            time.sleep(0.01)
        stop.set()
        t.join()
        text = "\n".join(faults)
        assert "a second master heartbeat on 0x77F" in text
        assert "NMT start for node 1 that rovd did not send" in text
        assert "foreign RPDO on 0x201" in text
        for _ in range(30):
            backend.send([0.0] * 5, enable=False)
            time.sleep(0.01)
        assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
        assert all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES)
        assert wait_until(lambda: applied(emu) == [0.0] * 5)
    finally:
        stop.set()
        asyncio.run(backend.stop())


def test_foreign_rpdo_while_commanding_is_a_fault(rig):
    cfg, _emu, _rec, bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([1.0] * 5)
        backend.faults(now(backend))
        rogue.rpdo_flood(bad, [3], duration=0.02)
        faults = backend.faults(now(backend))
        assert any(f.startswith("foreign RPDO on 0x203") for f in faults), faults
    finally:
        asyncio.run(backend.stop())


# -- enabling: one step per tick, confirmed, bounded ----------------------------------------


def test_enabling_walks_the_state_machine_one_confirmed_step_at_a_time(rig):
    cfg, _emu, rec, _bad = rig
    backend = started(cfg)
    try:
        rec.drain()
        enable(backend, [4.0] * 5)
        cws = [cw for cw, _t in rec.setpoints(2)]
        steps = [c for i, c in enumerate(cws) if i == 0 or c != cws[i - 1]]
        assert steps == [od.CW_SHUTDOWN, od.CW_SWITCH_ON, od.CW_ENABLE_OPERATION]
        assert all(t == 0 for _cw, t in rec.setpoints(2))  # no target before all are enabled
        nmt = [bytes(m.data) for m in rec.frames if m.arbitration_id == od.NMT_ID]
        assert bytes([od.NMT_START, 2]) in nmt
        assert list(backend.send([4.0] * 5)) == [4.0] * 5
    finally:
        asyncio.run(backend.stop())


def test_a_faulted_drive_fails_enabling_with_its_name_and_state(rig):
    cfg, emu, _rec, _bad = rig
    backend = started(cfg)
    try:
        emu.inject_fault(4)
        end = time.monotonic() + 2.0
        faults: list[str] = []
        while not faults and time.monotonic() < end:
            out = backend.send([2.0] * 5)
            assert list(out) == [0.0] * 5
            faults = backend.faults(now(backend))
            time.sleep(0.005)
        assert faults == ["amplifier 4: FAULT (EMCY 0x2310) while enabling; reset to clear it"]
        assert applied(emu) == [0.0] * 5
    finally:
        asyncio.run(backend.stop())


def test_enabling_is_bounded_in_time(rig):
    cfg, emu, _rec, _bad = rig
    clock = FakeClock()
    backend = started(cfg, clock=clock, enable_timeout=0.5)
    try:
        end = time.monotonic() + 2.0  # its first heartbeat, or the fault names no NMT state
        while backend.last_heard(3) is None and time.monotonic() < end:
            time.sleep(0.005)
        emu.set_lost(3, True)  # deaf: never answers NMT start
        for _ in range(10):
            backend.send([1.0] * 5)
            time.sleep(0.005)
        assert backend.faults(clock.t) == [] or "lost" in backend.faults(clock.t)[0]
        clock.t += 0.6
        backend.send([1.0] * 5)
        faults = backend.faults(clock.t)
        assert any(
            f.startswith("amplifier 3: no status PDO (NMT PRE-OPERATIONAL) after 0.60 s")
            for f in faults
        ), faults
    finally:
        asyncio.run(backend.stop())


# -- supervision while commanding -------------------------------------------------------------


def run_ticks(backend, currents, seconds: float) -> list[str]:
    """Tick at ~100 Hz for ``seconds``; every fault reason seen."""
    seen: list[str] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        backend.send(currents)
        seen += backend.faults(now(backend))
        time.sleep(0.01)
    return seen


def test_spoofed_heartbeat_does_not_hide_a_silent_amplifier(rig):
    cfg, emu, _rec, bad = rig
    backend = started(cfg, status_period=0.01)
    stop = threading.Event()
    try:
        enable(backend)
        assert run_ticks(backend, [2.0] * 5, 0.1) == []
        emu.set_lost(3, True)
        t = threading.Thread(
            target=rogue.spoof_heartbeat, args=(bad, 3), kwargs={"period": 0.05, "stop": stop}
        )
        t.start()
        seen = run_ticks(backend, [2.0] * 5, 0.4)
        assert any(f.startswith("amplifier 3: status PDOs stopped") for f in seen), seen
        assert not any("lost" in f for f in seen)  # the heartbeat really was spoofed
    finally:
        stop.set()
        asyncio.run(backend.stop())


def test_nmt_stop_from_elsewhere_is_seen_while_commanding(rig):
    cfg, emu, _rec, bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        run_ticks(backend, [2.0] * 5, 0.05)
        rogue.nmt(bad, "stop", 3)
        seen = run_ticks(backend, [2.0] * 5, 0.2)
        assert "NMT stop for node 3 that rovd did not send" in seen
        assert any(f.startswith("amplifier 3: NMT STOPPED while commanding") for f in seen)
        assert emu.applied_current(3) == 0.0
    finally:
        asyncio.run(backend.stop())


def test_actual_current_disagreeing_with_the_command_is_a_fault(rig):
    cfg, emu, _rec, _bad = rig
    backend = started(cfg, status_period=0.01, mismatch_s=0.2)
    try:
        enable(backend)
        assert run_ticks(backend, [5.0] * 5, 0.3) == []  # tracking: no complaint
        emu.set_output_scale(2, 0.0)  # an open phase: OPERATION ENABLED, no current
        seen = run_ticks(backend, [5.0] * 5, 0.5)
        hits = [f for f in seen if f.startswith("amplifier 2: actual 0.00 A against 5.00 A")]
        assert hits, seen
        assert not any(f.startswith("amplifier 1") for f in seen)
    finally:
        asyncio.run(backend.stop())


def test_a_stall_the_daemon_accepts_does_not_disable_the_drives(rig):
    cfg, emu, _rec, _bad = rig
    backend = started(cfg, stall_tolerance=0.25)
    try:
        assert emu._drives[1].node.sdo[0x1016][1].raw & 0xFFFF == 350  # 0.25 + 2 x 50 ms
        enable(backend)
        run_ticks(backend, [2.0] * 5, 0.1)
        time.sleep(0.2)  # the loop stalls: no setpoints, no heartbeat
        seen = run_ticks(backend, [2.0] * 5, 0.3)
        assert seen == []  # nothing lost: the stall is excused until the queue is heard
        assert all(emu.state(n) == "OPERATION ENABLED" for n in NODES)
        assert applied(emu) == [2.0] * 5
    finally:
        asyncio.run(backend.stop())


def test_a_stall_that_trips_the_drives_is_reported_not_silent(rig):
    cfg, _emu, _rec, _bad = rig
    backend = started(cfg)  # no stall tolerance: the drives' watch is 150 ms
    try:
        enable(backend)
        run_ticks(backend, [2.0] * 5, 0.1)
        time.sleep(0.3)
        seen = run_ticks(backend, [2.0] * 5, 0.1)
        assert any("SWITCH ON DISABLED while commanding" in f for f in seen), seen
    finally:
        asyncio.run(backend.stop())


# -- reboot, reset, re-initialisation --------------------------------------------------------


def test_reset_reinitialises_a_rebooted_drive_and_thrust_comes_back(rig):
    cfg, emu, _rec, _bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        run_ticks(backend, [2.0] * 5, 0.05)
        emu.reboot(3)  # configuration lost: heartbeat 100 ms, no consumer watch
        seen = run_ticks(backend, [2.0] * 5, 0.1)
        assert "amplifier 3: rebooted (boot-up message)" in seen
        assert emu._drives[3].node.sdo[0x1017].raw == 100
        # the daemon faults, stops commanding; the operator resets
        backend.send([0.0] * 5, enable=False)
        backend.reinit()
        assert wait_until(lambda: not backend.diagnostics()["reinit_running"])
        assert backend.faults(now(backend)) == []
        assert emu._drives[3].node.sdo[0x1017].raw == 50  # configured again
        enable(backend)
        backend.send([2.0] * 5)
        assert wait_until(lambda: applied(emu) == [2.0] * 5)
    finally:
        asyncio.run(backend.stop())


def test_reset_says_why_a_drive_cannot_come_back(rig):
    cfg, emu, _rec, _bad = rig
    backend = started(cfg)
    try:
        emu.set_lost(5, True)
        assert wait_until(lambda: 5 in backend.lost(now(backend)))
        backend.send([0.0] * 5, enable=False)
        backend.reinit()
        assert wait_until(lambda: not backend.diagnostics()["reinit_running"])
        assert "amplifier 5: cannot re-initialise: no heartbeat" in backend.faults(now(backend))
    finally:
        asyncio.run(backend.stop())


def test_nmt_reset_from_elsewhere_reboots_the_drive_and_is_reported(rig):
    cfg, emu, _rec, bad = rig
    backend = started(cfg)
    try:
        backend.send([0.0] * 5, enable=False)
        rogue.nmt(bad, "reset", 2)
        assert wait_until(lambda: emu._drives[2].node.sdo[0x1017].raw == 100)
        seen = run_ticks(backend, [0.0] * 5, 0.05)
        assert "NMT reset node for node 2 that rovd did not send" in seen
        assert "amplifier 2: rebooted (boot-up message)" in seen
        assert 2 in backend.diagnostics()["needs_config"]
    finally:
        asyncio.run(backend.stop())


# -- start-up -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("attack", "what"),
    [
        (lambda bus, stop: rogue.spoof_heartbeat(bus, 127, stop=stop, duration=3), "0x77F"),
        (lambda bus, stop: rogue.rpdo_flood(bus, [1], target=0, stop=stop, duration=3), "0x201"),
    ],
)
def test_startup_refuses_when_another_master_is_on_the_bus(rig, attack, what):
    cfg, emu, rec, bad = rig
    stop = threading.Event()
    t = threading.Thread(target=attack, args=(bad, stop))
    t.start()
    try:
        time.sleep(0.02)
        rec.drain()
        backend = make_backend(cfg)
        with pytest.raises(StartupError, match=f"another master is on the bus .*{what}"):
            asyncio.run(backend.start())
        asyncio.run(backend.stop())
        stop.set()
        t.join()
        # the refused backend never sent a frame: no SDO, no NMT, no heartbeat of its own
        frames = rec.drain()
        ours = [m for m in frames if m.arbitration_id in (0x000, 0x601, 0x602, 0x603)]
        assert ours == []
        assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
        assert emu._drives[1].node.sdo[0x1017].raw == 100  # never configured
    finally:
        stop.set()
        t.join()


def test_reception_on_the_event_loop_counts_a_receive_error_and_goes_on():
    import asyncio

    import can
    from rovd.drivers.can.cia402_pdo import DrainingNotifier, ErrorFrameCounter

    class Backend:
        def __init__(self):
            self.errors = {}

        def count(self, kind):
            self.errors[kind] = self.errors.get(kind, 0) + 1

    class Bus:  # recv fails once (a malformed datagram), then delivers one frame
        def __init__(self):
            self.items = [can.CanOperationError("bad datagram"), can.Message(arbitration_id=1)]

        def recv(self, timeout=None):
            if not self.items:
                return None
            item = self.items.pop(0)
            if isinstance(item, Exception):
                raise item
            return item

    got = []
    backend = Backend()
    loop = asyncio.new_event_loop()
    try:
        n = DrainingNotifier.__new__(DrainingNotifier)  # no reader registered: called directly
        n.listeners = [got.append, ErrorFrameCounter(backend.count)]
        n._loop = loop
        n._on_message_available(Bus())
    finally:
        loop.close()
    assert backend.errors == {"receive_failed": 1}
    assert [m.arbitration_id for m in got] == [1]


def test_a_backlog_of_heartbeats_is_no_second_sender_but_a_double_rate_is(rig):
    """The rate watch counts frames over their own receive times: a notifier thread starved
    by a busy host hands over 3.5 s of heartbeats at once (the vcan VM did, and faulted as
    "heartbeats at 3.5x the configured rate"); twice the rate at the bus is a second sender."""
    cfg, _emu, _rec, _bad = rig
    backend = started(cfg)
    try:
        enable(backend)
        period = backend.bus_params.heartbeat_period
        hb = od.HEARTBEAT_BASE + 2
        backend._supervision.events()
        t0 = time.time()
        for k in range(int(3.5 / period)):  # all at once now, stamped when they came in
            backend._on_heartbeat(hb, bytearray([0x05]), t0 + k * period)
        assert not [r for r in backend._supervision.events() if "configured rate" in r]
        t1 = t0 + 10.0
        for k in range(int(4.0 / period)):  # three senders on one identifier
            backend._on_heartbeat(hb, bytearray([0x05]), t1 + k * period / 3)
        assert [r for r in backend._supervision.events() if "amplifier 2: heartbeats at" in r]
    finally:
        asyncio.run(backend.stop())
