"""The CiA 402 backend's frames: what goes to the drives and what is heard from them.

Out, on the control loop's thread: RPDO1 (controlword 0x6040, target torque 0x6071 as per mille
of the rated current 0x6075, HARDWARE_PROTOCOLS.md §5.4), NMT commands and our heartbeat, each
entered in the :class:`~.buswatch.OwnFrameLedger` before it leaves on a bus that echoes it.
In, on canopen's notifier thread (or the event loop's, :class:`DrainingNotifier`): TPDO1
(statusword 0x6041, actual current 0x6078) and EMCY, only stored in :class:`Heard` for the loop
to read; heartbeats are the supervision's (:mod:`.cia402_supervision`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import can
import canopen

from . import cia402_od as od
from .base import AmplifierStatus
from .buswatch import OwnFrameLedger


class DrainingNotifier(can.Notifier):
    """python-can's notifier on the event loop, reading every frame that is waiting when the
    bus's descriptor is readable (up to ``DRAIN_MAX``), not one per pass of the loop: our
    five setpoints' echoes and the drives' status frames come in bursts, and each pass of the
    loop costs as much as a frame."""

    DRAIN_MAX = 64

    def _on_message_available(self, bus: can.BusABC) -> None:
        for _ in range(self.DRAIN_MAX):
            try:
                msg = bus.recv(0)
                if msg is None:
                    return
                self._on_message_received(msg)
            except Exception as exc:
                # As the receive thread does: the listeners' on_error counts it (a malformed
                # datagram, a bus error) and reception goes on; an error nobody handles is
                # raised to the event loop's handler, which logs it and keeps the reader.
                if not self._on_error(exc):
                    raise


class ErrorFrameCounter(can.Listener):
    """Counts CAN error frames (socketcan delivers them when error reporting is on) and failed
    receptions with ``count`` (the backend's error counters)."""

    def __init__(self, count: Callable[[str], None]):
        self.count = count

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.count("error_frame")

    def on_error(self, exc: Exception) -> None:
        self.count("receive_failed")


class Heard:
    """What the notifier thread last heard from one drive (single assignments only, so the
    loop's thread reads it without a lock)."""

    def __init__(self) -> None:
        self.hb_time: float | None = None  # [s] backend clock, last heartbeat
        self.hb_seq = 0
        self.nmt = -1  # NMT state code of the last heartbeat
        self.tpdo_time: float | None = None  # [s] backend clock, last status PDO
        self.tpdo_seq = 0
        self.statusword = 0
        self.actual = 0  # per mille
        self.emcy = 0
        self.hb_window = (0.0, 0)  # (start, count)
        self.tpdo_window = (0.0, 0)

    @property
    def nmt_name(self) -> str:
        """The NMT state of the last heartbeat (``UNKNOWN`` before one)."""
        return od.NMT_NAMES.get(self.nmt, "UNKNOWN")


def track_own_frames(network: canopen.Network, ledger: OwnFrameLedger) -> None:
    """Enter canopen's own frames (SDO requests, NMT) in ``ledger`` as well, before they go."""
    send = network.send_message

    def tracked(can_id: int, data: bytes, remote: bool = False) -> None:
        data = bytes(data)
        ledger.add(can_id, data)
        try:
            send(can_id, data, remote)
        except Exception:
            ledger.cancel(can_id, data)
            raise

    network.send_message = tracked  # type: ignore[method-assign]


class DriveFrames:
    """The frames to and from the drives ``nodes``.

    ``rated`` and ``limit``: per node, the rated current (1000 per mille) and the largest |i|
    ever sent [A]; ``transmit``: one frame out, False if it did not go (the backend's, which
    counts failures); ``bus_open``: whether there is a bus to send on; ``clock``: the backend's
    monotonic clock [s] for the times in :class:`Heard`.
    """

    def __init__(
        self,
        nodes: Sequence[int],
        rated: dict[int, float],
        limit: dict[int, float],
        master_node_id: int,
        master_heartbeat_period: float,
        transmit: Callable[[int, bytes], bool],
        bus_open: Callable[[], bool],
        clock: Callable[[], float],
    ):
        self.nodes = list(nodes)
        self.rated = rated
        self.limit = limit
        self.master_node_id = master_node_id
        self.master_heartbeat_period = master_heartbeat_period
        self._transmit = transmit
        self._bus_open = bus_open
        self._clock = clock
        self.heard = {n: Heard() for n in self.nodes}
        self.ledger: OwnFrameLedger | None = None  # set when the bus echoes our frames
        self.touched = False  # any frame sent to the drives: only then does close() talk
        self._cob = {n: od.RPDO1_BASE + n for n in self.nodes}
        self._next_master_hb = -math.inf

    # -- out --------------------------------------------------------------------------------

    def send_raw(self, can_id: int, data: bytes) -> bool:
        """One frame out, entered in the ledger first (its echo may beat the return)."""
        if not self._bus_open():
            return False
        ledger = self.ledger
        if ledger is not None:
            ledger.add(can_id, data)
        self.touched = True
        sent = self._transmit(can_id, data)
        if not sent and ledger is not None:
            ledger.cancel(can_id, data)
        return sent

    def nmt(self, command: int, node: int) -> None:
        self.send_raw(od.NMT_ID, bytes([command, node]))

    def send_controlword(self, node: int, controlword: int) -> None:
        """RPDO1 to ``node``: ``controlword`` with a zero target."""
        self.send_raw(self._cob[node], od.PDO_FORMAT.pack(controlword, 0))

    def send_targets(self, values: Sequence[int], controlword: int) -> None:
        """RPDO1 to every drive: ``controlword`` and per-mille targets ``values``, config order."""
        pack = od.PDO_FORMAT.pack
        for n, v in zip(self.nodes, values, strict=True):
            self.send_raw(self._cob[n], pack(controlword, v))

    def send_currents(self, currents: Sequence[float]) -> list[float]:
        """RPDO1 *enable operation* with each current [A] clipped to its limit as per-mille
        target; returns the currents [A] the targets stand for, config order."""
        out = []
        controlword, pack = od.CW_ENABLE_OPERATION, od.PDO_FORMAT.pack
        to_permille, to_amps = od.amps_to_permille, od.permille_to_amps
        rated_of, cob, limit_of, send = self.rated, self._cob, self.limit, self.send_raw
        for n, current in zip(self.nodes, currents, strict=True):
            rated, limit = rated_of[n], limit_of[n]
            # the clip of ThrusterBackend.clip, inline: this is the tick's hot path
            clipped = -limit if current < -limit else (limit if current > limit else current)
            permille = to_permille(clipped, rated)
            send(cob[n], pack(controlword, permille))
            out.append(to_amps(permille, rated))
        return out

    def master_heartbeat(self, now: float) -> None:
        """Our heartbeat (OPERATIONAL) when it is due at ``now`` [s]."""
        if now >= self._next_master_hb:
            self.send_raw(od.HEARTBEAT_BASE + self.master_node_id, b"\x05")
            self._next_master_hb = now + self.master_heartbeat_period

    # -- in (notifier thread) ---------------------------------------------------------------

    def on_status(self, node: int, data: bytearray) -> bool:
        """Store a TPDO1 of ``node``; False for a frame too short to be one."""
        if len(data) < od.PDO_FORMAT.size:
            return False
        statusword, actual = od.PDO_FORMAT.unpack_from(data)
        heard = self.heard[node]
        heard.statusword = statusword
        heard.actual = actual
        heard.tpdo_time = self._clock()
        heard.tpdo_seq += 1
        return True

    def on_emcy(self, node: int, data: bytearray) -> bool:
        """Store the error code of an EMCY of ``node``; False for a frame too short."""
        if len(data) < 2:
            return False
        self.heard[node].emcy = int.from_bytes(data[:2], "little")
        return True

    # -- status -----------------------------------------------------------------------------

    def status(self, node: int, now: float, heartbeat_age: float, lost: bool) -> AmplifierStatus:
        """What was last heard from ``node``, decoded, at ``now`` [s]."""
        heard = self.heard[node]
        statusword = heard.statusword
        return AmplifierStatus(
            node=node,
            statusword=statusword,
            state=od.state_name(statusword),
            current=od.permille_to_amps(heard.actual, self.rated[node]),
            heartbeat_age=heartbeat_age,
            lost=lost,
            fault=bool(statusword & od.SW_FAULT_BIT),
            nmt=heard.nmt_name,
            error_code=heard.emcy,
            status_age=math.inf if heard.tpdo_time is None else now - heard.tpdo_time,
        )
