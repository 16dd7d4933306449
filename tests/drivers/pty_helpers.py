"""A pseudo-terminal for driver tests: the test holds the master, the driver opens the slave."""

from __future__ import annotations

import asyncio
import contextlib
import os
import threading
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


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


async def stop(driver: Any, task: asyncio.Task[Any]) -> None:
    """Close ``driver`` and end its ``run`` task."""
    driver.close()
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


async def replug(driver: Any, pty: Pty, link: Path) -> Pty:
    """Unplug: close ``pty`` and wait until ``driver`` has let go of its port; then a new pty
    comes back under the same name ``link``. Returns it."""
    pty.close()
    await wait_for(lambda: driver.port is None)
    return linked(link)


def linked(link: Path) -> Pty:
    """A new pty, named by the symlink ``link`` (swapped atomically if it exists: a device
    node that comes back under the same name)."""
    pty = Pty()
    tmp = link.with_name(link.name + ".new")
    os.symlink(pty.path, tmp)
    os.replace(tmp, link)
    return pty


@contextlib.contextmanager
def fed(frame: Callable[[int], bytes], period: float = 0.05) -> Iterator[Pty]:
    """A pty written ``frame(k)`` (k = 0, 1, ...) every ``period`` [s] by a thread, for a
    probe to read; closed at the end."""
    pty = Pty()
    done = threading.Event()

    def feed() -> None:
        k = 0
        while not done.is_set():
            # once the probe has finished nobody reads: drop instead of blocking
            with contextlib.suppress(TimeoutError, OSError):
                pty.write(frame(k), 0.5)
            k += 1
            done.wait(period)

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    try:
        yield pty
    finally:
        done.set()
        th.join()
        pty.close()
