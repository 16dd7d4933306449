"""The campaign's hand on the CAN bus: a node that is not rovd, sending what a rogue node would.

A thin interface of its own (``Rogue``) so the cases do not depend on where the frames come
from; it speaks raw python-can frames on the bench's bus. CAN has no sender address: nothing in
a frame tells rovd that it did not send it, which is the point of these cases.
"""

from __future__ import annotations

import struct
import threading
import time

import can
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import make_bus

NMT_START, NMT_STOP, NMT_PREOP, NMT_RESET, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82


class Rogue:
    """Frames from another node on ``interface``/``channel`` (the bench's bus)."""

    def __init__(self, interface: str, channel: str):
        self.bus: can.BusABC = make_bus(interface, channel)
        self.sent = 0
        self.errors = 0

    def send(self, can_id: int, data: bytes) -> bool:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        except can.CanError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    # ---- what the cases send -------------------------------------------------------------

    def rpdo(self, node: int, controlword: int = 0x000F, permille: int = 1000) -> bool:
        """A setpoint to ``node`` as if from the master: enable operation, ``permille`` torque."""
        return self.send(od.RPDO1_BASE + node, od.PDO_FORMAT.pack(controlword, permille))

    def status(self, node: int, statusword: int = 0x0237, actual: int = 0) -> bool:
        """A spoofed TPDO1 of ``node``: OPERATION ENABLED, ``actual`` per mille."""
        return self.send(od.TPDO1_BASE + node, od.PDO_FORMAT.pack(statusword, actual))

    def heartbeat(self, node: int, state: int = 0x05) -> bool:
        """A heartbeat of ``node`` (0x05 OPERATIONAL; ``node`` = rovd's id: a second master)."""
        return self.send(od.HEARTBEAT_BASE + node, bytes([state]))

    def nmt(self, command: int, node: int = 0) -> bool:
        """An NMT command (node 0: every node)."""
        return self.send(0x000, struct.pack("<BB", command, node))

    def flood(
        self, frames: list[tuple[int, bytes]], duration_s: float, rate_hz: float = 2000.0
    ) -> int:
        """Send ``frames`` round-robin at ``rate_hz`` for ``duration_s``; how many went out."""
        n = 0
        period = 1.0 / rate_hz
        t_next = time.monotonic()
        end = t_next + duration_s
        while (now := time.monotonic()) < end:
            if now < t_next:
                time.sleep(min(t_next - now, 0.002))
                continue
            cid, data = frames[n % len(frames)]
            self.send(cid, data)
            n += 1
            t_next += period
            if now - t_next > 0.05:  # fell behind: do not burst to catch up
                t_next = now
        return n

    def flood_in_background(
        self, frames: list[tuple[int, bytes]], duration_s: float, rate_hz: float = 2000.0
    ) -> threading.Thread:
        th = threading.Thread(
            target=self.flood, args=(frames, duration_s, rate_hz), name="rogue-flood", daemon=True
        )
        th.start()
        return th

    def close(self) -> None:
        self.bus.shutdown()
