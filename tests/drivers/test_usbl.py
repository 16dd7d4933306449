"""The USBL GGA driver: literal sentences, NED about the configured origin, the fix's age (and
midnight), refusals counted, encode→decode round trips, and a reconnect over a pseudo-terminal."""

from __future__ import annotations

import asyncio
import math
import re
import time
from functools import reduce
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rovd.drivers.geodesy import LocalTangentPlane
from rovd.drivers.measurement import Measurement
from rovd.drivers.usbl import UsblDriver, encode_gga

from tests.drivers.pty_helpers import fed, linked, replug, stop, wait_for

# the textbook GGA sentence (checksum 47): 48°07.038' N, 11°31.000' E, 545.4 m, 12:35:19 UTC
GGA = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n"
LAT0, LON0 = 48 + 7.038 / 60, 11 + 31.0 / 60
DAY0 = 1_766_361_600.0  # 2025-12-22 00:00:00 UTC, a Unix midnight
PROPS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _nmea(body: bytes) -> bytes:
    """``$body*hh\\r\\n`` with the XOR written out here, independently of the driver."""
    return b"$" + body + f"*{reduce(lambda a, b: a ^ b, body, 0):02X}\r\n".encode()


def _driver(**kw) -> UsblDriver:
    d = UsblDriver("loop://", origin_lat=LAT0, origin_lon=LON0, origin_alt=500.0, **kw)
    d.utc_of = lambda t: DAY0 + t  # the bench's clock: stamps are seconds since midnight
    return d


def _one(d: UsblDriver, data: bytes, t: float) -> dict[str, float]:
    out = d.feed(data, t)
    assert len(out) == 1, d.health.rejected
    assert out[0].sensor == "usbl" and out[0].t == t
    return out[0].values


def test_the_textbook_sentence() -> None:
    v = _one(_driver(), GGA, 12 * 3600 + 35 * 60 + 20.25)
    assert v["x"] == pytest.approx(0.0, abs=1e-6) and v["y"] == pytest.approx(0.0, abs=1e-6)
    assert v["z"] == pytest.approx(-45.4)  # 545.4 m above the origin's 500 m
    assert v["age"] == pytest.approx(1.25)
    assert (v["quality"], v["hdop"]) == (1.0, 0.9)


def test_hemispheres_talkers_and_a_known_offset() -> None:
    d = UsblDriver("loop://", origin_lat=-33.0, origin_lon=-70.0)
    d.utc_of = lambda t: DAY0 + t
    # 0.6' = 0.01 deg south of the origin, from a GNSS-style talker
    v = _one(d, _nmea(b"GNGGA,000001.00,3300.6000,S,07000.0000,W,2,,,,,,,,"), 2.0)
    e2 = 0.00669438
    # the meridian radius a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5 at the midpoint
    m = 6_335_439.327 / (1 - e2 * math.sin(math.radians(33.005)) ** 2) ** 1.5
    assert v["x"] == pytest.approx(-m * math.radians(0.01), abs=0.002)  # 1109.045 m south
    assert v["y"] == pytest.approx(0.0, abs=1e-6)
    assert "z" not in v and math.isnan(v["hdop"]) and v["quality"] == 2.0
    assert v["age"] == pytest.approx(1.0)
    # 0.01 deg west along the parallel: N cos(phi) dlon
    v = _one(d, _nmea(b"GNGGA,000001.00,3300.0000,S,07000.6000,W,2,,,,,,,,"), 2.0)
    n_radius = 6_378_137.0 / math.sqrt(1 - e2 * math.sin(math.radians(33.0)) ** 2)
    assert v["y"] == pytest.approx(
        -n_radius * math.cos(math.radians(33)) * math.radians(0.01), abs=0.002
    )
    # any talker
    assert "x" in _one(d, _nmea(b"INGGA,000001,3300.0000,S,07000.0000,W,1,,,,,,,,"), 2.0)


def test_no_time_no_age_and_no_origin_means_the_first_fix() -> None:
    d = UsblDriver("loop://")
    v = _one(d, encode_gga(10.0, 20.0, None, altitude_m=None), 1.0)
    assert (v["x"], v["y"]) == (0.0, 0.0) and math.isnan(v["age"])
    assert d.plane is not None and d.plane.lat0_deg == pytest.approx(10.0)
    v = _one(d, encode_gga(10.001, 20.0, None), 2.0)
    assert v["x"] == pytest.approx(110.6, abs=0.1)


def test_age_across_midnight() -> None:
    d = _driver()
    d.utc_of = lambda t: DAY0 + 86_400.0 + 0.4  # just after midnight
    assert _one(d, encode_gga(LAT0, LON0, 86_399.9), 0.0)["age"] == pytest.approx(0.5)
    d.utc_of = lambda t: DAY0 + 86_399.8  # just before: a fix stamped just after (clock skew)
    assert _one(d, encode_gga(LAT0, LON0, 0.1), 0.0)["age"] == pytest.approx(-0.3)


def test_age_on_the_wall_clock_by_default() -> None:
    d = UsblDriver("loop://", origin_lat=LAT0, origin_lon=LON0)
    t = time.monotonic()
    fix_utc = time.time() - 0.7
    v = _one(d, encode_gga(LAT0, LON0, fix_utc % 86_400.0), t)
    assert v["age"] == pytest.approx(0.7, abs=0.1)


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (GGA.replace(b"*47", b"*48"), "checksum"),
        (GGA.replace(b"*47", b""), "checksum"),  # required
        (GGA.replace(b"4807.038", b"4807.039"), "checksum"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,0,00,,,,,,,"), "status"),  # no fix
        (_nmea(b"GPGGA,123519,,,,,1,08,0.9,545.4,M,46.9,M,,"), "field"),  # empty position
        (_nmea(b"GPGGA,123519,4807.038,X,01131.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4860.000,N,01131.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,9100.000,N,01131.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,18100.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,1131.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,253519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1,08,nan,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,1e999,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,F,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,x,08,0.9,545.4,M,,M,,"), "field"),
        (_nmea(b"GPGGA,123519,4907.038,N,01131.000,E,1,08,0.9,545.4,M,,M,,"), "range"),  # 111 km
        (_nmea(b"GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W"), "framing"),
        (_nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1"), "framing"),
        (b"$GPGGA," + b"9" * 200 + b"*00", "overflow"),
    ],
)
def test_refused_sentences_are_counted(line: bytes, reason: str) -> None:
    d = _driver(max_range_m=50_000.0)
    assert d.feed(b"\x00\xffjunk" + line.rstrip(b"\r\n") + b"\r\n", 1.0) == []
    assert d.health.rejected == {reason: 1} and d.health.accepted == 0
    assert len(d.feed(GGA, 2.0)) == 1  # and the next one is read


def test_a_sentence_cut_after_the_altitude_and_extra_fields_are_read() -> None:
    d = _driver()
    assert _one(d, _nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M"), 1.0)["z"] == (
        pytest.approx(-45.4)
    )
    assert "x" in _one(d, _nmea(b"GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,,M,,M,,,X,Y"), 1.0)


def test_origin_options_are_checked() -> None:
    with pytest.raises(ValueError, match="both or neither"):
        UsblDriver("loop://", origin_lat=1.0)
    with pytest.raises(ValueError, match="origin"):
        UsblDriver("loop://", origin_lat=95.0, origin_lon=0.0)


@PROPS
@given(
    n=st.floats(-2000.0, 2000.0, allow_nan=False),
    e=st.floats(-2000.0, 2000.0, allow_nan=False),
    depth=st.floats(0.0, 1000.0, allow_nan=False),
    utc=st.floats(0.0, 86_399.0, allow_nan=False),
    lag=st.floats(0.0, 5.0, allow_nan=False),
    talker=st.sampled_from(["GP", "GN", "IN"]),
    quality=st.integers(1, 8),
    lat0=st.floats(-80.0, 80.0, allow_nan=False),
    lon0=st.floats(-179.0, 179.0, allow_nan=False),
)
def test_round_trip(n, e, depth, utc, lag, talker, quality, lat0, lon0) -> None:
    d = UsblDriver("loop://", origin_lat=lat0, origin_lon=lon0, origin_alt=3.0)
    d.utc_of = lambda t: DAY0 + t
    lat, lon, alt = LocalTangentPlane(lat0, lon0, 3.0).to_geodetic(n, e, depth)
    frame = encode_gga(lat, lon, utc, quality=quality, hdop=1.2, altitude_m=alt, talker=talker)
    v = _one(d, frame, utc + lag)
    # written to 1e-6 minute (1.9 mm) and 1 mm of altitude
    assert v["x"] == pytest.approx(n, abs=0.003) and v["y"] == pytest.approx(e, abs=0.003)
    # depth from the altitude: the plane's d less the surface's fall-off, about r^2 / 2R
    assert v["z"] == pytest.approx(3.0 - alt, abs=1e-3)
    fall = (n * n + e * e) / (2 * 6.371e6)
    assert v["z"] == pytest.approx(depth - fall, abs=1e-3 + 0.01 * fall)
    assert v["age"] == pytest.approx(lag, abs=1e-3)
    assert (v["quality"], v["hdop"]) == (float(quality), 1.2)


def test_reconnects_after_unplug(tmp_path: Path) -> None:
    async def main() -> None:
        link = tmp_path / "usbl"
        pty = linked(link)
        driver = UsblDriver(str(link), origin_lat=LAT0, origin_lon=LON0, reconnect_delay_s=0.05)
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))
        try:
            await wait_for(lambda: driver.port is not None)
            pty.write(b"noise" + GGA)
            await wait_for(lambda: len(got) == 1)
            pty = await replug(driver, pty, link)
            await wait_for(lambda: driver.port is not None)
            while len(got) < 2:
                pty.write(encode_gga(LAT0 + 0.001, LON0, 3600.0))
                await asyncio.sleep(0.02)
            assert driver.health.reconnects == 1 and got[-1].values["x"] > 100.0
        finally:
            await stop(driver, task)
            pty.close()

    asyncio.run(main())


def test_rovd_probe_usbl_without_an_origin(capsys: pytest.CaptureFixture[str]) -> None:
    from rovd.cli import main

    with fed(lambda k: encode_gga(LAT0 + 0.001 * k, LON0, 3600.0 + k, altitude_m=-5.0)) as pty:
        rc = main(["probe", "usbl", "--port", pty.path, "--duration", "1.5"])
    text = capsys.readouterr().out
    first = re.search(r"\d s  x=(\S+) m  y=(\S+) m  z=5.0000 m", text)
    assert rc == 0 and first is not None
    assert float(first[1]) == 0.0 and float(first[2]) == 0.0  # the first fix is the origin
    assert "quality=1" in text and "rejected: none" in text


ROOT = Path(__file__).resolve().parents[2]


def test_config_requires_the_origin_and_builds_the_driver(tmp_path: Path) -> None:
    from rovd.drivers import sensor_driver_class

    from rovd.config import ConfigError, load_config

    overlay = tmp_path / "usbl.toml"
    overlay.write_text("[sensors.usbl]\nenabled = true\norigin_lon = 11.5\n")
    with pytest.raises(ConfigError, match=r"sensors\.usbl.*origin_lat: required"):
        load_config(ROOT / "config" / "jhurov.toml", [overlay])
    overlay.write_text("[sensors.usbl]\nenabled = true\norigin_lat = 95.0\norigin_lon = 11.5\n")
    with pytest.raises(ConfigError, match=r"sensors\.usbl\.origin_lat"):
        load_config(ROOT / "config" / "jhurov.toml", [overlay])
    overlay.write_text(
        "[sensors.usbl]\nenabled = true\norigin_lat = 48.1\norigin_lon = 11.5\n"
        "origin_alt = 520.0\nmax_range_m = 2000.0\n"
    )
    s = load_config(ROOT / "config" / "jhurov.toml", [overlay]).sensors.usbl
    d = sensor_driver_class("usbl")(s.port, **s.driver_kwargs())
    assert isinstance(d, UsblDriver) and d.max_range_m == 2000.0 and d.origin_alt == 520.0
    assert d.plane is not None and (d.plane.lat0_deg, d.plane.lon0_deg) == (48.1, 11.5)
