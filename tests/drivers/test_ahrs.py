"""The VectorNav VN-100 ``$VNYMR`` driver: literal sentences with both checksum forms, heading
in [0, 2π), refusals counted, encode→decode round trips, a reconnect over a pseudo-terminal."""

from __future__ import annotations

import asyncio
import math
from functools import reduce
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rovd.drivers.ahrs import AhrsDriver, crc16, encode_vnymr
from rovd.drivers.measurement import Measurement

from tests.drivers.pty_helpers import fed, linked, replug, stop, wait_for

BODY = (
    b"VNYMR,-010.071,-000.278,-001.106,+01.0648,-00.2227,+03.1918,-00.198,+00.005,-09.789,"
    b"-00.001234,+00.002000,+00.523599"
)
PROPS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _xor(body: bytes) -> bytes:
    """``$body*XX\\r\\n``, the XOR written out here, independently of the driver."""
    return b"$" + body + f"*{reduce(lambda a, b: a ^ b, body, 0):02X}\r\n".encode()


def _one(d: AhrsDriver, data: bytes) -> dict[str, float]:
    out = d.feed(data, 4.0)
    assert len(out) == 1, d.health.rejected
    assert out[0].sensor == "ahrs" and out[0].t == 4.0
    return out[0].values


def _crc16_byteswap(data: bytes) -> int:
    """The byte-wise (shift-free) form of CRC-16-CCITT with init 0 that VectorNav's
    programming library computes, written out here from the algebra."""
    c = 0
    for b in data:
        c = ((c >> 8) | (c << 8)) & 0xFFFF
        c ^= b
        c ^= (c & 0xFF) >> 4
        c ^= (c << 12) & 0xFFFF
        c ^= ((c & 0xFF) << 5) & 0xFFFF
    return c


def test_crc16_check_value() -> None:
    assert crc16(b"123456789") == 0x31C3  # CRC-16/XMODEM: poly 0x1021, init 0
    assert crc16(b"") == 0


@settings(max_examples=300, deadline=None)
@given(data=st.binary(max_size=200))
def test_crc16_is_the_vectornav_formulation(data: bytes) -> None:
    assert crc16(data) == _crc16_byteswap(data)


def test_a_literal_sentence() -> None:
    v = _one(AhrsDriver("loop://"), _xor(BODY))
    assert v["heading"] == pytest.approx(math.radians(360.0 - 10.071))  # -10.071 deg wrapped
    assert v["pitch"] == pytest.approx(math.radians(-0.278))
    assert v["roll"] == pytest.approx(math.radians(-1.106))
    assert (v["p"], v["q"], v["rate"]) == (-0.001234, 0.002, 0.523599)  # gyro x, y, z
    assert set(v) == {"heading", "pitch", "roll", "rate", "p", "q"}


def test_the_crc16_form_is_checked_too() -> None:
    d = AhrsDriver("loop://")
    good = b"$" + BODY + f"*{crc16(BODY):04X}\r\n".encode()
    assert _one(d, good)["rate"] == 0.523599
    bad = b"$" + BODY + f"*{crc16(BODY) ^ 1:04X}\r\n".encode()
    assert d.feed(bad, 5.0) == [] and d.health.rejected == {"checksum": 1}


def test_heading_stays_in_range() -> None:
    d = AhrsDriver("loop://")
    for yaw, want in (
        (-0.0, 0.0),
        (-1e-13, 0.0),
        (180.0, math.pi),
        (-180.0, math.pi),
        (359.999, None),
    ):
        h = _one(d, encode_vnymr(yaw, 0, 0))["heading"]
        assert 0.0 <= h < 2 * math.pi
        if want is not None:
            assert h == pytest.approx(want, abs=1e-9)
    # a yaw just below zero: radians(yaw) % 2π rounds to 2π itself, which is 0
    assert _one(d, _xor(BODY.replace(b"-010.071", b"-0.00000000000000001")))["heading"] == 0.0


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (_xor(BODY)[:-4] + b"00\r\n", "checksum"),
        (b"$" + BODY + b"\r\n", "checksum"),  # required
        (b"$" + BODY + b"*1\r\n", "checksum"),
        (b"$" + BODY + b"*12345\r\n", "checksum"),
        (_xor(BODY.replace(b"-010.071", b"-010.072"))[:-4] + _xor(BODY)[-4:], "checksum"),
        (_xor(BODY.replace(b"VNYMR", b"VNQMR")), "framing"),
        (_xor(BODY.rsplit(b",", 1)[0]), "framing"),  # 11 fields
        (_xor(BODY + b",+1.0"), "framing"),  # 13 fields
        (_xor(BODY.replace(b"-010.071", b"")), "field"),
        (_xor(BODY.replace(b"-010.071", b"nan")), "field"),
        (_xor(BODY.replace(b"-010.071", b"1e999")), "field"),
        (_xor(BODY.replace(b"-010.071", b"+400.000")), "range"),
        (_xor(BODY.replace(b"-000.278", b"+095.000")), "range"),
        (_xor(BODY.replace(b"-001.106", b"-181.000")), "range"),
        (_xor(BODY.replace(b"+00.523599", b"+40.000000")), "range"),  # 2300 deg/s
        (_xor(BODY.replace(b"-09.789", b"-999.999")), "range"),
        (_xor(BODY.replace(b"+03.1918", b"+33.1918")), "range"),
        (b"$" + b"9" * 300 + b"\r\n", "overflow"),
    ],
)
def test_refused_sentences_are_counted(line: bytes, reason: str) -> None:
    d = AhrsDriver("loop://")
    assert d.feed(b"\x00\xffjunk" + line, 1.0) == []
    assert d.health.rejected == {reason: 1} and d.health.accepted == 0
    assert len(d.feed(_xor(BODY), 2.0)) == 1  # and the next one is read


def test_max_rate_option() -> None:
    d = AhrsDriver("loop://", max_rate=0.5)
    assert d.feed(_xor(BODY), 1.0) == [] and d.health.rejected == {"range": 1}


_deg = st.floats(-179.999, 179.999, allow_nan=False)
_rate = st.floats(-30.0, 30.0, allow_nan=False)


@PROPS
@given(
    yaw=_deg,
    pitch=st.floats(-89.9, 89.9, allow_nan=False),
    roll=_deg,
    gyro=st.tuples(_rate, _rate, _rate),
    crc=st.booleans(),
)
def test_round_trip(yaw, pitch, roll, gyro, crc) -> None:
    v = _one(AhrsDriver("loop://"), encode_vnymr(yaw, pitch, roll, gyro=gyro, crc=crc))
    dh = (v["heading"] - math.radians(yaw) + math.pi) % (2 * math.pi) - math.pi
    assert abs(dh) <= math.radians(0.0006) and 0.0 <= v["heading"] < 2 * math.pi
    assert v["pitch"] == pytest.approx(math.radians(pitch), abs=math.radians(0.0006))
    assert v["roll"] == pytest.approx(math.radians(roll), abs=math.radians(0.0006))
    for k, w in zip(("p", "q", "rate"), gyro, strict=True):
        assert v[k] == pytest.approx(w, abs=6e-7)


def test_reconnects_after_unplug(tmp_path: Path) -> None:
    async def main() -> None:
        link = tmp_path / "ahrs"
        pty = linked(link)
        driver = AhrsDriver(str(link), reconnect_delay_s=0.05)
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))
        try:
            await wait_for(lambda: driver.port is not None)
            pty.write(b"noise" + encode_vnymr(10.0, 0, 0))
            await wait_for(lambda: len(got) == 1)
            pty = await replug(driver, pty, link)
            await wait_for(lambda: driver.port is not None)
            while len(got) < 2:
                pty.write(encode_vnymr(20.0, 0, 0))
                await asyncio.sleep(0.02)
            assert driver.health.reconnects == 1
            assert got[-1].values["heading"] == pytest.approx(math.radians(20.0))
        finally:
            await stop(driver, task)
            pty.close()

    asyncio.run(main())


def test_rovd_probe_ahrs(capsys: pytest.CaptureFixture[str]) -> None:
    from rovd.cli import main

    with fed(lambda k: _xor(BODY) + b"$VNYMR,garbage*00\r\n") as pty:
        rc = main(["probe", "ahrs", "--port", pty.path, "--duration", "1.5"])
    text = capsys.readouterr().out
    assert rc == 0 and "heading=349.929 deg" in text and "rate=30.000 deg/s" in text
    assert "rejected: checksum" in text


def test_config_options_reach_the_driver(tmp_path: Path) -> None:
    from rovd.drivers import sensor_driver_class

    from rovd.config import ConfigError, load_config

    root = Path(__file__).resolve().parents[2]
    overlay = tmp_path / "ahrs.toml"
    overlay.write_text("[sensors.ahrs]\nmax_rate = 0.0\n")
    with pytest.raises(ConfigError, match=r"sensors\.ahrs\.max_rate"):
        load_config(root / "config" / "jhurov.toml", [overlay])
    overlay.write_text("[sensors.ahrs]\nmax_rate = 0.5\n")
    s = load_config(root / "config" / "jhurov.toml", [overlay]).sensors.ahrs
    d = sensor_driver_class("ahrs")(s.port, **s.driver_kwargs())
    assert isinstance(d, AhrsDriver) and d.max_rate == 0.5 and d.baudrate == 115200
