"""Drivers over a real pseudo-terminal (``os.openpty``) and over ``loop://``.

The test writes protocol bytes (literal frames, garbage, emulator replies) into the master side;
the driver opens the slave with pyserial, decodes, reconnects. Waits are bounded only to catch a
hang; nothing asserts on timing.
"""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import pytest
from rovd.drivers.kvh import KvhDriver
from rovd.drivers.ln200 import Ln200Driver, encode_frame
from rovd.drivers.measurement import Measurement
from rovd.drivers.paro import UNIT_PA, ParoDriver, ParoEmulator
from rovd.drivers.sharps import SharpsDriver, encode_psimssb

from tests.drivers.pty_helpers import Pty, linked, replug, stop, wait_for

PSIMSSB = b"$PSIMSSB,180554.432,M44,A,,C,N,M,-61.300,39.017,34.026,0.072,T,0.050576,*47\r\n"


async def _run_with(driver, got: list[Measurement]):
    task = asyncio.create_task(driver.run(got.append))
    await wait_for(lambda: driver.port is not None)
    return task


def test_line_drivers_over_pty() -> None:
    async def main() -> None:
        cases = [
            (SharpsDriver, PSIMSSB, PSIMSSB.replace(b"*47", b"*46"), {"x": -61.3}),
            (KvhDriver, b"$HCHDT,123.4,T*2D\r\n", b"$HCHDT,123.4,T*2C\r\n", {"heading": 2.1537}),
        ]
        for cls, good, bad, want in cases:
            pty = Pty()
            driver = cls(pty.path)
            got: list[Measurement] = []
            task = await _run_with(driver, got)
            try:
                for _ in range(5):
                    pty.write(b"\x00\xff garbage " + bad + good[:7])  # cut-off frame, then whole
                    pty.write(good)
                await wait_for(
                    lambda g=got, d=driver: len(g) == 5 and d.health.rejected_total >= 10
                )
                assert driver.health.rejected == {"checksum": 5, "framing": 5}
                for m in got:
                    for k, v in want.items():
                        assert m.values[k] == pytest.approx(v, abs=1e-4)
                assert driver.health.age(got[-1].t) == 0.0
            finally:
                await stop(driver, task)
                pty.close()

    asyncio.run(main())


def test_ln200_over_pty_integrates_heading() -> None:
    async def main() -> None:
        pty = Pty()
        driver = Ln200Driver(pty.path, baudrate=115200)
        got: list[Measurement] = []
        task = await _run_with(driver, got)
        try:
            step = 2.0**-8  # rad per frame, a whole number of counts
            stream = b"".join(b"\xa5junk" + encode_frame((0, 0, step), seq=i) for i in range(40))
            for i in range(0, len(stream), 17):  # odd-sized writes split frames across reads
                pty.write(stream[i : i + 17])
            await wait_for(lambda: len(got) == 40)
            assert got[-1].values["heading"] == 40 * step
            assert driver.health.rejected == {}
        finally:
            await stop(driver, task)
            pty.close()

    asyncio.run(main())


def test_paro_startup_stops_stream_sets_unit_and_streams() -> None:
    """The unit is already streaming in psi (a power-up mode); the driver must stop it, switch
    to hPa, read the unit back and start P4; every accepted depth must be right."""
    true_depth = 12.5
    rho, g, atm = 1025.0, 9.80665, 101_325.0
    pressure = atm + rho * g * true_depth

    async def main() -> None:
        loop = asyncio.get_running_loop()
        pty = Pty()
        emu = ParoEmulator(lambda: pressure, unit=1, streaming=True)

        def on_host_bytes() -> None:
            reply = emu.handle(pty.read())
            if reply:
                pty.write(reply)

        async def stream() -> None:
            while True:
                line = emu.sample()
                if line:
                    pty.write(line)
                await asyncio.sleep(0.02)

        loop.add_reader(pty.master, on_host_bytes)
        streamer = asyncio.create_task(stream())
        driver = ParoDriver(pty.path, water_density=rho, gravity=g, atmosphere_pa=atm)
        got: list[Measurement] = []
        task = await _run_with(driver, got)
        try:
            await wait_for(lambda: len(got) >= 5)
            assert emu.commands[-4:] == [
                b"*0100VR",
                b"*0100VR",
                b"*0100EW*0100UN=2",
                b"*0100P4",
            ]
            assert emu.unit == 2 and driver.unit == 2 and driver.params["UN"] == "2"
            for m in got:
                assert m.values["depth"] == pytest.approx(true_depth, abs=2e-3)
                assert m.values["pressure"] == pytest.approx(pressure, abs=0.01)
        finally:
            loop.remove_reader(pty.master)
            streamer.cancel()
            await stop(driver, task)
            pty.close()

    asyncio.run(main())
    assert UNIT_PA[2] == 100.0


def test_reconnects_when_port_disappears_and_returns(tmp_path: Path) -> None:
    async def main() -> None:
        link = tmp_path / "sharps"
        pty = linked(link)
        driver = SharpsDriver(str(link), reconnect_delay_s=0.05)
        got: list[Measurement] = []
        task = await _run_with(driver, got)
        try:
            pty.write(encode_psimssb(1.0, 2.0, 3.0))
            await wait_for(lambda: len(got) == 1)
            pty = await replug(driver, pty, link)  # the far end hangs up, then comes back
            await wait_for(lambda: driver.port is not None)
            while len(got) < 2:
                pty.write(encode_psimssb(4.0, 5.0, 6.0))
                await asyncio.sleep(0.02)
            assert driver.health.reconnects == 1
            assert got[-1].values["x"] == 4.0
        finally:
            await stop(driver, task)
            pty.close()

    asyncio.run(main())


def test_absent_port_is_retried_not_fatal(tmp_path: Path) -> None:
    async def main() -> None:
        driver = KvhDriver(str(tmp_path / "nothing"), reconnect_delay_s=0.01)
        task = asyncio.create_task(driver.run(lambda m: None))
        await wait_for(lambda: driver.last_error is not None)
        assert not task.done()
        assert math.isinf(driver.health.age(0.0))
        await stop(driver, task)

    asyncio.run(main())


def test_loop_url_uses_reader_thread() -> None:
    async def main() -> None:
        driver = KvhDriver("loop://")
        got: list[Measurement] = []
        task = await _run_with(driver, got)
        try:
            # loop:// hands written bytes back; the second frame confirms the first (rate gate)
            driver.write(b"%+012,-034,1234\r\n%+012,-034,1234\r\n")
            await wait_for(lambda: len(got) == 2)
            assert got[0].values["pitch"] == pytest.approx(math.radians(1.2))
        finally:
            await stop(driver, task)

    asyncio.run(main())


def test_consumer_error_ends_run() -> None:
    async def main() -> None:
        pty = Pty()
        driver = SharpsDriver(pty.path)

        def boom(m: Measurement) -> None:
            raise RuntimeError("consumer failed")

        task = asyncio.create_task(driver.run(boom))
        await wait_for(lambda: driver.port is not None)
        pty.write(PSIMSSB)
        with pytest.raises(RuntimeError, match="consumer failed"):
            async with asyncio.timeout(20):
                await task
        pty.close()

    asyncio.run(main())


def test_drivers_report_ages_and_do_not_decide_staleness() -> None:
    d = SharpsDriver("loop://")
    assert not hasattr(d, "is_stale") and not hasattr(d, "stale_after_s")
    d.feed(PSIMSSB, 10.0)
    assert d.health.age(10.25) == pytest.approx(0.25)
