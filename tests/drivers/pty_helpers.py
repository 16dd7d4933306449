"""A pseudo-terminal for driver tests: the test holds the master, the driver opens the slave."""

from __future__ import annotations

import asyncio
import contextlib
import os
import time
import tty
from collections.abc import Callable


class Pty:
    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing before the driver configures it
        self.path = os.ttyname(self._slave)
        os.set_blocking(self.master, False)

    def write(self, data: bytes, timeout: float = 10.0) -> None:
        """Write all of ``data``; raise TimeoutError if nobody drains the pty for ``timeout``."""
        view = memoryview(data)
        deadline = time.monotonic() + timeout
        while view:
            try:
                n = os.write(self.master, view)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise TimeoutError("pty full: nobody is reading the slave") from None
                time.sleep(0.001)
                continue
            view = view[n:]

    def read(self) -> bytes:
        try:
            return os.read(self.master, 65536)
        except (BlockingIOError, OSError):
            return b""

    def close(self) -> None:
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)


async def wait_for(cond: Callable[[], bool], timeout: float = 20.0) -> None:
    """Poll ``cond`` until true; the timeout only guards against a hang (not an assertion on
    timing)."""
    async with asyncio.timeout(timeout):
        while not cond():
            await asyncio.sleep(0.01)
