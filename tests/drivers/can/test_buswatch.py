"""Own-frame accounting on echoing buses, and the rate limit on library log lines."""

from __future__ import annotations

import logging

import can
from rovd.drivers.can.buswatch import BusWatch, OwnFrameLedger, claimed_ids
from rovd.drivers.can.logfilter import RateLimit

from .harness import FakeClock


class Sink(can.Listener):
    def __init__(self):
        self.ids = []

    def on_message_received(self, msg):
        self.ids.append(msg.arbitration_id)


def frame(cid, data=b"\x0f\x00\x00\x00"):
    return can.Message(arbitration_id=cid, data=data, is_extended_id=False)


def rig(echo: bool):
    clock = FakeClock()
    ledger = OwnFrameLedger(clock) if echo else None
    foreign = []
    sink = Sink()
    watch = BusWatch(sink, claimed_ids([1, 2], 127), ledger, lambda k, m: foreign.append(k))
    return clock, ledger, watch, sink, foreign


def test_echoes_of_our_own_frames_are_counted_out_exactly():
    _clock, ledger, watch, sink, foreign = rig(echo=True)
    for _ in range(3):
        ledger.add(0x201, b"\x0f\x00\x00\x00")
    ledger.add(0x77F, b"\x05")
    for _ in range(3):
        watch.on_message_received(frame(0x201))
    watch.on_message_received(frame(0x77F, b"\x05"))
    assert foreign == [] and watch.own_echoes == 4
    # one frame more than we sent, even with the very same payload, is someone else's
    watch.on_message_received(frame(0x201))
    watch.on_message_received(frame(0x77F, b"\x05"))
    assert foreign == ["rpdo", "master_heartbeat"]
    # frames of the drives pass to canopen untouched
    watch.on_message_received(frame(0x181))
    assert sink.ids == [0x181]
    assert ledger.sent == {0x201: 3, 0x77F: 1} and ledger.echoed == {0x201: 3, 0x77F: 1}


def test_a_different_payload_on_our_identifier_is_foreign():
    _clock, ledger, watch, _sink, foreign = rig(echo=True)
    ledger.add(0x202, b"\x0f\x00\x00\x00")
    watch.on_message_received(frame(0x202, b"\x0f\x00\xe8\x03"))  # target 1000
    assert foreign == ["rpdo"]
    watch.on_message_received(frame(0x202))  # our echo, late: still ours
    assert foreign == ["rpdo"]


def test_failed_sends_and_lost_echoes_do_not_hide_later_frames():
    clock, ledger, watch, _sink, foreign = rig(echo=True)
    ledger.add(0x000, b"\x80\x01")
    ledger.cancel(0x000, b"\x80\x01")  # send raised: no echo will come
    watch.on_message_received(frame(0x000, b"\x80\x01"))
    assert foreign == ["nmt"]
    ledger.add(0x601, b"\x40\x00\x10\x00\x00\x00\x00\x00")  # echo never comes
    clock.t += 2.0
    ledger.add(0x601, b"\x40\x00\x10\x00\x00\x00\x00\x00")  # the stale entry expires here
    watch.on_message_received(frame(0x601, b"\x40\x00\x10\x00\x00\x00\x00\x00"))
    watch.on_message_received(frame(0x601, b"\x40\x00\x10\x00\x00\x00\x00\x00"))
    assert foreign == ["nmt", "sdo"] and ledger.expired == 1


def test_without_echo_every_frame_on_a_claimed_identifier_is_foreign():
    _clock, _ledger, watch, _sink, foreign = rig(echo=False)
    for cid in (0x201, 0x302, 0x000, 0x77F, 0x602, 0x701, 0x181):
        watch.on_message_received(frame(cid, b"\x01\x00"))
    assert foreign == ["rpdo", "rpdo", "nmt", "master_heartbeat", "sdo"]


def test_library_log_lines_are_rate_limited_with_a_summary():
    clock = FakeClock()
    limit = RateLimit(burst=5, window=10.0, clock=clock)
    log = logging.getLogger("canopen.test_flood")
    log.propagate = False
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record)

    log.addHandler(Keep())
    log.addFilter(limit)
    try:
        for i in range(274):
            log.error("Error in callback for %d", i)
            clock.t += 0.036  # 274 lines in ~10 s
        assert len(records) == 5 and limit.suppressed == 269
        clock.t += 1.0
        log.error("Error in callback for %d", 999)
        assert [r.getMessage() for r in records[5:]] == [
            "269 more lines like 'Error in callback for %d' suppressed in the last 11 s",
            "Error in callback for 999",
        ]
        log.warning("something else")  # another template has its own budget
        assert records[-1].getMessage() == "something else"
    finally:
        log.removeFilter(limit)


def test_the_backend_puts_the_rate_limit_on_canopens_loggers(thr_cfg):
    from rovd.drivers.can import make_backend

    from .harness import fresh_channel, virtual_cfg

    make_backend(virtual_cfg(thr_cfg, fresh_channel()))
    for name in ("canopen.network", "canopen.pdo.base", "canopen.sdo.client", "rovd.drivers.can"):
        assert any(isinstance(f, RateLimit) for f in logging.getLogger(name).filters), name
