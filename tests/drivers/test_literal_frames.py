"""Byte-exact decoding of literal frames written by hand from HARDWARE_PROTOCOLS.md.

None of these bytes come from the project's encoders: they are typed from the reference (the
``$PSIMSSB`` example is the reference's own, checksum ``*47`` included), with checksums worked out
by hand-rolled XOR / bitwise CRC in this file, independent of the driver code.
"""

from __future__ import annotations

import math

import pytest
from rovd.drivers.kvh import KvhDriver
from rovd.drivers.ln200 import Ln200Driver
from rovd.drivers.paro import ParoDriver
from rovd.drivers.sharps import SharpsDriver


def _crc16_ccitt_bitwise(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


# ---- SHARPS ---------------------------------------------------------------------------------

REFERENCE_PSIMSSB = (
    b"$PSIMSSB,180554.432,M44,A,,C,N,M,-61.300,39.017,34.026,0.072,T,0.050576,*47\r\n"
)


def test_sharps_reference_example() -> None:
    d = SharpsDriver("loop://")
    (m,) = d.feed(REFERENCE_PSIMSSB, 12.5)
    assert m.t == 12.5 and m.sensor == "sharps"
    assert m.values == {"x": -61.300, "y": 39.017, "z": 34.026, "accuracy": 0.072}
    assert d.health.accepted == 1 and d.health.rejected == {}
    assert d.latest == m


def test_sharps_east_up_swaps_axes_and_accepts_missing_trailing_fields() -> None:
    d = SharpsDriver("loop://")
    frame = b"$PSIMSSB,120000.10,B01,A,,C,E,F,10.250,-4.500,12.125,0.008,N*42\r\n"
    (m,) = d.feed(frame, 1.0)
    assert m.values == {"x": -4.5, "y": 10.25, "z": 12.125, "accuracy": 0.008}


@pytest.mark.parametrize(
    ("frame", "reason"),
    [
        (REFERENCE_PSIMSSB.replace(b"*47", b"*48"), "checksum"),
        (REFERENCE_PSIMSSB.replace(b"-61.300", b"-61.301"), "checksum"),
        (REFERENCE_PSIMSSB.replace(b"*47", b""), "checksum"),  # checksum required by default
        (b"$PSIMSSB,120000.00,B01,V,,C,N,M,1.000,2.000,3.000,0.010,N,,*72\r\n", "status"),
        (b"$PSIMSSB,120000.20,B01,A,,C,N,P,1.000,2.000,3.000,0.010,N,,*7A\r\n", "status"),
        (b"$PSIMSSB,120000.30,B01,A,,C,H,M,1.000,2.000,3.000,0.010,N,,*60\r\n", "framing"),
        (b"$PSIMSSB,120000.40,B01,A,,C,N,M,,2.000,3.000,0.010,N,,*4E\r\n", "field"),
        (b"$HCHDT,123.4,T*2D\r\n", "framing"),
    ],
)
def test_sharps_refuses(frame: bytes, reason: str) -> None:
    d = SharpsDriver("loop://")
    assert d.feed(frame, 0.0) == []
    assert d.health.rejected == {reason: 1}
    assert d.health.accepted == 0 and d.latest is None


def test_sharps_optional_checksum() -> None:
    d = SharpsDriver("loop://", require_checksum=False)
    (m,) = d.feed(REFERENCE_PSIMSSB.replace(b"*47", b""), 0.0)
    assert m.values["x"] == -61.3
    assert d.feed(REFERENCE_PSIMSSB.replace(b"*47", b"*00"), 0.0) == []  # present = checked


def test_sharps_split_across_reads_keeps_first_byte_time() -> None:
    d = SharpsDriver("loop://")
    assert d.feed(b"noise" + REFERENCE_PSIMSSB[:20], 3.0) == []
    (m,) = d.feed(REFERENCE_PSIMSSB[20:], 3.1)
    assert m.t == 3.0
    assert d.skipped_bytes == 5


# ---- Paroscientific -------------------------------------------------------------------------


def test_paro_deck_reading_in_psi() -> None:
    # HARDWARE_PROTOCOLS §1: "deck *000114.6959494 = 14.696 psi" (UN=1)
    d = ParoDriver(
        "loop://", unit=1, atmosphere_pa=101_325.0, water_density=1025.0, max_depth_rate_m_s=None
    )
    (m,) = d.feed(b"*000114.6959494\r\n", 7.0)
    assert m.values["pressure"] == pytest.approx(14.6959494 * 6894.757293168, rel=1e-12)
    assert m.values["depth"] == pytest.approx(0.0, abs=1e-4)


def test_paro_depth_in_hpa() -> None:
    d = ParoDriver(
        "loop://", atmosphere_pa=101_325.0, water_density=1000.0, gravity=10.0,
        max_depth_rate_m_s=None,  # the rate gate holds a first value; tested on its own below
    )  # fmt: skip
    (m,) = d.feed(b"*00011113.2500\r\n", 0.0)  # 1113.25 hPa = 111325 Pa: 10000 Pa over atmosphere
    assert m.values["pressure"] == pytest.approx(111_325.0)
    assert m.values["depth"] == pytest.approx(1.0)


def test_paro_bare_cr_and_parameter_replies() -> None:
    d = ParoDriver("loop://", max_depth_rate_m_s=None)
    out = d.feed(b"*0001UN=2\r*0001SN=123456\r\n*0001PR=238\n*00011013.2505\r", 0.0)
    assert len(out) == 1
    assert d.params == {"UN": "2", "SN": "123456", "PR": "238"}
    assert d.health.rejected == {}


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (
            b"*01001012.345\r\n",
            "address",
        ),  # the gauge test's *0100 prefix is a command, not a reply
        (b"*00021013.25\r\n", "address"),  # unit 02 on a shared RS-485 line
        (b"*0100P4\r\n", "address"),  # our own command echoed back
        (b"*0001\r\n", "framing"),
        (b"*00011013.2x5\r\n", "framing"),
        (b"*0001 97\r\n", "framing"),
        (b"*00019999999.0\r\n", "range"),  # 9999999 hPa: ~100 km deep
        (b"*0001-1013.25\r\n", "range"),
    ],
)
def test_paro_refuses(line: bytes, reason: str) -> None:
    d = ParoDriver("loop://")
    assert d.feed(line, 0.0) == []
    assert d.health.rejected == {reason: 1}


def test_paro_commands_are_the_documented_bytes() -> None:
    d = ParoDriver("loop://", address=1)
    assert d.command("P4") == b"*0100P4\r\n"
    assert d.command("VR") == b"*0100VR\r\n"
    assert d.command("UN", "2", write=True) == b"*0100EW*0100UN=2\r\n"
    assert ParoDriver("loop://", address=12).command("P3") == b"*1200P3\r\n"


# ---- KVH ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("frame", "heading_deg"),
    [
        (b"$HCHDT,123.4,T*2D\r\n", 123.4),
        (b"$HCHDM,045.0,M*28\r\n", 45.0),
        (b"$GPHDT,359.9,T*33\r\n", 359.9),
        (b"$HEHDT,007.5,T*2D\r\n", 7.5),
    ],
)
def test_kvh_heading_sentences(frame: bytes, heading_deg: float) -> None:
    d = KvhDriver("loop://")
    (m,) = d.feed(frame, 2.0)
    assert m.values == {"heading": math.radians(heading_deg)}


def test_kvh_attitude_tenths_of_degree() -> None:
    d = KvhDriver("loop://", max_turn_rate=None)
    (m,) = d.feed(b"%+012,-034,1234\r\n%-900,1800,0000\r\n"[:17], 0.0)
    assert m.values["pitch"] == pytest.approx(math.radians(1.2), abs=1e-15)
    assert m.values["roll"] == pytest.approx(math.radians(-3.4), abs=1e-15)
    assert m.values["heading"] == pytest.approx(math.radians(123.4), abs=1e-15)
    (m2,) = d.feed(b"%-900,1800,0000\r\n", 0.0)
    assert m2.values["pitch"] == pytest.approx(-math.pi / 2)
    assert m2.values["roll"] == pytest.approx(math.pi)


@pytest.mark.parametrize(
    ("frame", "reason"),
    [
        (b"$HCHDT,123.4,T*2C\r\n", "checksum"),
        (b"$HCHDT,123.4,T\r\n", "checksum"),
        (b"$HCHDG,271.3,,,,*45\r\n", "framing"),  # HDG not accepted by default
        (b"%0012,0034,3600\r\n", "range"),
        (b"%0901,0000,0000\r\n", "range"),
        (b"%12,34\r\n", "framing"),
        (b"%+012,-034,12a4\r\n", "framing"),
    ],
)
def test_kvh_refuses(frame: bytes, reason: str) -> None:
    d = KvhDriver("loop://")
    assert d.feed(frame, 0.0) == []
    assert d.health.rejected == {reason: 1}


def test_kvh_hdg_when_enabled() -> None:
    d = KvhDriver("loop://", sentences=("HDG",))
    (m,) = d.feed(b"$HCHDG,271.3,,,,*45\r\n", 0.0)
    assert m.values["heading"] == pytest.approx(math.radians(271.3))


# ---- LN-200 converter frame -----------------------------------------------------------------

# Hand-assembled from the drivers/ln200.py table: sync A5 4C, type 01, status 07, seq 0x002A,
# n = 20, reserved 0; dθ = (0, -4096, 8192) counts; dV = (16384, 0, -16384) counts; CRC 0x2549.
LN200_FRAME = bytes.fromhex(
    "a54c" "01" "07" "002a" "14" "00"
    "00000000" "fffff000" "00002000"
    "00004000" "00000000" "ffffc000"
    "2549"
)  # fmt: skip


def test_crc_matches_independent_bitwise_crc() -> None:
    assert _crc16_ccitt_bitwise(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE check value
    assert _crc16_ccitt_bitwise(LN200_FRAME[:32]) == 0x2549


def test_ln200_literal_frame() -> None:
    d = Ln200Driver("loop://", initial_heading=1.0)
    (m,) = d.feed(LN200_FRAME, 4.0)
    assert m.values["dtheta_z"] == 2.0**-6  # 8192 counts x 2^-19 rad
    assert m.values["heading"] == 1.0 + 2.0**-6
    assert m.values["rate"] == 2.0**-6 / 0.05  # over 20 x 2.5 ms
    body = LN200_FRAME[:5] + b"\x2b" + LN200_FRAME[6:32]  # the next frame, seq 0x002B
    (m2,) = d.feed(body + _crc16_ccitt_bitwise(body).to_bytes(2, "big"), 5.0)
    assert m2.values["heading"] == 1.0 + 2 * 2.0**-6
    assert d.health.rejected == {} and d.health.accepted == 2


def test_ln200_bad_crc_and_gap() -> None:
    d = Ln200Driver("loop://")
    bad = LN200_FRAME[:-1] + b"\x48"
    assert d.feed(bad, 0.0) == []
    assert d.health.rejected == {"checksum": 1}
    d.feed(LN200_FRAME, 1.0)
    # seq 0x002D: frames 0x2B and 0x2C were lost
    body = LN200_FRAME[:4] + b"\x00\x2d" + LN200_FRAME[6:32]
    frame = body + _crc16_ccitt_bitwise(body).to_bytes(2, "big")
    (m,) = d.feed(frame, 2.0)
    assert d.health.rejected["gap"] == 2
    assert m.values["heading"] == pytest.approx(4 * 2.0**-6)  # gap bridged with the current rate


def test_ln200_status_gyro_invalid_refused() -> None:
    d = Ln200Driver("loop://")
    body = LN200_FRAME[:3] + b"\x06" + LN200_FRAME[4:32]
    frame = body + _crc16_ccitt_bitwise(body).to_bytes(2, "big")
    assert d.feed(frame, 0.0) == []
    assert d.health.rejected == {"status": 1}


def _nmea(body: str) -> bytes:
    """``$body*hh\\r\\n`` with the XOR worked out here, independent of the drivers."""
    c = 0
    for ch in body.encode():
        c ^= ch
    return f"${body}*{c:02X}\r\n".encode()


@pytest.mark.parametrize("x", ["1_000", " 1.0", "1e3", "inf", "nan", "0x10", "+-1"])
def test_sharps_numbers_are_plain_decimals(x: str) -> None:
    d = SharpsDriver("loop://")
    frame = _nmea(f"PSIMSSB,120000.00,B01,A,,C,N,M,{x},2.000,3.000,0.010,N,,")
    assert d.feed(frame, 0.0) == []
    assert d.health.rejected == {"field": 1}


def test_nmea_helper_agrees_with_reference_example() -> None:
    body = "PSIMSSB,180554.432,M44,A,,C,N,M,-61.300,39.017,34.026,0.072,T,0.050576,"
    assert _nmea(body) == REFERENCE_PSIMSSB


def test_paro_rate_gate_refuses_a_cut_line_then_reseeds() -> None:
    d = ParoDriver("loop://", unit=2, water_density=1000.0, gravity=10.0)
    # the first value has nothing to be compared with: it is held until a second agrees,
    # then both come out, each with its own time stamp
    assert d.feed(b"*00011113.2500\r\n", 0.0) == []  # 1.000 m
    first, second = d.feed(b"*00011113.3500\r\n", 0.125)  # 1.001 m
    assert (first.t, second.t) == (0.0, 0.125)
    assert first.values["depth"] == pytest.approx(1.0)
    assert d.health.rejected == {} and d.health.accepted == 2
    assert d.feed(b"*0001111\r\n", 0.25) == []  # cut short: 111 hPa, ~ -9 m
    assert d.health.rejected == {"rate": 1}
    # a real jump (say after a silence without reconnect) is taken after three replies
    assert d.feed(b"*00012113.2500\r\n", 0.375) == []  # 11 m
    assert d.feed(b"*00012113.2500\r\n", 0.5) == []
    (m,) = d.feed(b"*00012113.2500\r\n", 0.625)
    assert m.values["depth"] == pytest.approx(11.0)
    assert d.health.rejected == {"rate": 3}


def test_paro_rate_gate_wild_first_value_never_seeds() -> None:
    d = ParoDriver("loop://", unit=2, water_density=1000.0, gravity=10.0)
    assert d.feed(b"*0001111\r\n", 0.0) == []  # a cut first line: -9 m
    assert d.feed(b"*00011113.2500\r\n", 0.125) == []  # disagrees: the -9 m is dropped
    assert d.health.rejected == {"unconfirmed": 1}
    out = d.feed(b"*00011113.2500\r\n", 0.25)  # two agreeing values seed the gate
    assert [m.values["depth"] for m in out] == pytest.approx([1.0, 1.0])


def test_kvh_rate_gate_on_attitude() -> None:
    d = KvhDriver("loop://")
    assert d.feed(b"%+012,-034,1234\r\n", 0.0) == []  # no checksum: held for confirmation
    assert len(d.feed(b"%+012,-034,1235\r\n", 0.05)) == 2
    assert d.feed(b"%+012,-034,12\r\n", 0.1) == []  # 1.2 deg after 123.5 deg: cut line
    assert d.health.rejected == {"rate": 1}
    assert len(d.feed(b"%+012,-034,1240\r\n", 0.15)) == 1
    # a checksummed heading is trusted at once and seeds the gate for the % frames
    d1 = KvhDriver("loop://")
    assert len(d1.feed(b"$HCHDT,123.4,T*2D\r\n", 0.0)) == 1
    assert len(d1.feed(b"%+012,-034,1234\r\n", 0.05)) == 1
    # ... and releases a held % frame that agrees with it, drops one that does not
    d2 = KvhDriver("loop://")
    assert d2.feed(b"%+012,-034,1234\r\n", 0.0) == []
    assert len(d2.feed(b"$HCHDT,123.4,T*2D\r\n", 0.05)) == 2
    d3 = KvhDriver("loop://")
    assert d3.feed(b"%+012,-034,0012\r\n", 0.0) == []
    assert len(d3.feed(b"$HCHDT,123.4,T*2D\r\n", 0.05)) == 1
    assert d3.health.rejected == {"unconfirmed": 1}
    # through north is a small turn, not a 359 deg one
    d4 = KvhDriver("loop://")
    d4.feed(b"$HCHDT,359.5,T*" + b"%02X" % _xor(b"HCHDT,359.5,T") + b"\r\n", 0.0)
    assert len(d4.feed(b"$HCHDT,000.5,T*" + b"%02X" % _xor(b"HCHDT,000.5,T") + b"\r\n", 0.05)) == 1
    assert d4.feed(b"%+000,+000,3598\r\n", 0.1)[0].values["heading"] == pytest.approx(
        math.radians(359.8)
    )


def _xor(body: bytes) -> int:
    c = 0
    for ch in body:
        c ^= ch
    return c


def test_ln200_repeated_frame_refused_not_integrated_twice() -> None:
    d = Ln200Driver("loop://")
    (m,) = d.feed(LN200_FRAME, 0.0)
    assert d.feed(LN200_FRAME, 0.05) == []  # a stuck converter re-sending its buffer
    assert d.health.rejected == {"repeat": 1}  # not a gap of 65535 frames
    assert d.heading == m.values["heading"]
    body = LN200_FRAME[:5] + b"\x2b" + LN200_FRAME[6:32]  # the converter resumes: seq + 1
    (m2,) = d.feed(body + _crc16_ccitt_bitwise(body).to_bytes(2, "big"), 0.1)
    assert m2.values["heading"] == pytest.approx(2 * m.values["heading"])
    assert "gap" not in d.health.rejected
