"""The shared serial sensor driver: port handling, reconnects, health.

Subclasses implement only the byte-level protocol (``_decode``) and, where the device needs it,
a start-up exchange (``startup``). Everything else lives here once: the port options every
driver takes (:class:`PortOptions`), the monotonic time stamps, the health counters, the
non-blocking read loop and the reconnect loop (HARDWARE_PROTOCOLS.md §8). Line protocols
(NMEA, Paroscientific, KVH ``%``) derive from :class:`LineSensorDriver`, which owns the
framer's decode loop and the optional rate gate, and parse one line at a time. The byte-level
framing helpers the protocols share are in :mod:`rovd.drivers.framing`.

Bytes reach a driver's decoder through one entry point, :meth:`SerialSensorDriver.feed`: the
read loop calls it for what arrives on the port, and anything that delivers the instrument's
bytes by other means (the lock-step bench, a network bridge, tests) calls it directly.

A driver reports ages and counts (``health``); it never decides whether its sensor is usable:
that is the daemon's one freshness rule (``rovd/estimation/freshness.py``).

Ports that are devices (``/dev/ttyS1``, ``/dev/pts/3``) are opened exclusively (an advisory
``flock``, pyserial's ``exclusive=True``): a second daemon, or anything else that locks the port,
cannot read the same line, and :meth:`SerialSensorDriver.held_elsewhere` tells the daemon at
start-up so that it can refuse to start.

Reading never blocks the asyncio loop: ports with a file descriptor (devices, ``/dev/pts/N``) are
watched with ``loop.add_reader``; ports without one (``loop://``, ``socket://``) are read by a
small thread that hands the bytes to the loop with ``call_soon_threadsafe``.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import threading
import time
from collections.abc import Callable
from typing import Any, ClassVar, TypedDict, Unpack

from .framing import LineFramer, RateGate
from .measurement import Measurement, SensorHealth

log = logging.getLogger(__name__)

_OPEN_ERRORS: tuple[type[BaseException], ...]
try:  # pyserial is a dependency of the daemon, but the pure decoders must import without it.
    import serial

    _OPEN_ERRORS = (serial.SerialException, OSError, ValueError)
except ImportError:  # pragma: no cover - exercised only on a machine without pyserial
    serial = None  # type: ignore[assignment]
    _OPEN_ERRORS = (OSError, ValueError)


class PortLost(Exception):
    """The port went away while reading (device unplugged, pty closed); the driver reconnects."""


class PortHeld(OSError):
    """The port is locked by another process (a second daemon, a terminal program that locks)."""


class PortOptions(TypedDict, total=False):
    """The keyword arguments every driver takes for its port (see :class:`SerialSensorDriver`);
    a driver's own options come beside them: ``Driver(url, **port, **options)``."""

    baudrate: int | None
    reconnect_delay_s: float


class SerialSensorDriver:
    """Base of every serial sensor driver.

    Args:
        url: a pyserial URL: a device (``/dev/ttyUSB0``), a pseudo-terminal (``/dev/pts/3``),
            ``loop://``, ``socket://host:port``.
        baudrate: line speed [baud]; the class default when omitted.
        reconnect_delay_s: pause between attempts to reopen a lost or absent port [s].

    A subclass takes its own options by keyword and passes the port's on:
    ``def __init__(self, url, *, option=..., **port: Unpack[PortOptions])`` then
    ``super().__init__(url, **port)``.

    Attributes:
        health: counters (frames accepted/rejected by reason, reconnects, last good time).
        latest: the last accepted measurement of the device's state, or None.
        side_report: the last accepted report of a second kind (see ``_is_state``), or None.
        skipped_bytes: bytes outside any frame (line noise, other talkers), not counting CR/LF.
        port: the open pyserial object while ``run`` is connected, else None.
    """

    name: ClassVar[str] = "sensor"
    default_baudrate: ClassVar[int] = 9600

    def __init__(
        self,
        url: str,
        *,
        baudrate: int | None = None,
        reconnect_delay_s: float = 0.5,
    ) -> None:
        self.url = url
        self.baudrate = int(baudrate if baudrate is not None else self.default_baudrate)
        self.reconnect_delay_s = float(reconnect_delay_s)
        self.health = SensorHealth()
        self.latest: Measurement | None = None
        self.side_report: Measurement | None = None
        self.skipped_bytes = 0
        self.port: Any = None
        self.last_error: str | None = None
        self._closing = False

    # ---- byte level -----------------------------------------------------------------------

    def feed(self, data: bytes, t: float) -> list[Measurement]:
        """Decode ``data`` that arrived at time ``t`` [s]; never raises. The one entry point of
        the decoder: the read loop calls it with the port's bytes, and it is the public way in
        for bytes that arrive by other means than the port (the lock-step bench hands the
        emulators' bytes over with simulated time, a bridge, tests).

        ``t`` is on the clock the consumer judges ages by (``time.monotonic`` on the vehicle);
        calls must come in arrival order, from one thread (the one running the event loop while
        :meth:`run` is reading). Returns the frames completed by these bytes, each stamped with
        the arrival time of its first byte (``t`` of the chunk in which its start token
        arrived). Updates ``health`` and ``latest``. Partial frames are kept for the next call,
        up to the protocol's buffer cap.
        """
        try:
            out = self._decode(bytes(data), float(t))
        except Exception:  # a decoder bug must not take the daemon down: count it, resync
            log.exception("%s: decoder error, buffer dropped", self.name)
            self.health.reject("internal")
            self._reset_decoder()
            return []
        for m in out:
            self.health.accept(m.t)
            if self._is_state(m):
                self.latest = m
            else:
                self.side_report = m
        return out

    def _is_state(self, m: Measurement) -> bool:
        """Whether ``m`` is the kind of report the estimator reads from ``latest``. A device that
        interleaves a second kind (the DVL's dead-reckoning report beside its velocity report)
        keeps that one in ``side_report``: the loop reads one measurement per sensor a tick, and
        a side report arriving last must not hide the state report before it."""
        return True

    def _decode(self, data: bytes, t: float) -> list[Measurement]:
        raise NotImplementedError

    def _reset_decoder(self) -> None:
        """Forget any partial frame (after an error or a reconnect)."""

    # ---- port level -----------------------------------------------------------------------

    def startup(self, port: Any) -> bytes:
        """Put the device into streaming mode; blocking, runs in a worker thread.

        Returns any bytes read during the exchange that should still be decoded. The default
        does nothing (devices that stream on power-up).
        """
        return b""

    @property
    def is_device(self) -> bool:
        """The URL names a device or pseudo-terminal (not ``loop://``, ``socket://``, ...)."""
        return "://" not in self.url

    def _open(self) -> Any:
        if serial is None:  # pragma: no cover
            raise OSError("pyserial is not installed")
        kw = {"exclusive": True} if self.is_device else {}
        port = serial.serial_for_url(
            self.url, baudrate=self.baudrate, timeout=0.1, do_not_open=True, **kw
        )
        try:
            port.open()
        except serial.SerialException as e:
            if getattr(e, "errno", None) in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES):
                raise PortHeld(
                    f"{self.url} is held by another process (exclusive lock refused)"
                ) from e
            raise
        return port

    def held_elsewhere(self) -> str | None:
        """Why this driver cannot have its port because another process holds it, else None.

        Opens the port exclusively and closes it again (blocking; call before ``run``). A port
        that is absent or fails otherwise is not "held": ``run`` keeps retrying it.
        """
        try:
            port = self._open()
        except PortHeld as e:
            return str(e)
        except _OPEN_ERRORS:
            return None
        with contextlib.suppress(Exception):
            port.close()
        return None

    async def run(self, on_measurement: Callable[[Measurement], None]) -> None:
        """Read the port forever, calling ``on_measurement`` for every accepted frame.

        Opens the port (retrying every ``reconnect_delay_s`` while it is absent), runs the
        device start-up, reads without blocking the loop, and reopens the port when it is lost;
        ``health.reconnects`` counts the reopenings after a loss. Cancel the task to stop; an
        exception raised by ``on_measurement`` ends ``run`` with that exception.
        """
        loop = asyncio.get_running_loop()
        lost_before = False
        self._closing = False
        while not self._closing:
            try:
                port = await loop.run_in_executor(None, self._open)
            except _OPEN_ERRORS as e:
                msg = f"open {self.url}: {e}"
                if isinstance(e, PortHeld) and msg != self.last_error:
                    log.warning("%s: %s; retrying", self.name, e)
                self.last_error = msg
                await asyncio.sleep(self.reconnect_delay_s)
                continue
            self.port = port
            if lost_before:
                self.health.reconnects += 1
            self._reset_decoder()
            try:
                leftover = await loop.run_in_executor(None, self.startup, port)
                if leftover:
                    self._deliver(leftover, time.monotonic(), on_measurement)
                await self._read_until_lost(loop, port, on_measurement)
            except (PortLost, *_OPEN_ERRORS) as e:
                self.last_error = f"{self.url}: {e}"
                log.warning("%s: port lost (%s), reconnecting", self.name, e)
                lost_before = True
            finally:
                self.port = None
                with contextlib.suppress(Exception):
                    port.close()
            if not self._closing:
                await asyncio.sleep(self.reconnect_delay_s)

    def _deliver(
        self, data: bytes, t: float, on_measurement: Callable[[Measurement], None]
    ) -> None:
        for m in self.feed(data, t):
            on_measurement(m)

    async def _read_until_lost(
        self,
        loop: asyncio.AbstractEventLoop,
        port: Any,
        on_measurement: Callable[[Measurement], None],
    ) -> None:
        done: asyncio.Future[None] = loop.create_future()

        def finish(exc: BaseException) -> None:
            if not done.done():
                done.set_exception(exc)

        try:
            fd = port.fileno()
        except Exception:
            fd = None
        if fd is not None:

            def readable() -> None:
                t = time.monotonic()
                try:
                    data = os.read(fd, 65536)
                except BlockingIOError:
                    return
                except OSError as e:  # EIO when the far end of a pty closes, ENXIO on unplug
                    loop.remove_reader(fd)
                    finish(PortLost(str(e)))
                    return
                if not data:
                    loop.remove_reader(fd)
                    finish(PortLost("end of file"))
                    return
                try:
                    self._deliver(data, t, on_measurement)
                except Exception as e:  # the consumer's error ends run() with it
                    loop.remove_reader(fd)
                    finish(e)

            loop.add_reader(fd, readable)
            try:
                await done
            finally:
                loop.remove_reader(fd)
            return

        stop = threading.Event()

        def on_data(data: bytes, t: float) -> None:
            if done.done():
                return
            try:
                self._deliver(data, t, on_measurement)
            except Exception as e:
                finish(e)

        def post(*args: Any) -> None:
            try:
                loop.call_soon_threadsafe(*args)
            except RuntimeError:  # the loop closed while we were reading: nobody to tell
                stop.set()

        def reader() -> None:
            while not stop.is_set():
                try:
                    data = port.read(max(1, port.in_waiting))
                except Exception as e:
                    if not stop.is_set():  # a read failing because we closed it is no loss
                        post(finish, PortLost(str(e)))
                    return
                if data:
                    post(on_data, data, time.monotonic())

        thread = threading.Thread(target=reader, name=f"{self.name}-reader", daemon=True)
        thread.start()
        try:
            await done
        finally:
            stop.set()

    def write(self, data: bytes) -> None:
        """Write ``data`` to the open port (start-up commands); no-op when not connected."""
        if self.port is not None:
            self.port.write(data)

    def close(self) -> None:
        """Stop reconnecting and close the port; safe to call more than once."""
        self._closing = True
        port, self.port = self.port, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()


class LineSensorDriver(SerialSensorDriver):
    """Base of the drivers whose protocol is ASCII lines (NMEA, Paroscientific, KVH ``%``).

    Owns the decode loop: the bytes go through a :class:`~rovd.drivers.framing.LineFramer`
    (the class's ``frame_starts`` and ``max_line``), every complete line to :meth:`parse`, and
    bytes outside any line to ``skipped_bytes``; a subclass parses one line. A subclass whose
    lines carry no checksum sets ``self._gate`` (a :class:`~rovd.drivers.framing.RateGate`)
    and passes its measurements through :meth:`_admit`; the gate is reset with the framer.
    """

    frame_starts: ClassVar[bytes] = b"$"
    """Bytes that start a line."""
    max_line: ClassVar[int] = 82
    """Longest line kept [bytes]; a longer one is dropped (counted ``overflow``)."""

    def __init__(self, url: str, **port: Unpack[PortOptions]) -> None:
        super().__init__(url, **port)
        self._framer = LineFramer(self.frame_starts, self.max_line, self.health)
        self._gate: RateGate[Measurement] | None = None

    def parse(self, frame: bytes, t: float) -> list[Measurement]:
        """Decode one line without CR/LF that arrived at ``t`` [s]: the measurements it
        releases (none, and a counted reason, when refused)."""
        raise NotImplementedError

    def _decode(self, data: bytes, t: float) -> list[Measurement]:
        out: list[Measurement] = []
        before = self._framer.skipped
        for frame, t0 in self._framer.push(data, t):
            out += self.parse(frame, t0)
        self.skipped_bytes += self._framer.skipped - before
        return out

    def _reset_decoder(self) -> None:
        self._framer.reset()
        if self._gate is not None:
            for reason in self._gate.reset():
                self.health.reject(reason)

    def _admit(self, m: Measurement, value: float, *, trusted: bool = False) -> list[Measurement]:
        """``m`` (carrying ``value``) through the rate gate, if there is one: what it releases;
        its refusals are counted."""
        if self._gate is None:
            return [m]
        released, refused = self._gate.admit(m.t, value, m, trusted=trusted)
        for reason in refused:
            self.health.reject(reason)
        return released
