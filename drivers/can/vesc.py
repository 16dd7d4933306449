"""VESC motor controllers over CAN, behind the same interface as CiA 402 (HARDWARE_PROTOCOLS §5.2).

VESC frames use 29-bit ids: bits 15–8 the command, bits 7–0 the controller id. Commands used:

- SET_CURRENT (1): int32 big-endian, current [A] × 1000, sent by the loop every tick (the
  default, ``command = "current"``: a current-mode amplifier, the paper's §IV model);
- SET_DUTY (0): int32 big-endian, duty cycle (a fraction in [−1, 1]) × 100000, sent instead when
  ``command = "duty"``: the setpoint is a throttle, as an ESC takes it (a thrust-curve thruster
  whose command is in [−1, 1]); the VESC firmware clamps it to its ``l_max_duty``;
- STATUS (9), broadcast by each VESC (enable it in VESC Tool): ERPM int32, current int16 [A × 10],
  duty int16 [× 1000].

There is no state machine, no SDO and no heartbeat: :meth:`VescBackend.start` waits for a STATUS
from every controller; a controller is lost when its last STATUS is older than three periods
(``heartbeat_period`` is taken as the STATUS period). The VESC's own command timeout
(``APPCONF_TIMEOUT_MSEC``, 1 s by default) zeroes it if the loop stops; set it shorter in VESC
Tool. On udp_multicast our own SET_CURRENT/SET_DUTY frames come back: they are ignored by
command id. Zero in duty mode is SET_DUTY 0 (the ESC's neutral), in current mode SET_CURRENT 0.
"""

from __future__ import annotations

import asyncio
import struct
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

import can

from .base import (
    AmplifierParams,
    AmplifierStatus,
    BackendParams,
    BusParams,
    StartupError,
    ThrusterBackend,
)

CMD_SET_DUTY = 0
CMD_SET_CURRENT = 1
CMD_STATUS = 9

VescCommand = Literal["current", "duty"]
"""What the setpoint is: a current [A] (SET_CURRENT) or a duty cycle in [−1, 1] (SET_DUTY)."""

_SET = struct.Struct(">i")
_STATUS = struct.Struct(">ihh")


def vesc_id(command: int, controller: int) -> int:
    """29-bit arbitration id of ``command`` for VESC ``controller``."""
    return (command & 0xFF) << 8 | (controller & 0xFF)


def _int32(value: float, scale: float) -> bytes:
    """``value`` × ``scale`` as int32 big-endian, saturated at the int32 range."""
    return _SET.pack(max(-(2**31), min(2**31 - 1, round(value * scale))))


def encode_set_current(current: float) -> bytes:
    """SET_CURRENT payload for ``current`` [A] (int32 big-endian, mA)."""
    return _int32(current, 1000.0)


def encode_set_duty(duty: float) -> bytes:
    """SET_DUTY payload for ``duty`` (fraction, −1..1; int32 big-endian, duty × 100000)."""
    return _int32(duty, 100000.0)


def decode_set_duty(data: bytes) -> float:
    """SET_DUTY payload → duty (fraction)."""
    return _SET.unpack_from(data)[0] / 100000.0


def decode_status(data: bytes) -> tuple[int, float, float]:
    """STATUS payload → (ERPM, current [A], duty [-1, 1])."""
    erpm, current, duty = _STATUS.unpack_from(data)
    return erpm, current / 10.0, duty / 1000.0


class VescBackend(ThrusterBackend):
    """VESC controllers (``node_id`` = VESC controller id) on one CAN bus.

    The base owns the lifecycle, the setpoint checks and clip and the loss bookkeeping; here is
    the VESC protocol: SET_CURRENT (or SET_DUTY, ``command = "duty"``) out, STATUS in (a STATUS
    counts as a heartbeat). In duty mode every setpoint is a duty cycle, so every unit's
    ``current_limit`` (the largest |setpoint|) must be at most 1.

    Raises:
        ValueError: an unknown ``command``, or a duty limit above 1.
    """

    unit_noun = "controller"

    def __init__(
        self,
        units: Sequence[AmplifierParams],
        bus: BusParams,
        *,
        clock: Callable[[], float] = time.monotonic,
        command: VescCommand = "current",
    ):
        if command not in ("current", "duty"):
            raise ValueError(f"VESC command must be 'current' or 'duty', not {command!r}")
        super().__init__(units, bus, clock=clock)
        if command == "duty":
            over = [u.node_id for u in units if u.current_limit > 1.0]
            if over:
                raise ValueError(
                    f"VESC {over}: a duty command is a fraction in [-1, 1]; current_limit "
                    "(the largest |setpoint|) must be at most 1"
                )
        self.command: VescCommand = command
        self._encode = encode_set_duty if command == "duty" else encode_set_current
        self._notifier: can.Notifier | None = None
        self._seen: dict[int, float] = {}
        self._current: dict[int, float] = {}
        self._duty: dict[int, float] = {}
        cmd = CMD_SET_DUTY if command == "duty" else CMD_SET_CURRENT
        self._ids = {n: vesc_id(cmd, n) for n in self.nodes}
        self._status_ids = {vesc_id(CMD_STATUS, n): n for n in self.nodes}

    async def _start(self) -> None:
        """Open the bus and wait (≤ ``startup_timeout``) for a STATUS from every controller,
        then zero them all.

        Raises:
            StartupError: naming the controllers that stayed silent.
        """
        bus = self._open_bus()
        self._notifier = can.Notifier(bus, [self._on_message], timeout=0.1)
        deadline = time.monotonic() + self.bus_params.startup_timeout
        while any(n not in self._seen for n in self.nodes):
            if time.monotonic() > deadline:
                silent = [n for n in self.nodes if n not in self._seen]
                raise StartupError(f"VESC {silent}: no STATUS (enable CAN status in VESC Tool)")
            await asyncio.sleep(0.005)
        self.zero()

    @classmethod
    def from_config(cls, cfg: BackendParams, **kwargs: Any) -> VescBackend:
        """The backend for ``cfg`` (rovd's ThrustersConfig): ``cfg.vesc.command`` picks the
        setpoint's kind (``current`` where the config has no ``vesc`` table)."""
        vesc = getattr(cfg, "vesc", None)
        command = kwargs.pop("command", getattr(vesc, "command", "current"))
        return cls(cfg.unit, cfg.can, command=command, **kwargs)

    def _send_checked(self, currents: Sequence[float], enable: bool) -> Sequence[float]:
        """One SET_CURRENT [A] (or SET_DUTY) per controller, clipped; zeros for all if one is
        lost or the loop commands nothing (``enable`` false: a VESC has no disabled state to
        put it in, so zero every tick is what keeps it still). Returns the setpoints sent."""
        if not enable:
            currents = self._zeros
        elif self.lost(self._clock()):
            self.count("unhealthy_zeroed")
            currents = self._zeros
        out = []
        for n, c in zip(self.nodes, currents, strict=True):
            c = self.clip(n, c)
            self._send(n, c)
            out.append(c)
        return out

    def zero(self) -> None:
        """SET_CURRENT 0 (SET_DUTY 0 in duty mode) to every controller now; no-op before
        start."""
        for n in self.nodes:
            self._send(n, 0.0)

    def status(self) -> list[AmplifierStatus]:
        """Last STATUS of every controller (VESCs report no fault state over STATUS)."""
        now = self._clock()
        out = []
        for n in self.nodes:
            age = self.heartbeat_age(n, now)
            lost = age > self.lost_after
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

    def last_heard(self, node: int) -> float | None:
        """When ``node``'s last STATUS arrived (the STATUS period stands in for a heartbeat's)."""
        return self._seen.get(node)

    def _release(self) -> None:
        """Zero every controller, stop listening, close the bus."""
        self.zero()
        if self._notifier is not None:
            self._notifier.stop()
        if self._bus is not None:
            self._bus.shutdown()
        self._notifier = None

    def diagnostics(self) -> dict[str, object]:
        """The error counters, the command kind and each controller's last reported duty."""
        return {
            **super().diagnostics(),
            "command": self.command,
            "duty": {n: self._duty.get(n) for n in self.nodes},
        }

    def _send(self, n: int, setpoint: float) -> None:
        self._transmit(self._ids[n], self._encode(setpoint), extended=True)

    def _on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.count("error_frame")
            return
        n = self._status_ids.get(msg.arbitration_id) if msg.is_extended_id else None
        if n is None or len(msg.data) < _STATUS.size:
            return  # including our own SET_CURRENT/SET_DUTY echoed by udp_multicast
        _erpm, current, duty = decode_status(bytes(msg.data))
        self._current[n] = current
        self._duty[n] = duty
        self._seen[n] = self._clock()
