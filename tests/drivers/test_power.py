"""The supply-voltage driver (rovd.drivers.power) against a temporary directory standing in for
an IIO device's sysfs directory: parsing, calibration files, polling without blocking the loop,
the file disappearing and coming back."""

from __future__ import annotations

import asyncio
import itertools
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError
from rovd.drivers import sensor_driver_class
from rovd.drivers.power import PSM_DIVIDER, PowerDriver, encode_raw

from rovd.config.sensors import PowerSensor

SCALE = 0.125  # mV per code: an ADS1115 at +-4.096 V full scale


def iio(tmp_path: Path, volts: float, scale: str | None = "0.125000000", shared=False) -> Path:
    """A fake ``iio:device0`` with channel 0 at ``volts`` behind the 11:1 divider."""
    raw = tmp_path / "in_voltage0_raw"
    raw.write_bytes(encode_raw(volts, scale_mv=SCALE))
    if scale is not None:
        name = "in_voltage_scale" if shared else "in_voltage0_scale"
        (tmp_path / name).write_text(scale + "\n")
    return raw


def test_registered_under_its_sensor_name():
    assert sensor_driver_class("power") is PowerDriver


@given(st.floats(5.01, 35.99))  # the range check refuses a code past either end
def test_feed_decodes_what_encode_raw_writes(volts):
    d = PowerDriver("/nonexistent/in_voltage0_raw", scale_mv=SCALE)
    (m,) = d.feed(encode_raw(volts, scale_mv=SCALE), 3.0)
    assert m.sensor == "power" and m.t == 3.0
    # to half an ADC code behind the divider
    assert abs(m.values["voltage"] - volts) <= 0.5 * SCALE * 1e-3 * PSM_DIVIDER + 1e-12
    assert d.latest is m and d.health.accepted == 1


def test_the_conversion_is_raw_plus_offset_times_scale_times_divider():
    d = PowerDriver("/x/in_voltage0_raw", scale_mv=0.5, divider=10.0)
    assert d.feed(b"3000\n", 0.0)[0].values["voltage"] == pytest.approx(15.0)
    d.offset = -100
    assert d.feed(b"3000\n", 0.0)[0].values["voltage"] == pytest.approx(14.5)


@pytest.mark.parametrize(
    "text, reason",
    [
        (b"", "field"),
        (b"\n", "field"),
        (b"12.5\n", "framing"),
        (b"abc\n", "framing"),
        (b"12 13\n", "framing"),
        (b"\xff\xfe", "framing"),
        (b"0\n", "range"),  # an open sense line
        (b"-4000\n", "range"),
        (b"99999\n", "range"),  # 137 V
    ],
)
def test_garbage_is_counted_and_skipped(text, reason):
    d = PowerDriver("/x/in_voltage0_raw", scale_mv=SCALE)
    d.feed(encode_raw(14.8, scale_mv=SCALE), 1.0)
    before = d.latest
    assert d.feed(text, 2.0) == []
    assert d.health.rejected == {reason: 1}
    assert d.latest is before


def test_without_a_scale_nothing_is_converted():
    d = PowerDriver("/x/in_voltage0_raw")
    assert d.feed(b"10000\n", 0.0) == [] and d.health.rejected == {"field": 1}


def test_calibration_from_the_files(tmp_path):
    raw = iio(tmp_path, 15.2, scale=None)
    (tmp_path / "in_voltage_scale").write_text("0.25\n")  # shared by every channel
    (tmp_path / "in_voltage0_offset").write_text("2\n")
    d = PowerDriver(str(raw))
    d.read_calibration()
    assert d.scale_mv == 0.25 and d.offset == 2
    (tmp_path / "in_voltage0_scale").write_text("0.125\n")  # the channel's own wins
    d.read_calibration()
    assert d.scale_mv == 0.125


@pytest.mark.parametrize("scale", ["0\n", "-1\n", "nan\n", "x\n"])
def test_a_bad_scale_file_is_refused(tmp_path, scale):
    raw = iio(tmp_path, 15.2, scale=None)
    (tmp_path / "in_voltage0_scale").write_text(scale)
    with pytest.raises(ValueError):
        PowerDriver(str(raw)).read_calibration()


@pytest.mark.parametrize(
    "kw",
    [{"divider": 0.0}, {"rate_hz": -1.0}, {"scale_mv": 0.0}, {"min_volts": 20, "max_volts": 10}],
)
def test_bad_options_are_refused(kw):
    with pytest.raises(ValueError):
        PowerDriver("/x/in_voltage0_raw", **kw)


async def _collect(d: PowerDriver, seconds: float, out: list) -> None:
    task = asyncio.create_task(d.run(out.append))
    try:
        await asyncio.sleep(seconds)
    finally:
        d.close()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task


def test_polls_the_file_at_its_rate(tmp_path):
    raw = iio(tmp_path, 15.6)
    d = PowerDriver(str(raw), rate_hz=50.0)
    assert not d.held_elsewhere()
    got: list = []
    asyncio.run(_collect(d, 0.5, got))
    assert 15 <= len(got) <= 30  # 50 Hz for 0.5 s, on a loaded host
    assert all(abs(m.values["voltage"] - 15.6) < 1e-3 for m in got)
    ts = [m.t for m in got]
    assert ts == sorted(ts) and d.last_error is None and d.health.reconnects == 0


def test_the_file_disappearing_and_coming_back(tmp_path):
    raw = iio(tmp_path, 16.0)
    d = PowerDriver(str(raw), rate_hz=100.0, reconnect_delay_s=0.02)
    got: list = []

    async def scenario() -> None:
        task = asyncio.create_task(d.run(got.append))
        await asyncio.sleep(0.2)
        assert got and d.health.reconnects == 0
        raw.unlink()  # the ADC's driver unbound
        await asyncio.sleep(0.1)
        n_gone = len(got)
        await asyncio.sleep(0.2)
        assert len(got) == n_gone  # nothing while it is absent
        assert d.last_error is not None and "in_voltage0_raw" in d.last_error
        raw.write_bytes(encode_raw(14.0, scale_mv=SCALE))  # back, the battery lower
        await asyncio.sleep(0.3)
        d.close()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert d.health.reconnects == 1
        assert len(got) > n_gone and abs(got[-1].values["voltage"] - 14.0) < 1e-3

    asyncio.run(scenario())


def test_absent_at_start_is_not_a_reconnect(tmp_path):
    raw = tmp_path / "in_voltage0_raw"
    d = PowerDriver(str(raw), scale_mv=SCALE, rate_hz=100.0, reconnect_delay_s=0.02)
    got: list = []

    async def scenario() -> None:
        task = asyncio.create_task(d.run(got.append))
        await asyncio.sleep(0.15)
        assert not got and "in_voltage0_raw" in (d.last_error or "")
        raw.write_bytes(encode_raw(15.0, scale_mv=SCALE))
        await asyncio.sleep(0.2)
        d.close()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(scenario())
    assert got and d.health.reconnects == 0


def test_no_scale_file_says_so(tmp_path):
    raw = iio(tmp_path, 15.0, scale=None)
    d = PowerDriver(str(raw), reconnect_delay_s=0.02)
    got: list = []
    asyncio.run(_collect(d, 0.1, got))
    assert not got and "scale" in (d.last_error or "")


def test_a_slow_read_does_not_hold_the_loop(tmp_path, monkeypatch):
    raw = iio(tmp_path, 15.0)
    d = PowerDriver(str(raw), rate_hz=10.0)
    slow = d.read_once

    def read_slowly() -> bytes:
        time.sleep(0.3)  # an I2C ADC converting on a busy bus
        return slow()

    monkeypatch.setattr(d, "read_once", read_slowly)
    beats: list[float] = []

    async def heartbeat() -> None:
        for _ in range(30):
            beats.append(time.monotonic())
            await asyncio.sleep(0.01)

    async def scenario() -> None:
        task = asyncio.create_task(d.run(lambda m: None))
        await heartbeat()
        d.close()
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(scenario())
    gaps = [b - a for a, b in itertools.pairwise(beats)]
    assert max(gaps) < 0.15  # the 0.3 s read ran beside the loop, not in it


def test_config_options_reach_the_driver():
    s = PowerSensor(divider=10.0, scale_mv=0.5, rate_hz=20.0, fallback_volts=14.0)
    kwargs = s.driver_kwargs()
    assert "fallback_volts" not in kwargs
    d = sensor_driver_class("power")(s.port, **kwargs)
    assert (d.divider, d.fixed_scale, d.rate_hz) == (10.0, 0.5, 20.0)
    with pytest.raises(ValidationError, match="min"):
        PowerSensor(min_volts=20.0, max_volts=10.0)
    with pytest.raises(ValidationError, match="fallback_volts"):
        PowerSensor(fallback_volts=40.0)
