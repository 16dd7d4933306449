"""VESC motor controllers over CAN, behind the same interface as CiA 402 (HARDWARE_PROTOCOLS §5.2).

VESC frames use 29-bit ids: bits 15–8 the command, bits 7–0 the controller id. Commands used:

- SET_CURRENT (1): int32 big-endian, current [A] × 1000, sent by the loop every tick;
- STATUS (9), broadcast by each VESC (enable it in VESC Tool): ERPM int32, current int16 [A × 10],
  duty int16 [× 1000].

There is no state machine, no SDO and no heartbeat: :meth:`VescBackend.start` waits for a STATUS
from every controller; a controller is lost when its last STATUS is older than three periods
(``heartbeat_period`` is taken as the STATUS period). The VESC's own command timeout
(``APPCONF_TIMEOUT_MSEC``, 1 s by default) zeroes it if the loop stops; set it shorter in VESC
Tool. On udp_multicast our own SET_CURRENT frames come back: they are ignored by command id.
"""

from __future__ import annotations

import asyncio
import math
import struct
import time
from collections.abc import Callable, Sequence

import can

from .base import (
    AmplifierParams,
    AmplifierStatus,
    BusParams,
    StartupError,
    ThrusterBackend,
    ThrusterError,
    check_currents,
    send_error_kind,
)
from .bus import make_bus

CMD_SET_CURRENT = 1
CMD_STATUS = 9
LOST_PERIODS = 3.0

_SET = struct.Struct(">i")
_STATUS = struct.Struct(">ihh")


def vesc_id(command: int, controller: int) -> int:
    """29-bit arbitration id of ``command`` for VESC ``controller``."""
    return (command & 0xFF) << 8 | (controller & 0xFF)


def encode_set_current(current: float) -> bytes:
    """SET_CURRENT payload for ``current`` [A] (int32 big-endian, mA)."""
    return _SET.pack(max(-(2**31), min(2**31 - 1, round(current * 1000.0))))


def decode_status(data: bytes) -> tuple[int, float, float]:
    """STATUS payload → (ERPM, current [A], duty [-1, 1])."""
    erpm, current, duty = _STATUS.unpack_from(data)
    return erpm, current / 10.0, duty / 1000.0


class VescBackend(ThrusterBackend):
    """VESC controllers (``node_id`` = VESC controller id) on one CAN bus."""

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams,
        *,
        clock: Callable[[], float] = time.monotonic,
    ):
        super().__init__()
        if not units:
            raise ValueError("no controllers configured")
        self.nodes = [u.node_id for u in units]
        self._limit = {u.node_id: float(u.current_limit) for u in units}
        self.bus_params = bus
        self._clock = clock
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._started = False
        self._closed = False
        self._seen: dict[int, float] = {}
        self._current: dict[int, float] = {}
        self._ids = {n: vesc_id(CMD_SET_CURRENT, n) for n in self.nodes}
        self._status_ids = {vesc_id(CMD_STATUS, n): n for n in self.nodes}

    async def start(self) -> None:
        """Open the bus and wait (≤ ``startup_timeout``) for a STATUS from every controller.

        Raises:
            StartupError: naming the controllers that stayed silent.
        """
        if self._started or self._closed:
            raise ThrusterError("start() may be called once, before stop()")
        p = self.bus_params
        try:
            self._bus = make_bus(p.interface, p.channel, p.bitrate)
        except Exception as e:
            self.close()
            raise StartupError(f"cannot open CAN bus {p.interface}:{p.channel}: {e}") from e
        self._notifier = can.Notifier(self._bus, [self._on_message], timeout=0.1)
        deadline = time.monotonic() + p.startup_timeout
        while any(n not in self._seen for n in self.nodes):
            if time.monotonic() > deadline:
                silent = [n for n in self.nodes if n not in self._seen]
                self.close()
                raise StartupError(f"VESC {silent}: no STATUS (enable CAN status in VESC Tool)")
            await asyncio.sleep(0.005)
        self._started = True
        self.zero()

    def send(self, currents: Sequence[float], enable: bool = True) -> Sequence[float]:
        """One SET_CURRENT per controller [A], clipped; zeros for all if one is lost or the
        loop commands nothing (``enable`` false: a VESC has no disabled state to put it in, so
        zero current every tick is what keeps it still). Returns the currents sent."""
        check_currents(currents, len(self.nodes))
        if not self._started:
            raise ThrusterError("thruster backend not started")
        if not enable:
            currents = [0.0] * len(self.nodes)
        elif self.lost(self._clock()):
            self.count("unhealthy_zeroed")
            currents = [0.0] * len(self.nodes)
        out = []
        for n, c in zip(self.nodes, currents, strict=True):
            c = max(-self._limit[n], min(self._limit[n], c))
            self._send(n, c)
            out.append(c)
        return out

    def zero(self) -> None:
        """SET_CURRENT 0 to every controller now; no-op before start."""
        for n in self.nodes:
            self._send(n, 0.0)

    def status(self) -> list[AmplifierStatus]:
        """Last STATUS of every controller (VESCs report no fault state over STATUS)."""
        now = self._clock()
        out = []
        for n in self.nodes:
            age = now - self._seen[n] if n in self._seen else math.inf
            lost = age > self._lost_after
            out.append(
                AmplifierStatus(
                    node=n,
                    statusword=0,
                    state="LOST" if lost else "RUNNING",
                    current=self._current.get(n, 0.0),
                    heartbeat_age=age,
                    lost=lost,
                    fault=False,
                    nmt="n/a",
                )
            )
        return out

    def lost(self, now: float) -> list[int]:
        """Controllers whose last STATUS is older than three periods at ``now`` [s]."""
        return [
            n for n in self.nodes if n not in self._seen or now - self._seen[n] > self._lost_after
        ]

    async def stop(self) -> None:
        """Zero every controller and close the bus (idempotent)."""
        self.close()

    def close(self) -> None:
        """Synchronous :meth:`stop`."""
        if self._closed:
            return
        self._closed = True
        self._started = False
        self.zero()
        if self._notifier is not None:
            self._notifier.stop()
        if self._bus is not None:
            self._bus.shutdown()
        self._bus = None
        self._notifier = None

    @property
    def started(self) -> bool:
        return self._started

    @property
    def _lost_after(self) -> float:
        return LOST_PERIODS * self.bus_params.heartbeat_period

    def _send(self, n: int, current: float) -> None:
        bus = self._bus
        if bus is None:
            return
        msg = can.Message(
            arbitration_id=self._ids[n], data=encode_set_current(current), is_extended_id=True
        )
        try:
            bus.send(msg)
        except Exception as e:
            self.count(send_error_kind(e))

    def _on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.count("error_frame")
            return
        n = self._status_ids.get(msg.arbitration_id) if msg.is_extended_id else None
        if n is None or len(msg.data) < _STATUS.size:
            return  # including our own SET_CURRENT echoed by udp_multicast
        _erpm, current, _duty = decode_status(bytes(msg.data))
        self._current[n] = current
        self._seen[n] = self._clock()
