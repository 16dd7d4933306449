"""Watch the CAN bus for frames on the identifiers only the master may send.

CAN has no sender address and no authentication: whoever sends on an RPDO identifier drives the
amplifier. The master therefore claims a set of identifiers (its RPDOs, NMT, SDO requests to its
nodes, its own heartbeat) and treats every frame on them that it did not send itself as a
foreign master on the bus.

On buses that echo a node's own frames back to it (python-can ``udp_multicast``) the master's
own frames are told apart by exact accounting: every frame sent is entered in an
:class:`OwnFrameLedger` under (identifier, payload) before it leaves, and each echo takes one
entry out again; a frame with no entry left is foreign. On buses without an echo (socketcan,
``virtual``) every frame received on a claimed identifier is foreign.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

import can

from . import cia402_od as od

ECHO_EXPIRY_S = 1.0
"""A sent frame whose echo has not come back within this time no longer absorbs a later one."""


class OwnFrameLedger:
    """Frames this node sent whose echo is still due, by (identifier, payload).

    ``clock``: monotonic clock [s] used only to expire entries whose echo never came (bounds the
    memory and how long a lost echo could hide an identical foreign frame).
    """

    def __init__(self, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self._due: dict[tuple[int, bytes], deque[float]] = {}
        self._lock = threading.Lock()
        self.sent: dict[int, int] = {}  # frames sent per identifier
        self.echoed: dict[int, int] = {}  # echoes matched per identifier
        self.expired = 0

    def add(self, can_id: int, data: bytes) -> None:
        """Enter one frame about to be sent (call *before* ``bus.send``: the echo may come back
        on another thread before ``send`` returns)."""
        now = self._clock()
        key = (can_id, bytes(data))
        with self._lock:
            q = self._due.get(key)
            if q is None:
                q = self._due[key] = deque()
            while q and now - q[0] > ECHO_EXPIRY_S:
                q.popleft()
                self.expired += 1
            q.append(now)
            self.sent[can_id] = self.sent.get(can_id, 0) + 1

    def cancel(self, can_id: int, data: bytes) -> None:
        """Take back the entry of a frame whose ``send`` failed (no echo will come)."""
        key = (can_id, bytes(data))
        with self._lock:
            q = self._due.get(key)
            if q:
                q.pop()
                self.sent[can_id] -= 1

    def take(self, can_id: int, data: bytes) -> bool:
        """True (and the entry is used up) if this frame is the echo of one we sent."""
        key = (can_id, bytes(data))
        with self._lock:
            q = self._due.get(key)
            if not q:
                return False
            q.popleft()
            self.echoed[can_id] = self.echoed.get(can_id, 0) + 1
            return True


def claimed_ids(nodes: Iterable[int], master_node_id: int) -> dict[int, str]:
    """Identifier → kind of every frame only the master may send to ``nodes``."""
    ids = {od.NMT_ID: "nmt", od.HEARTBEAT_BASE + master_node_id: "master_heartbeat"}
    for n in nodes:
        for k in range(4):  # RPDO1-4: the drive maps only RPDO1, but nobody else may use any
            ids[od.RPDO1_BASE + 0x100 * k + n] = "rpdo"
        ids[od.SDO_RX_BASE + n] = "sdo"
    return ids


def describe(kind: str, msg: can.Message) -> str:
    """What a foreign frame is, in words an operator can act on."""
    cid = msg.arbitration_id
    data = bytes(msg.data)
    if kind == "nmt" and len(data) >= 2:
        name = od.NMT_COMMAND_NAMES.get(data[0], f"0x{data[0]:02X}")
        target = "all nodes" if data[1] == 0 else f"node {data[1]}"
        return f"NMT {name} for {target} that rovd did not send"
    if kind == "master_heartbeat":
        return f"a second master heartbeat on 0x{cid:03X} (another master on the bus?)"
    if kind == "rpdo" and len(data) >= od.PDO_FORMAT.size:
        cw, target = od.PDO_FORMAT.unpack_from(data)
        return (
            f"foreign RPDO on 0x{cid:03X} (controlword 0x{cw:04X}, target {target} permille; "
            "another master?)"
        )
    if kind == "sdo":
        return f"foreign SDO request to node {cid - od.SDO_RX_BASE} (another master?)"
    return f"foreign {kind} frame on 0x{cid:03X}"


class BusWatch(can.Listener):
    """Sits in front of canopen's listener: claimed identifiers never reach canopen (no
    subscriber of the master needs them), foreign frames on them go to ``on_foreign``.

    ``ledger``: our own frames when the bus echoes them, else ``None`` (nothing comes back, so
    anything received on a claimed identifier is foreign).
    """

    def __init__(
        self,
        inner: can.Listener,
        claimed: dict[int, str],
        ledger: OwnFrameLedger | None,
        on_foreign: Callable[[str, can.Message], None],
    ):
        self.inner = inner
        self.claimed = claimed
        self.ledger = ledger
        self.on_foreign = on_foreign
        self.own_echoes = 0
        self.foreign = 0

    def on_message_received(self, msg: can.Message) -> None:
        kind = None if msg.is_extended_id else self.claimed.get(msg.arbitration_id)
        if kind is None:
            self.inner.on_message_received(msg)
            return
        if self.ledger is not None and self.ledger.take(msg.arbitration_id, bytes(msg.data)):
            self.own_echoes += 1
            return
        self.foreign += 1
        self.on_foreign(kind, msg)

    def on_error(self, exc: Exception) -> None:
        self.inner.on_error(exc)

    def stop(self) -> None:
        self.inner.stop()
