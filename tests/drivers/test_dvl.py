"""The Water Linked DVL driver: the serial packets of HARDWARE_PROTOCOLS §9.1 and the TCP JSON
stream, their encoders, bottom lock lost as NaN (never zero), high temperature, garbage, and a
reconnect over a pseudo-terminal and over a real loopback TCP link."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import socket
import threading
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rovd.drivers.dvl import (
    DvlDriver,
    crc8,
    encode_json_position,
    encode_json_velocity,
    encode_wrp,
    encode_wrx,
    encode_wrz,
)
from rovd.drivers.measurement import Measurement

from tests.drivers.pty_helpers import Pty, linked, replug, stop, wait_for

# HARDWARE_PROTOCOLS.md §9.1, verbatim: its CRC-8 over everything before '*' is 0x50
WRZ_EXAMPLE = (
    b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50\n"
)
COV = (1e-4, 0.0, 0.0, 0.0, 2e-4, 0.0, 0.0, 0.0, 3e-4)
PROPS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _one(d: DvlDriver, data: bytes, t: float = 1.0) -> Measurement:
    out = d.feed(data, t)
    assert len(out) == 1, (out, d.health.rejected)
    return out[0]


def test_crc8_check_value_and_the_reference_example() -> None:
    assert crc8(b"123456789") == 0xF4
    assert crc8(WRZ_EXAMPLE.split(b"*")[0]) == 0x50  # the example's own *50


def test_the_reference_wrz_example_decodes() -> None:
    d = DvlDriver("loop://")
    m = _one(d, WRZ_EXAMPLE, 3.0)
    v = m.values
    assert (m.t, m.sensor) == (3.0, "dvl")
    assert (v["vx"], v["vy"], v["vz"], v["valid"]) == (0.12, -0.4, 2.0, 1.0)
    assert (v["altitude"], v["fom"]) == (1.3, 1.855)
    assert (v["var_vx"], v["var_vy"], v["var_vz"]) == (1e-07, 1.2, 1e9)  # the diagonal
    assert v["latency"] == pytest.approx(7e-6)  # tot 14 us - tov 7 us
    assert v["status"] == 1.0 and d.high_temperature and d.high_temperature_reports == 1
    assert d.health.rejected == {}  # a hot DVL is reported, not refused


def test_no_bottom_lock_is_nan_never_zero() -> None:
    d = DvlDriver("loop://")
    for frame in (
        encode_wrz(0.3, 0.2, 0.1, False, -1.0, 0.5, COV, 10, 20, 100.0),
        encode_json_velocity(0.3, 0.2, 0.1, False, -1.0, 0.5, COV, 10, 20, 100.0),
        encode_wrx(0.3, 0.2, 0.1, False, -1.0, 0.5),
        # what the DVL itself writes when it has lost the bottom: zeros
        encode_wrz(0.0, 0.0, 0.0, False, 0.0, 0.0, COV, 10, 20, 100.0),
    ):
        v = _one(d, frame).values
        assert all(math.isnan(v[k]) for k in ("vx", "vy", "vz")), frame
        assert v["valid"] == 0.0 and math.isnan(v["altitude"])


def test_a_wrz_round_trip_and_the_status_clears() -> None:
    d = DvlDriver("loop://")
    v = _one(d, encode_wrz(0.1234, -0.5, 0.02, True, 12.5, 0.003, COV, 1_000, 201_000, 95.0)).values
    assert (v["vx"], v["vy"], v["vz"], v["altitude"], v["fom"]) == (0.1234, -0.5, 0.02, 12.5, 0.003)
    assert (v["var_vx"], v["var_vy"], v["var_vz"]) == (1e-4, 2e-4, 3e-4)
    assert v["latency"] == pytest.approx(0.2)
    _one(d, encode_wrz(0, 0, 0, True, 1, 0, COV, 1, 2, 1, status=1))
    assert d.high_temperature
    _one(d, encode_wrz(0, 0, 0, True, 1, 0, COV, 1, 2, 1, status=0))
    assert not d.high_temperature and d.high_temperature_reports == 1


def test_latency_is_nan_without_usable_stamps() -> None:
    d = DvlDriver("loop://")
    for tov, tot in ((0, 0), (500, 100), (1, 10**9)):  # unset, reversed, 1000 s late
        assert math.isnan(
            _one(d, encode_wrz(0, 0, 0, True, 1, 0, COV, tov, tot, 1)).values["latency"]
        )
    assert math.isnan(_one(d, encode_wrx(0.1, 0, 0, True, 1, 0)).values["var_vx"])  # no covariance


def test_dead_reckoning_serial_and_json() -> None:
    d = DvlDriver("loop://")
    for frame in (
        encode_wrp(49056.809, 12.43, -64.22, 1.03, 0.4, 0.2, -0.1, 183.0, status=0),
        encode_json_position(49056.809, 12.43, -64.22, 1.03, 0.4, 0.2, -0.1, 183.0),
    ):
        v = _one(d, frame).values
        assert (v["dr_x"], v["dr_y"], v["dr_z"], v["dr_std"]) == (12.43, -64.22, 1.03, 0.4)
        assert v["dr_yaw"] == pytest.approx(math.radians(183.0))
        assert v["dr_pitch"] == pytest.approx(math.radians(-0.1))
        assert v["status"] == 0.0 and "vx" not in v


def test_a_dead_reckoning_report_never_hides_the_velocity_before_it() -> None:
    # The loop reads one measurement per sensor a tick: a wrp arriving right after a wrz in
    # the same tick must leave the velocity as the DVL's state.
    d = DvlDriver("loop://")
    wrz = encode_wrz(0.1, -0.2, 0.0, True, 2.0, 0.01, COV, 10, 20, 100.0)
    wrp = encode_wrp(49056.809, 12.43, -64.22, 1.03, 0.4, 0.2, -0.1, 183.0)
    out = d.feed(wrz + wrp, 1.0)
    assert len(out) == 2 and d.health.accepted == 2
    assert d.latest is not None and d.latest.values["vx"] == 0.1
    assert d.side_report is not None and d.side_report.values["dr_x"] == 12.43


def test_json_as_the_dvl_writes_it() -> None:
    # a report in the shape of the DVL's TCP stream, transducers and all
    obj = {
        "time": 106.3,
        "vx": -0.0336,
        "vy": 0.0527,
        "vz": 0.0206,
        "fom": 0.0023,
        "covariance": [[2.1e-6, -1e-8, 3e-9], [-1e-8, 2.4e-6, 1e-9], [3e-9, 1e-9, 4.3e-7]],
        "altitude": 0.41,
        "transducers": [
            {"id": i, "velocity": 0.01, "distance": 0.4, "rssi": -30.5, "nsd": -89.1,
             "beam_valid": True} for i in range(4)
        ],
        "velocity_valid": True,
        "status": 0,
        "format": "json_v3.1",
        "type": "velocity",
        "time_of_validity": 1638191471563017,
        "time_of_transmission": 1638191471752336,
    }  # fmt: skip
    d = DvlDriver("loop://")
    v = _one(d, json.dumps(obj).encode() + b"\r\n").values
    assert (v["vx"], v["vy"], v["vz"], v["altitude"]) == (-0.0336, 0.0527, 0.0206, 0.41)
    assert (v["var_vx"], v["var_vy"], v["var_vz"]) == (2.1e-6, 2.4e-6, 4.3e-7)
    assert v["latency"] == pytest.approx(0.189319)
    # a command response is not a measurement and not garbage
    assert d.feed(b'{"response_to": "get_config", "success": true}\n', 2.0) == []
    assert d.replies["response"] == 1 and d.health.rejected == {}


def _pkt(body: bytes) -> bytes:
    """A packet with a correct checksum around whatever ``body`` says."""
    return body + f"*{crc8(body):02x}".encode()


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (WRZ_EXAMPLE.replace(b"*50", b"*51"), "checksum"),
        (WRZ_EXAMPLE.replace(b"*50", b""), "checksum"),  # required on replies
        (WRZ_EXAMPLE.replace(b"0.120", b"0.130"), "checksum"),
        (WRZ_EXAMPLE.replace(b"*50", b"*5"), "checksum"),
        (encode_wrz(9.0, 0, 0, True, 1, 0, COV, 1, 2, 1), "range"),  # beyond max_speed_m_s
        (encode_wrz(0, 0, 0, True, 1, -0.1, COV, 1, 2, 1), "range"),  # negative fom
        (encode_wrz(0, 0, 0, True, 1, 0, (-1.0, *COV[1:]), 1, 2, 1), "range"),
        (encode_wrz(0, 0, 0, True, 5000.0, 0, COV, 1, 2, 1), "range"),  # altitude
        (encode_wrp(0, 0, 0, 0, 0.1, 0, 0, 400.0), "range"),
        (encode_wrz(0, 0, 0, True, 1, 0, COV, 1, 2, 1, status=7), "field"),
        (_pkt(b"wrz,inf,0,0,y,1,0,0;0;0;0;0;0;0;0;0,1,2,1,0"), "field"),
        (_pkt(b"wrz,1e999,0,0,y,1,0,0;0;0;0;0;0;0;0;0,1,2,1,0"), "field"),
        (_pkt(b"wrz,0,0,0,maybe,1,0,0;0;0;0;0;0;0;0;0,1,2,1,0"), "field"),
        (_pkt(b"wrz,0,0,0,y,1,0,0;0;0,1,2,1,0"), "field"),  # 3 covariance numbers, not 9
        (_pkt(b"wrz,0,0,0,y,1,0,0;0;0;0;0;0;0;0;0,x,2,1,0"), "field"),  # a stamp
        (_pkt(b"wrz,0,0,0,y,1,0,0;0;0;0;0;0;0;0;0,1,2,soon,0"), "field"),  # ms since last
        (_pkt(b"wrp,abc,0,0,0,0.1,0,0,0,0"), "field"),  # its time stamp
        (_pkt(b"wrx,1,0,0,0,0,1,y,2"), "field"),  # status
        (_pkt(b"wrz,0,0,0,y,1,0"), "framing"),
        (_pkt(b"wrq,1,2,3"), "framing"),
        (_pkt(b"wrz,0,0,0,y,1,0,0;0;0;0;0;0;0;0;0,1,2,1,0\x01"), "framing"),
        (b'{"type": "velocity", "vx": NaN}', "field"),
        (b'{"type": "velocity", "vx": 1', "framing"),
        (b'{"type": "nothing"}', "framing"),
        (b'["type", "velocity"]', "junk"),  # not an object: "[" starts nothing, skipped
        (b"{" + b"[" * 5000, "overflow"),
        (b"{" + b"[" * 2000 + b"]" * 2000, "framing"),  # nesting too deep for the decoder
    ],
)
def test_refused_lines_are_counted(line: bytes, reason: str) -> None:
    d = DvlDriver("loop://")
    assert d.feed(b"\x00junk\r\n" + line.rstrip(b"\n") + b"\n", 1.0) == []
    assert d.health.rejected == ({} if reason == "junk" else {reason: 1})
    assert d.health.accepted == 0
    assert len(d.feed(WRZ_EXAMPLE, 2.0)) == 1  # and the stream goes on


def test_command_replies_are_counted_not_refused() -> None:
    d = DvlDriver("loop://")
    for body in (b"wra", b"wrv,2.3.0", b"wr?", b"wr!"):
        assert d.feed(body + f"*{crc8(body):02x}\r\n".encode(), 1.0) == []
    assert d.replies == {"ack": 1, "version": 1, "malformed": 1, "checksum": 1}
    assert d.protocol_version == "2.3.0"
    assert d.last_error is not None and "wr!" in d.last_error
    assert d.health.rejected == {}


def test_a_packet_cut_short_by_the_next_is_counted_and_the_next_kept() -> None:
    d = DvlDriver("loop://")
    good = encode_wrz(0.1, 0, 0, True, 1, 0, COV, 1, 2, 1)
    out = d.feed(good[:20] + good + b"garbage\n" + good[:9], 1.0)
    assert [m.values["vx"] for m in out] == [0.1]
    assert d.health.rejected == {"framing": 1}
    assert d.skipped_bytes == len(b"garbage")
    assert d.feed(good[9:], 2.0)[0].t == 1.0  # a packet split across reads: its first byte's time


_speed = st.floats(-5.0, 5.0, allow_nan=False)
_var = st.floats(0.0, 10.0, allow_nan=False)


@PROPS
@given(
    v=st.tuples(_speed, _speed, _speed),
    valid=st.booleans(),
    alt=st.floats(-1.0, 200.0, allow_nan=False),
    fom=st.floats(0.0, 5.0, allow_nan=False),
    cov=st.lists(_var, min_size=9, max_size=9),
    tov=st.integers(1, 2**53),
    lag=st.integers(0, 10**7),
    status=st.sampled_from([0, 1]),
    as_json=st.booleans(),
)
def test_velocity_round_trip(v, valid, alt, fom, cov, tov, lag, status, as_json) -> None:
    enc = encode_json_velocity if as_json else encode_wrz
    frame = enc(*v, valid, alt, fom, cov, tov, tov + lag, 100.0, status)
    got = _one(DvlDriver("loop://"), frame).values
    tol = 0.0 if as_json else 5.1e-5  # the serial packet writes 0.1 mm/s (half of it, rounded)
    for k, x in zip(("vx", "vy", "vz"), v, strict=True):
        if valid:
            assert got[k] == pytest.approx(x, abs=tol)
        else:
            assert math.isnan(got[k])
    assert got["valid"] == float(valid) and got["status"] == float(status)
    want_alt = round(alt, 2) if not as_json else alt
    if want_alt > 0:
        assert got["altitude"] == pytest.approx(want_alt, abs=0.005)
    else:
        assert math.isnan(got["altitude"])
    assert got["var_vy"] == pytest.approx(cov[4], rel=1e-5, abs=1e-300)
    assert got["latency"] == pytest.approx(lag * 1e-6, abs=1e-6)


@PROPS
@given(
    pos=st.tuples(*[st.floats(-1e4, 1e4, allow_nan=False)] * 3),
    std=st.floats(0.0, 100.0, allow_nan=False),
    ang=st.tuples(*[st.floats(-180.0, 180.0, allow_nan=False)] * 3),
    as_json=st.booleans(),
)
def test_dead_reckoning_round_trip(pos, std, ang, as_json) -> None:
    enc = encode_json_position if as_json else encode_wrp
    got = _one(DvlDriver("loop://"), enc(1.0, *pos, std, *ang)).values
    for k, x in zip(("dr_x", "dr_y", "dr_z", "dr_std"), (*pos, std), strict=True):
        assert got[k] == pytest.approx(x, abs=0.0 if as_json else 5.1e-4)
    for k, x in zip(("dr_roll", "dr_pitch", "dr_yaw"), ang, strict=True):
        assert got[k] == pytest.approx(math.radians(x), abs=0.0 if as_json else 1e-4)


@PROPS
@given(junk=st.binary(max_size=400), cuts=st.lists(st.integers(0, 600), max_size=4))
def test_garbage_then_a_packet_in_any_chunking(junk: bytes, cuts: list[int]) -> None:
    d = DvlDriver("loop://")
    good = encode_wrz(0.25, 0, 0, True, 1, 0, COV, 1, 2, 1)
    stream = junk + b"\n" + good + encode_json_velocity(0.5, 0, 0, True, 1, 0, COV, 1, 2, 1)
    out: list[Measurement] = []
    prev = 0
    for c in [*sorted(min(c, len(stream)) for c in cuts), len(stream)]:
        out += d.feed(stream[prev:c], float(c))
        prev = c
    assert [m.values["vx"] for m in out][-2:] == [0.25, 0.5]
    assert d.health.rejected.get("internal", 0) == 0


def test_encoders_refuse_what_the_dvl_cannot_write() -> None:
    with pytest.raises(ValueError, match="finite"):
        encode_wrz(math.nan, 0, 0, True, 1, 0, COV, 1, 2, 1)
    with pytest.raises(ValueError, match="9 numbers"):
        encode_json_velocity(0, 0, 0, True, 1, 0, COV[:4], 1, 2, 1)


def test_tcp_url_maps_to_a_socket_and_bad_ones_are_refused() -> None:
    assert DvlDriver("tcp://10.0.0.5:16171").socket_url == "socket://10.0.0.5:16171"
    assert DvlDriver("tcp://dvl.local").socket_url == "socket://dvl.local:16171"
    assert DvlDriver("/dev/ttyUSB0").socket_url is None
    for bad in ("tcp://", "tcp://host:0", "tcp://host:port"):
        with pytest.raises(ValueError, match="tcp://host"):
            DvlDriver(bad)


# ---- transports -------------------------------------------------------------------------------


def test_version_check_and_reconnect_over_a_pty(tmp_path: Path) -> None:
    async def main() -> None:
        link = tmp_path / "dvl"
        pty = linked(link)
        driver = DvlDriver(str(link), reconnect_delay_s=0.05, version_timeout_s=5.0)
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))
        try:

            async def answer_wcv(p: Pty, version: bytes, corrupt_first: bool = False) -> None:
                asked = b""
                while b"wcv" not in asked:
                    asked += p.read()
                    await asyncio.sleep(0.01)
                assert asked.startswith(b"wcv*") and int(asked[4:6], 16) == crc8(b"wcv")
                reply = b"wrv," + version
                if corrupt_first:  # a reply with a bad CRC, then the good one
                    p.write(reply + f"*{crc8(reply) ^ 1:02x}\r\n".encode())
                p.write(reply + f"*{crc8(reply):02x}\r\n".encode())

            await answer_wcv(pty, b"2.3.0", corrupt_first=True)
            await wait_for(lambda: driver.protocol_version == "2.3.0")
            while not got:
                pty.write(encode_wrz(0.1, 0, 0, True, 1, 0, COV, 1, 2, 1))
                await asyncio.sleep(0.02)
            pty = await replug(driver, pty, link)  # ... now with an unknown protocol
            await answer_wcv(pty, b"3.0.0")
            await wait_for(lambda: driver.last_error is not None and "3.0.0" in driver.last_error)
            await answer_wcv(pty, b"2.4.1")
            await wait_for(lambda: driver.protocol_version == "2.4.1")
            n = len(got)
            while len(got) == n:
                pty.write(encode_wrz(0.2, 0, 0, True, 1, 0, COV, 1, 2, 1))
                await asyncio.sleep(0.02)
            assert got[-1].values["vx"] == 0.2
            assert driver.health.reconnects >= 1
        finally:
            await stop(driver, task)
            pty.close()

    asyncio.run(main())


class _JsonServer:
    """A loopback TCP server standing in for the DVL: accepts one client at a time and streams
    what ``send`` is given; ``drop`` closes the client and the listening socket (the DVL gone);
    ``start`` listens again on the same port."""

    def __init__(self) -> None:
        self.port = 0
        self._listen: socket.socket | None = None
        self._client: socket.socket | None = None
        self._lock = threading.Lock()

    def start(self) -> None:
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self.port))
        self.port = s.getsockname()[1]
        s.listen(1)
        s.settimeout(0.05)
        self._listen = s

    def poll_accept(self) -> bool:
        """Accept a waiting client (non-blocking); True when one is connected."""
        with self._lock:
            if self._client is None and self._listen is not None:
                with contextlib.suppress(TimeoutError, OSError):
                    self._client, _ = self._listen.accept()
            return self._client is not None

    def send(self, data: bytes) -> None:
        with self._lock:
            if self._client is not None:
                with contextlib.suppress(OSError):
                    self._client.sendall(data)

    def drop(self) -> None:
        with self._lock:
            for s in (self._client, self._listen):
                if s is not None:
                    s.close()
            self._client = self._listen = None


def test_tcp_json_stream_reconnects_after_the_link_drops() -> None:
    async def main() -> None:
        server = _JsonServer()
        server.start()
        driver = DvlDriver(f"tcp://127.0.0.1:{server.port}", reconnect_delay_s=0.05)
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))

        async def stream_until(n: int, vx: float) -> None:
            while len(got) < n:
                if server.poll_accept():
                    frame = encode_json_velocity(vx, 0, 0, True, 2.0, 0.01, COV, 1, 2, 50.0)
                    server.send(b'{"type": "velocity", "vx": 1\n' + frame)  # a cut line first
                await asyncio.sleep(0.02)

        try:
            await stream_until(2, 0.1)
            assert got[-1].values["vx"] == 0.1 and driver.health.reconnects == 0
            server.drop()  # thermal shutdown: the DVL closes the link and stops listening
            await wait_for(lambda: driver.port is None)
            await asyncio.sleep(0.2)  # a few refused attempts while it is away
            assert driver.last_error is not None
            server.start()  # back on the same port
            await stream_until(len(got) + 2, 0.3)
            assert got[-1].values["vx"] == 0.3
            assert driver.health.reconnects == 1
            assert driver.health.rejected.get("framing", 0) >= 1  # the cut lines, counted
            assert not task.done()
        finally:
            await stop(driver, task)
            server.drop()

    asyncio.run(main())


def test_rovd_probe_dvl_over_tcp(capsys: pytest.CaptureFixture[str]) -> None:
    from rovd.cli import main

    server = _JsonServer()
    server.start()
    done = threading.Event()

    def feed() -> None:
        lost = encode_json_velocity(0, 0, 0, False, -1.0, 0.0, COV, 1, 2, 50.0)
        while not done.is_set():
            if server.poll_accept():
                server.send(encode_json_velocity(0.1, 0, 0, True, 2.0, 0.01, COV, 1, 2, 50.0))
                server.send(lost)  # the last report: no bottom lock
            done.wait(0.05)

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        url = f"tcp://127.0.0.1:{server.port}"
        rc = main(["probe", "dvl", "--port", url, "--duration", "1.5", "--json"])
    finally:
        done.set()
        th.join()
        server.drop()
    out = json.loads(capsys.readouterr().out)  # valid JSON: the NaNs are written null
    assert rc == 0 and out["sensor"] == "dvl" and out["accepted"] >= 2
    assert out["last"]["valid"] == 0.0 and out["last"]["vx"] is None


def test_a_silent_tcp_link_is_reopened() -> None:
    # a DVL that lost power leaves the connection half-open: no end of file ever comes
    async def main() -> None:
        listen = socket.create_server(("127.0.0.1", 0))
        listen.setblocking(False)
        port = listen.getsockname()[1]
        conns: list[socket.socket] = []
        driver = DvlDriver(
            f"tcp://127.0.0.1:{port}", silence_reconnect_s=0.3, reconnect_delay_s=0.05
        )
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))
        frame = encode_json_velocity(0.1, 0, 0, True, 2.0, 0.01, COV, 1, 2, 50.0)
        try:
            async with asyncio.timeout(20):
                while len(got) < 2:
                    with contextlib.suppress(BlockingIOError):
                        conn, _ = listen.accept()
                        conn.sendall(frame)  # one report on each connection, then silence
                        conns.append(conn)
                    await asyncio.sleep(0.01)
            # (on a loaded machine a connection may go silent before the report is sent)
            assert len(conns) >= 2 and driver.health.reconnects >= 1
            assert "no bytes for 0.3 s" in (driver.last_error or "")
        finally:
            await stop(driver, task)
            for s in (*conns, listen):
                s.close()

    asyncio.run(main())


ROOT = Path(__file__).resolve().parents[2]


def test_config_options_reach_the_driver(tmp_path: Path) -> None:
    from rovd.drivers import sensor_driver_class

    from rovd.config import ConfigError, load_config

    overlay = tmp_path / "dvl.toml"
    overlay.write_text('[sensors.dvl]\nport = "tcp://dvl:99999"\n')
    with pytest.raises(ConfigError, match=r"sensors\.dvl.*port: 'tcp://dvl:99999'"):
        load_config(ROOT / "config" / "jhurov.toml", [overlay])
    overlay.write_text("[sensors.dvl]\nmax_speed_m_s = -1.0\n")
    with pytest.raises(ConfigError, match=r"sensors\.dvl\.max_speed_m_s"):
        load_config(ROOT / "config" / "jhurov.toml", [overlay])
    overlay.write_text(
        '[sensors.dvl]\nport = "/dev/ttyUSB0"\nmax_speed_m_s = 2.0\ncheck_version = false\n'
        "silence_reconnect_s = 2.5\n"
    )
    s = load_config(ROOT / "config" / "jhurov.toml", [overlay]).sensors.dvl
    d = sensor_driver_class("dvl")(s.port, **s.driver_kwargs())
    assert isinstance(d, DvlDriver) and d.baudrate == 115200 and not d.check_version
    assert d.silence_reconnect_s == 2.5 and d.socket_url is None
    assert d.feed(encode_wrz(2.5, 0, 0, True, 1, 0, COV, 1, 2, 1), 0.0) == []  # beyond 2 m/s
    assert d.health.rejected == {"range": 1}
    default = load_config(ROOT / "config" / "jhurov.toml").sensors.dvl
    assert sensor_driver_class("dvl")(default.port, **default.driver_kwargs()).socket_url


def test_a_tcp_stream_is_never_held_and_nothing_connects_to_ask() -> None:
    listen = socket.create_server(("127.0.0.1", 0))
    listen.setblocking(False)
    try:
        d = DvlDriver(f"tcp://127.0.0.1:{listen.getsockname()[1]}")
        assert d.held_elsewhere() is None
        with pytest.raises(BlockingIOError):
            listen.accept()  # no connection was made to find that out
    finally:
        listen.close()
