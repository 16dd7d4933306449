"""The CiA 402 backend against five emulated amplifiers on a python-can ``virtual`` bus."""

from __future__ import annotations

import asyncio
import errno
import math

import can
import numpy as np
import pytest
from rovd.drivers.can import StartupError, ThrusterError, make_backend
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import DropOwnFrames
from rovd.drivers.can.cia402 import Cia402Backend
from rovd.hil.amplifier import AmplifierEmulator, next_state

from rovd.control.allocation import Allocator

from .harness import FakeClock, Recorder, enable, fresh_channel, virtual_cfg, wait_until


@pytest.fixture
def rig(thr_cfg):
    """(config on a fresh virtual channel, running emulator, recorder)."""
    channel = fresh_channel()
    cfg = virtual_cfg(thr_cfg, channel)
    emu = AmplifierEmulator([u.node_id for u in cfg.unit], channel=channel)
    rec = Recorder(channel)
    emu.start()
    yield cfg, emu, rec
    emu.stop()
    rec.close()


def started(cfg, **kw) -> Cia402Backend:
    backend = make_backend(cfg, **kw)
    asyncio.run(backend.start())
    return backend


def stop(backend) -> None:
    asyncio.run(backend.stop())


NODES = [1, 2, 3, 4, 5]


def test_startup_configures_five_nodes_and_leaves_them_out_of_operation(rig):
    cfg, emu, rec = rig
    backend = started(cfg)
    try:
        st = backend.status()
        assert [s.node for s in st] == NODES
        assert not any(s.fault or s.lost for s in st)
        # no target from anyone is applied until rovd commands current
        assert all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES)
        assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
        assert all(emu.applied_current(n) == 0.0 for n in NODES)
        assert backend.drive_state == "disabled"
        assert rec.setpoints(1) == []  # configured by SDO only
        enable(backend)
        assert all(emu.state(n) == "OPERATION ENABLED" for n in NODES)
        assert all(
            s.state == "OPERATION ENABLED" and s.nmt == "OPERATIONAL" for s in backend.status()
        )
        # enabled with a zero target: no non-zero setpoint was ever sent on the way
        assert all(t == 0 for n in NODES for _cw, t in rec.setpoints(n))
        # the drives were configured as asked: heartbeat period, mode, RPDO deadline
        drive = emu._drives[3].node
        assert drive.sdo[0x1017].raw == 50
        assert drive.sdo[0x6060].raw == od.MODE_PROFILE_TORQUE
        assert drive.sdo[0x1400][5].raw == 100
        assert drive.sdo[0x1016][1].raw == 127 << 16 | 150
    finally:
        stop(backend)


def test_setpoints_match_tau_over_kt_through_allocation(rig):
    cfg, emu, rec = rig
    alloc = Allocator(cfg)
    tau = np.array([60.0, -20.0, 40.0, 8.0])
    a = alloc.allocate(tau)
    assert a.valid and not a.saturated.any()
    backend = started(cfg)
    try:
        enable(backend)
        backend.send(a.currents.tolist())
        for n, i in zip(NODES, a.currents, strict=True):
            assert rec.setpoints(n)[-1] == (od.CW_ENABLE_OPERATION, round(i / 10.0 * 1000))
        assert wait_until(
            lambda: all(
                abs(emu.applied_current(n) - i) <= 0.005
                for n, i in zip(NODES, a.currents, strict=True)
            )
        )
        # the bench's view: thrust f = k_t * i from the applied currents gives back τ
        applied = [emu.applied_current(n) for n in NODES]
        np.testing.assert_allclose(alloc.b @ alloc.forces_for(applied), tau, atol=0.2)
        # and the backend sees the actual currents in the status PDOs
        assert wait_until(
            lambda: all(
                abs(s.current - i) <= 0.005
                for s, i in zip(backend.status(), a.currents, strict=True)
            )
        )
    finally:
        stop(backend)


def test_currents_clipped_to_limit(rig):
    cfg, _emu, rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send(np.array([25.0, -25.0, 0.0, 0.0, 1.2345]))  # limit 10 A; numpy is fine
        assert rec.setpoints(1)[-1][1] == 1000 and rec.setpoints(2)[-1][1] == -1000
        assert rec.setpoints(5)[-1][1] == 123  # per mille of the 10 A rated current
    finally:
        stop(backend)


def test_heartbeat_loss_detected_within_three_periods(rig):
    cfg, emu, _rec = rig
    clock = FakeClock(1000.0)
    backend = started(cfg, clock=clock)
    period = cfg.can.heartbeat_period
    others = [n for n in NODES if n != 3]

    def fresh(nodes):  # every node in `nodes` has a heartbeat stamped at the clock's time
        return lambda: all(backend.status()[n - 1].heartbeat_age == 0.0 for n in nodes)

    try:
        enable(backend)
        assert wait_until(fresh(NODES))
        assert backend.lost(clock.t) == []
        emu.set_lost(3, True)
        # A tiny step, then fresh beats from the others: anything node 3 had in flight was
        # processed before them (one notifier thread, FIFO), so its stamp is now final.
        clock.t += 0.001
        assert wait_until(fresh(others))
        t_last = clock.t
        clock.t = t_last + 3.5 * period
        assert wait_until(fresh(others))
        assert backend.lost(clock.t) == [3]
        assert 3 not in backend.lost(t_last + 2.9 * period)  # not before three periods
        st3 = backend.status()[2]
        assert st3.lost and st3.heartbeat_age >= 3.5 * period - 0.0011
        # a lost amplifier makes the backend zero every thruster
        backend.send([1.0] * 5)
        assert backend.errors.get("unhealthy_zeroed", 0) == 1
    finally:
        stop(backend)


def test_heartbeat_loss_on_real_clock_zeroes_all(rig):
    cfg, emu, rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([2.0] * 5)
        assert wait_until(lambda: emu.applied_current(1) == 2.0)
        emu.set_lost(4, True)

        def lost_and_zeroed():
            backend.send([2.0] * 5)
            return backend.lost(backend._clock()) == [4]

        assert wait_until(lost_and_zeroed, timeout=3.0)
        backend.send([2.0] * 5)  # node 4 stays silent, so this one is certainly zeroed
        assert all(rec.setpoints(n)[-1][1] == 0 for n in NODES)
        assert wait_until(lambda: all(emu.applied_current(n) == 0.0 for n in NODES if n != 4))
    finally:
        stop(backend)


def test_emulator_command_timeout_zeroes_current(rig):
    cfg, emu, _rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([3.0, 0, 0, 0, -3.0])
        assert wait_until(lambda: emu.applied_current(5) == -3.0)
        # the loop "hangs": no more setpoints. The drive's own deadline (100 ms) zeroes it.
        assert wait_until(lambda: emu.applied_current(1) == 0.0 and emu.applied_current(5) == 0.0)
        assert emu.timeouts(1) == 1 and emu.timeouts(5) == 1
        assert emu.state(1) == "OPERATION ENABLED"  # zero current, not a fault
        # setpoints coming back are obeyed again
        backend.send([1.0, 0, 0, 0, 0])
        assert wait_until(lambda: emu.applied_current(1) == 1.0)
    finally:
        stop(backend)


# -- safety: the last setpoint on the bus for every node is zero --------------------------


def assert_last_zero(rec):
    for n in NODES:
        sp = rec.setpoints(n)
        assert sp, f"node {n}: no setpoint at all"
        assert sp[-1][1] == 0, f"node {n}: last setpoint {sp[-1]}"


def test_zero_on_normal_exit(rig):
    cfg, emu, rec = rig
    backend = started(cfg)
    enable(backend)
    backend.send([4.0, 4.0, -4.0, 2.0, 2.0])
    assert wait_until(lambda: emu.applied_current(3) == -4.0)
    stop(backend)
    stop(backend)  # idempotent
    assert_last_zero(rec)
    assert all(rec.setpoints(n)[-1] == (od.CW_DISABLE_VOLTAGE, 0) for n in NODES)  # disabled
    assert wait_until(lambda: all(emu.applied_current(n) == 0.0 for n in NODES))
    assert wait_until(lambda: all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES))
    assert all(emu.nmt_state(n) == "PRE-OPERATIONAL" for n in NODES)
    with pytest.raises(ThrusterError):
        backend.send([0.0] * 5)


def test_zero_keeps_state(rig):
    cfg, emu, rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([5.0] * 5)
        backend.zero()  # what the daemon does on the way out, before stop()
        assert_last_zero(rec)
        assert wait_until(lambda: all(emu.applied_current(n) == 0.0 for n in NODES))
    finally:
        stop(backend)


def test_zero_on_exception(rig):
    cfg, _emu, rec = rig

    async def main():
        async with make_backend(cfg) as backend:
            backend.send([5.0, 5.0, 5.0, 5.0, 5.0])
            raise RuntimeError("controller blew up")

    with pytest.raises(RuntimeError, match="blew up"):
        asyncio.run(main())
    assert_last_zero(rec)


def test_zero_on_fault(rig):
    cfg, emu, rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([5.0] * 5)
        emu.inject_fault(2)
        assert wait_until(lambda: backend.status()[1].fault)
        assert backend.status()[1].state == "FAULT"
        assert wait_until(lambda: backend.status()[1].error_code == 0x2310)
        assert wait_until(lambda: backend.errors.get("emcy", 0) == 1)
        backend.send([5.0] * 5)
        assert_last_zero(rec)
        assert backend.errors["unhealthy_zeroed"] == 1
        assert "amplifier 2: FAULT while commanding (EMCY 0x2310)" in backend.faults(
            backend._clock()
        )
    finally:
        stop(backend)


def test_non_finite_current_never_becomes_a_frame(rig):
    cfg, _emu, rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        before = len(rec.drain())
        for bad in (math.nan, math.inf, -math.inf):
            with pytest.raises(ValueError, match="non-finite"):
                backend.send([1.0, 1.0, bad, 1.0, 1.0])
        with pytest.raises(ValueError, match="expected 5"):
            backend.send([1.0] * 4)
        new = [m for m in rec.drain()[before:] if od.RPDO1_BASE < m.arbitration_id < 0x280]
        assert new == []
        # through the allocation a NaN τ is the zero allocation, which sends zeros
        a = Allocator(cfg).allocate(np.array([1.0, math.nan, 0.0, 0.0]))
        backend.send(a.currents.tolist())
        assert_last_zero(rec)
    finally:
        stop(backend)


def test_bus_errors_counted_never_raised(rig):
    cfg, _emu, _rec = rig
    backend = started(cfg)
    try:
        enable(backend)

        def full(msg, timeout=None):
            raise can.CanOperationError("No buffer space available", error_code=errno.ENOBUFS)

        real = backend._bus.send
        backend._bus.send = full
        backend.send([1.0] * 5)
        backend.zero()
        assert backend.errors["send_buffer_full"] >= 10
        backend._bus.send = lambda msg, timeout=None: (_ for _ in ()).throw(OSError("down"))
        backend.send([1.0] * 5)
        assert backend.errors["send_failed"] >= 5
        backend._bus.send = real
    finally:
        stop(backend)


def test_send_before_start_refused(thr_cfg):
    backend = make_backend(virtual_cfg(thr_cfg, fresh_channel()))
    with pytest.raises(ThrusterError, match="not started"):
        backend.send([0.0] * 5)
    backend.zero()  # harmless no-op


def test_startup_without_amplifiers_fails_clearly(thr_cfg):
    cfg = virtual_cfg(thr_cfg, fresh_channel(), startup_timeout=0.3)
    rec = Recorder(cfg.can.channel)
    backend = make_backend(cfg)
    with pytest.raises(StartupError, match="node 1: no SDO answer"):
        asyncio.run(backend.start())
    assert not backend.started
    # whatever was sent on the way out zeroes every node
    assert all(sp[-1][1] == 0 for n in NODES if (sp := rec.setpoints(n)))
    rec.close()


def test_startup_refuses_wrong_rated_current(thr_cfg):
    channel = fresh_channel()
    cfg = virtual_cfg(thr_cfg, channel, startup_timeout=2.0)
    emu = AmplifierEmulator(
        NODES, channel=channel, rated_current={1: 10, 2: 10, 3: 8, 4: 10, 5: 10}
    )
    emu.start()
    try:
        with pytest.raises(StartupError, match=r"node 3: drive's rated current 0x6075 = 8000 mA"):
            asyncio.run(make_backend(cfg).start())
        assert all(emu.applied_current(n) == 0.0 for n in NODES)
    finally:
        emu.stop()


def test_unknown_backend_name(thr_cfg):
    with pytest.raises(ValueError, match="unknown thruster backend"):
        make_backend(thr_cfg.model_copy(update={"backend": "tecnadyne"}))


def test_drop_own_frames():
    seen = []

    class Sink(can.Listener):
        def on_message_received(self, msg):
            seen.append(msg.arbitration_id)

    f = DropOwnFrames(Sink(), {0x201, 0x000})
    for i in (0x201, 0x181, 0x000, 0x701):
        f.on_message_received(can.Message(arbitration_id=i, is_extended_id=False))
    assert seen == [0x181, 0x701] and f.dropped == 2


@pytest.mark.parametrize(
    ("state", "cw", "after"),
    [
        ("SWITCH ON DISABLED", 0x06, "READY TO SWITCH ON"),
        ("READY TO SWITCH ON", 0x07, "SWITCHED ON"),
        ("SWITCHED ON", 0x0F, "OPERATION ENABLED"),
        ("OPERATION ENABLED", 0x06, "READY TO SWITCH ON"),
        ("OPERATION ENABLED", 0x00, "SWITCH ON DISABLED"),
        ("OPERATION ENABLED", 0x02, "QUICK STOP ACTIVE"),
        ("SWITCH ON DISABLED", 0x0F, "SWITCH ON DISABLED"),  # no shortcut from disabled
        ("FAULT", 0x0F, "FAULT"),
        ("FAULT", 0x80, "SWITCH ON DISABLED"),
    ],
)
def test_emulator_state_machine(state, cw, after):
    assert next_state(state, cw, last_cw=0) == after


def test_drive_disables_itself_when_the_daemon_falls_silent(rig):
    cfg, emu, _rec = rig
    backend = started(cfg)
    try:
        enable(backend)
        backend.send([2.0] * 5)  # our heartbeat arms each drive's consumer (0x1016)
        assert wait_until(lambda: emu.applied_current(1) == 2.0)
        # no more ticks: the RPDO deadline zeroes the current, then the consumer heartbeat
        # (3 x 50 ms) trips the abort-connection reaction 0x6007 = 2, disable voltage
        assert wait_until(lambda: all(emu.state(n) == "SWITCH ON DISABLED" for n in NODES))
        assert all(emu.applied_current(n) == 0.0 for n in NODES)
        assert wait_until(lambda: all(s.state == "SWITCH ON DISABLED" for s in backend.status()))
        backend.send([2.0] * 5)  # the loop comes back: nothing flows until re-enabled
        assert backend.errors["unhealthy_zeroed"] == 1
        faults = backend.faults(backend._clock())
        assert "amplifier 1: SWITCH ON DISABLED while commanding" in faults[0]
    finally:
        stop(backend)


def test_lost_before_any_heartbeat_is_everyone(thr_cfg):
    backend = make_backend(virtual_cfg(thr_cfg, fresh_channel()))
    assert backend.lost(0.0) == NODES
    assert all(s.lost and s.heartbeat_age == math.inf for s in backend.status())


def test_reception_outlives_the_loop_that_ran_start(rig, monkeypatch):
    # A bus with a file descriptor (socketcan, udp_multicast) could be read by an event loop;
    # start() must not hand reception to the loop that ran it, which may end (here: at once,
    # as asyncio.run does): the backend would go deaf, every drive "lost". Only the control
    # loop, which runs for as long as the backend, takes reception over (receive_in).
    import os

    r, w = os.pipe()  # a descriptor that never becomes readable: frames come only by thread
    monkeypatch.setattr(can.interfaces.virtual.VirtualBus, "fileno", lambda self: r, raising=False)
    cfg, _emu, _rec = rig
    backend = started(cfg)
    try:
        assert backend.diagnostics()["receiving"] == "notifier thread"
        enable(backend)  # heartbeats and status PDOs are heard: the drives come into operation
        assert backend.faults(backend._clock()) == []
    finally:
        stop(backend)
        os.close(r)
        os.close(w)
