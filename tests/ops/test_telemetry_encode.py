"""Telemetry encoding: one pass for finite records, NaN and infinities as null otherwise."""

import math

from rovd.ops.telemetry import decode, encode


def test_finite_record_round_trips():
    rec = {"seq": 3, "x": [0.1, -2.5e-7, 3.0], "valid": [True, False], "reason": "ok"}
    assert decode(encode(rec)) == rec


def test_non_finite_numbers_become_null_anywhere_in_the_record():
    rec = {"x": [1.0, math.nan], "psi": [[math.inf, 2.0]], "lateness_us": -math.inf, "n": 1}
    out = decode(encode(rec))
    assert out == {"x": [1.0, None], "psi": [[None, 2.0]], "lateness_us": None, "n": 1}


def test_a_text_that_spells_nan_is_kept_as_it_is():
    rec = {"reason": "non-finite state (NaN, Infinity) in x1", "x": [1.0]}
    assert decode(encode(rec)) == rec


def _until(pred, tries=2000):
    import time

    for _ in range(tries):  # not a timing assertion: waits for the subscription to arrive
        if pred():
            return True
        time.sleep(0.001)
    return pred()


def test_xpub_builds_records_only_while_someone_subscribes():
    import zmq

    from rovd.ops.telemetry import TOPIC, TelemetryPublisher

    ctx = zmq.Context()
    try:
        pub = ctx.socket(zmq.XPUB)
        pub.bind("inproc://telemetry-test")
        tp = TelemetryPublisher(pub)
        assert not tp.due()  # nobody listening: no record
        sub = ctx.socket(zmq.SUB)
        sub.connect("inproc://telemetry-test")
        sub.setsockopt(zmq.SUBSCRIBE, TOPIC)
        assert _until(tp.due)
        tp.publish({"seq": 1})
        assert sub.poll(2000) and decode(sub.recv()) == {"seq": 1}
        sub.setsockopt(zmq.UNSUBSCRIBE, TOPIC)
        assert _until(lambda: not tp.due())
        other = ctx.socket(zmq.SUB)
        other.connect("inproc://telemetry-test")
        other.setsockopt(zmq.SUBSCRIBE, b"")  # everything: tick records too
        assert _until(tp.due)
        for s in (sub, other, pub):
            s.close(linger=0)
    finally:
        ctx.term()


def test_a_pub_socket_publishes_every_due_tick():
    import zmq

    from rovd.ops.telemetry import TelemetryPublisher

    ctx = zmq.Context()
    try:
        pub = ctx.socket(zmq.PUB)
        tp = TelemetryPublisher(pub, decimation=2)
        assert [tp.due() for _ in range(4)] == [False, True, False, True]
        pub.close(linger=0)
    finally:
        ctx.term()
