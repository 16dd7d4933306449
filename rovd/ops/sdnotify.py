"""systemd's notification protocol, without libsystemd (sd_notify(3), sd_watchdog_enabled(3)).

One ``AF_UNIX``/``SOCK_DGRAM`` datagram per message to ``$NOTIFY_SOCKET`` (a leading ``@`` is
the abstract namespace); the payload is newline-separated ``KEY=VALUE``. Without
``$NOTIFY_SOCKET`` (not started by systemd) every call is a no-op. ``WatchdogSec=`` exports
``$WATCHDOG_USEC`` (and ``$WATCHDOG_PID``, honoured only if it is this process): the daemon
then sends ``WATCHDOG=1`` every half interval, from the control loop's tick and only while the
loop is healthy, so a stalled or late loop is killed and restarted by systemd.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable, Mapping

log = logging.getLogger("rovd.sdnotify")


class SdNotifier:
    """Sends sd_notify messages. ``address``: the socket path (``@name`` = abstract, None = no
    systemd); ``watchdog_s`` [s]: the watchdog interval (None = no watchdog); ``clock``: seconds,
    monotonic (the watchdog is wall time, whatever clock the loop runs on)."""

    def __init__(
        self,
        address: str | None,
        watchdog_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.address = address
        self.watchdog_s = watchdog_s
        self.clock = clock
        self.last_ping: float | None = None
        self.pings = 0
        self._warned = False

    @classmethod
    def from_env(
        cls, env: Mapping[str, str] | None = None, pid: int | None = None, **kw: object
    ) -> SdNotifier:
        env = os.environ if env is None else env
        pid = os.getpid() if pid is None else pid
        address = env.get("NOTIFY_SOCKET") or None
        watchdog_s = None
        usec, wpid = env.get("WATCHDOG_USEC"), env.get("WATCHDOG_PID")
        if usec and (not wpid or wpid == str(pid)):
            try:
                watchdog_s = int(usec) / 1e6 if int(usec) > 0 else None
            except ValueError:
                log.warning("ignoring WATCHDOG_USEC=%r: not an integer", usec)
        return cls(address, watchdog_s, **kw)  # type: ignore[arg-type]

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def send(self, *fields: str) -> bool:
        """One datagram of ``fields`` (``"READY=1"``, ``"STATUS=..."``); True if sent."""
        if self.address is None:
            return False
        addr = self.address
        if addr.startswith("@"):
            addr = "\0" + addr[1:]
        payload = "\n".join(fields).encode()
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
                s.connect(addr)
                s.sendall(payload)
        except OSError as e:  # systemd gone or not listening: never fatal
            if not self._warned:
                log.warning("sd_notify to %s failed: %s", self.address, e)
                self._warned = True
            return False
        return True

    def ready(self, status: str) -> bool:
        return self.send("READY=1", f"STATUS={status}")

    def status(self, status: str) -> bool:
        return self.send(f"STATUS={status}")

    def stopping(self, status: str = "stopping") -> bool:
        return self.send("STOPPING=1", f"STATUS={status}")

    def watchdog(self, healthy: bool) -> bool:
        """Call every tick: sends ``WATCHDOG=1`` when half the interval has passed since the
        last ping and ``healthy``; an unhealthy or missing tick sends nothing. True if sent."""
        if self.watchdog_s is None or not healthy:
            return False
        now = self.clock()
        if self.last_ping is not None and now - self.last_ping < self.watchdog_s / 2:
            return False
        self.last_ping = now
        self.pings += 1
        return self.send("WATCHDOG=1")
