"""Serial ports are opened exclusively: a second reader is refused, and a daemon whose port is
held by another process refuses to start with a clear message."""

from __future__ import annotations

import asyncio
import contextlib
import logging

import pytest
from rovd.drivers.kvh import KvhDriver
from rovd.drivers.sharps import SharpsDriver, encode_psimssb

from rovd.config import RovdConfig, deep_merge, load_config
from tests.drivers.pty_helpers import Pty, wait_for


def test_second_driver_on_a_held_port_is_refused() -> None:
    async def main() -> None:
        pty = Pty()
        first = SharpsDriver(pty.path)
        got: list = []
        task = asyncio.create_task(first.run(got.append))
        try:
            await wait_for(lambda: first.port is not None)
            second = SharpsDriver(pty.path, reconnect_delay_s=0.01)
            why = second.held_elsewhere()
            assert why is not None and "held by another process" in why and pty.path in why
            t2 = asyncio.create_task(second.run(got.append))
            await wait_for(lambda: second.last_error is not None)
            assert "held by another process" in second.last_error
            assert second.port is None
            pty.write(encode_psimssb(1.0, 2.0, 3.0))
            await wait_for(lambda: len(got) == 1)  # only the holder reads the line
            second.close()
            t2.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await t2
        finally:
            first.close()
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            pty.close()

    asyncio.run(main())


def test_free_absent_and_url_ports_are_not_held(tmp_path) -> None:
    pty = Pty()
    try:
        assert SharpsDriver(pty.path).held_elsewhere() is None
        assert SharpsDriver(pty.path).held_elsewhere() is None  # the check let go of it
    finally:
        pty.close()
    assert KvhDriver(str(tmp_path / "absent")).held_elsewhere() is None  # retried, not held
    assert KvhDriver("loop://").held_elsewhere() is None


def test_daemon_refuses_to_start_when_a_port_is_held(caplog: pytest.LogCaptureFixture) -> None:
    from rovd.runtime.daemon import Daemon

    pty = Pty()
    holder = SharpsDriver(pty.path)
    port = holder._open()  # another process's lock, as a second daemon would hold it
    try:
        over = {
            "thrusters": {"backend": "loopback"},
            "daemon": {"log": {"path": None}, "run_for_s": 1.0},
            "sensors": {
                "sharps": {"port": pty.path},
                "paro": {"enabled": False},
                "kvh": {"enabled": False},
                "ln200": {"enabled": False},
            },
        }
        cfg = RovdConfig.model_validate(
            deep_merge(load_config("config/jhurov.toml").model_dump(), over)
        )
        daemon = Daemon(cfg)
        with caplog.at_level(logging.ERROR, logger="rovd"):
            code = asyncio.run(daemon.run())
        assert code == 2
        assert any(
            "refusing to start" in r.message and pty.path in r.message for r in caplog.records
        )
        assert daemon.ticks == 0
    finally:
        port.close()
        pty.close()
