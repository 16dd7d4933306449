"""Emulated VESC motor controllers for the bench (the far end of rovd.drivers.can.vesc).

Each controller takes SET_CURRENT (1) as its applied current or SET_DUTY (0) as its applied
duty cycle (the last command decides the control mode, as in the firmware: a current command
ends duty control and the reverse), zeroes both after its own command timeout
(``APPCONF_TIMEOUT_MSEC``, 1 s by default; shorter here by choice) and broadcasts STATUS (9)
every ``status_period`` with the applied current and duty. There is no motor here: in duty mode
the current in STATUS is 0, and the bench's truth model turns :meth:`VescEmulator.applied_duty`
into thrust (a thrust curve of the throttle). :meth:`VescEmulator.set_lost` silences and deafens
one controller.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable

import can
from rovd.drivers.can.bus import make_bus
from rovd.drivers.can.vesc import (
    CMD_SET_CURRENT,
    CMD_SET_DUTY,
    CMD_STATUS,
    decode_set_duty,
    vesc_id,
)


class VescEmulator:
    """VESC controllers with ids ``ids`` on one bus; ``timeout`` and ``status_period`` in s."""

    def __init__(
        self,
        ids: Iterable[int],
        *,
        interface: str = "virtual",
        channel: str = "rovd",
        status_period: float = 0.02,
        timeout: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.ids = list(ids)
        self.interface = interface
        self.channel = channel
        self.status_period = status_period
        self.timeout = timeout
        self._clock = clock
        self._applied = dict.fromkeys(self.ids, 0.0)
        self._duty = dict.fromkeys(self.ids, 0.0)
        self._last_cmd = dict.fromkeys(self.ids, -float("inf"))
        self._lost: set[int] = set()
        self._timeouts = dict.fromkeys(self.ids, 0)
        self._set_ids = {vesc_id(CMD_SET_CURRENT, i): i for i in self.ids}
        self._duty_ids = {vesc_id(CMD_SET_DUTY, i): i for i in self.ids}
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()

    def start(self) -> None:
        self._bus = make_bus(self.interface, self.channel)
        self._notifier = can.Notifier(self._bus, [self._on_message], timeout=0.1)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="vesc-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._notifier is not None:
            self._notifier.stop()
        if self._bus is not None:
            self._bus.shutdown()
        self._thread = self._notifier = self._bus = None

    def applied_current(self, controller: int) -> float:
        """The current [A] the controller applies now."""
        return self._applied[controller]

    def applied_duty(self, controller: int) -> float:
        """The duty cycle (fraction, −1..1) the controller applies now (0 under current control)."""
        return self._duty[controller]

    def timeouts(self, controller: int) -> int:
        """How often the command timeout zeroed this controller."""
        return self._timeouts[controller]

    def set_lost(self, controller: int, lost: bool) -> None:
        """Fault injection: a lost controller neither sends STATUS nor hears commands."""
        with self._lock:
            (self._lost.add if lost else self._lost.discard)(controller)

    def _on_message(self, msg: can.Message) -> None:
        if not msg.is_extended_id or len(msg.data) < 4:
            return
        arb = msg.arbitration_id
        i = self._set_ids.get(arb, self._duty_ids.get(arb))
        if i is None:
            return
        with self._lock:
            if i in self._lost:
                return
            if arb in self._duty_ids:
                self._duty[i] = decode_set_duty(bytes(msg.data))
                self._applied[i] = 0.0
            else:
                self._applied[i] = int.from_bytes(msg.data[:4], "big", signed=True) / 1000.0
                self._duty[i] = 0.0
            self._last_cmd[i] = self._clock()

    def _run(self) -> None:
        next_status = self._clock()
        while not self._stop.wait(0.001):
            now = self._clock()
            with self._lock:
                for i in self.ids:
                    running = self._applied[i] != 0.0 or self._duty[i] != 0.0
                    if running and now - self._last_cmd[i] > self.timeout:
                        self._applied[i] = self._duty[i] = 0.0
                        self._timeouts[i] += 1
                due = now >= next_status
                frames = []
                if due:
                    next_status = now + self.status_period
                    for i in self.ids:
                        if i not in self._lost:
                            current = round(self._applied[i] * 10)
                            duty = round(self._duty[i] * 1000)
                            data = (
                                (0).to_bytes(4, "big")
                                + current.to_bytes(2, "big", signed=True)
                                + duty.to_bytes(2, "big", signed=True)
                            )
                            frames.append((vesc_id(CMD_STATUS, i), data))
            for arb, data in frames:
                try:
                    self._bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=True))
                except Exception:
                    continue  # the bench keeps going on a full bus
