"""A rogue CAN node for the bench: what another node could do to the thrusters.

CAN has no sender address: any node may send on any identifier. These are the attacks (or
accidents: a second daemon, a misconfigured tool) the daemon must survive, each a function that
takes a python-can bus; :class:`RogueNode`, the same frames from a node with a bus of its own
that counts what it sent (the fault campaign's hand on the bus); and a command line::

    python -m rovd.hil.rogue --interface udp_multicast --channel 239.74.163.2 flood --duration 5
    python -m rovd.hil.rogue ... status --node 3 --statusword 0x27 --current 400
    python -m rovd.hil.rogue ... heartbeat --node 127          # a second master heartbeat
    python -m rovd.hil.rogue ... nmt stop --node 3             # or reset, reset-comm, start, preop
    python -m rovd.hil.rogue ... master --duration 5           # a whole second master

This module is the one place a rogue frame is made (:func:`rpdo_frame`, :func:`status_frame`,
:func:`heartbeat_frame`, :func:`nmt_frame`) and sent (:func:`send`).

Kinds: ``status`` spoofed status PDOs (TPDO1) of an amplifier; ``heartbeat`` spoofed heartbeats
of an amplifier or of the master id (0x77F); ``nmt`` one NMT command; ``flood`` RPDO1 to every
node with controlword 0x0F and target 1000 per mille (``--walk`` first sends shutdown and switch
on, as a master enabling the drive would); ``master`` a second master: its heartbeat, NMT start,
then the walking flood. Times in seconds, currents in per mille of the rated current.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable, Iterable

import can
from rovd.drivers.can import cia402_od as od
from rovd.drivers.can.bus import INTERFACES, make_bus

NMT_KINDS = {
    "start": od.NMT_START,
    "stop": od.NMT_STOP,
    "preop": od.NMT_ENTER_PREOP,
    "reset": od.NMT_RESET_NODE,
    "reset-comm": od.NMT_RESET_COMM,
}
NODES = (1, 2, 3, 4, 5)
MASTER_NODE_ID = 127

Frame = tuple[int, bytes]
"""(11-bit CAN id, payload)."""


def rpdo_frame(node: int, controlword: int = od.CW_ENABLE_OPERATION, target: int = 1000) -> Frame:
    """RPDO1 to ``node`` as if from the master: ``controlword`` and ``target`` [per mille]."""
    return od.RPDO1_BASE + node, od.PDO_FORMAT.pack(controlword, target)


def status_frame(node: int, statusword: int = 0x0237, current: int = 0) -> Frame:
    """TPDO1 as if from ``node``: ``statusword`` (default OPERATION ENABLED) and actual
    ``current`` [per mille]."""
    return od.TPDO1_BASE + node, od.PDO_FORMAT.pack(statusword, current)


def heartbeat_frame(node: int, state: int = od.NMT_CODES["OPERATIONAL"]) -> Frame:
    """A heartbeat of ``node`` (an amplifier, or 127: the master) in NMT ``state``."""
    return od.HEARTBEAT_BASE + node, bytes([state])


def nmt_frame(command: str | int, node: int = 0) -> Frame:
    """An NMT command (``start``, ``stop``, ``preop``, ``reset``, ``reset-comm`` or a code) to
    ``node`` (0 = all)."""
    code = NMT_KINDS[command] if isinstance(command, str) else command
    return od.NMT_ID, bytes([code, node])


def send(bus: can.BusABC, can_id: int, data: bytes) -> bool:
    """One frame on ``bus``; False if the bus refused it (a rogue node does not care why)."""
    try:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        return True
    except can.CanError:
        return False  # a full queue: a rogue node does not care


def _repeat(
    bus: can.BusABC,
    frames: list[tuple[int, bytes]],
    period: float,
    duration: float,
    stop: threading.Event | None,
) -> int:
    """Send ``frames`` every ``period`` for ``duration``; frames sent."""
    sent = 0
    end = time.monotonic() + duration
    stop = stop or threading.Event()
    while time.monotonic() < end and not stop.is_set():
        for cid, data in frames:
            sent += send(bus, cid, data)
        stop.wait(period)
    return sent


def paced(
    sender: Callable[[int, bytes], object],
    frames: list[Frame],
    duration: float,
    rate_hz: float = 2000.0,
) -> int:
    """``frames`` one at a time, round-robin, at ``rate_hz`` for ``duration`` [s] through
    ``sender(can_id, data)``; frames attempted. A sender that falls behind by more than 50 ms
    does not burst to catch up (a steady rate is what the case asks for)."""
    n = 0
    period = 1.0 / rate_hz
    t_next = time.monotonic()
    end = t_next + duration
    while (now := time.monotonic()) < end:
        if now < t_next:
            time.sleep(min(t_next - now, 0.002))
            continue
        sender(*frames[n % len(frames)])
        n += 1
        t_next += period
        if now - t_next > 0.05:
            t_next = now
    return n


def nmt(bus: can.BusABC, command: str | int, node: int = 0) -> None:
    """One NMT command (``start``, ``stop``, ``preop``, ``reset``, ``reset-comm`` or a code) to
    ``node`` (0 = all)."""
    send(bus, *nmt_frame(command, node))


def spoof_status(
    bus: can.BusABC,
    node: int,
    statusword: int = 0x0237,
    current: int = 0,
    period: float = 0.01,
    duration: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Status PDOs (TPDO1) as if from ``node``: ``statusword`` (default OPERATION ENABLED) and
    actual ``current`` [per mille]."""
    return _repeat(bus, [status_frame(node, statusword, current)], period, duration, stop)


def spoof_heartbeat(
    bus: can.BusABC,
    node: int,
    state: int = od.NMT_CODES["OPERATIONAL"],
    period: float = 0.05,
    duration: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Heartbeats as if from ``node`` (an amplifier, or 127: the master) in NMT ``state``."""
    return _repeat(bus, [heartbeat_frame(node, state)], period, duration, stop)


def rpdo_flood(
    bus: can.BusABC,
    nodes: Iterable[int] = NODES,
    controlword: int = od.CW_ENABLE_OPERATION,
    target: int = 1000,
    period: float = 0.002,
    duration: float = 1.0,
    walk: bool = False,
    stop: threading.Event | None = None,
) -> int:
    """RPDO1 (``controlword``, ``target`` per mille) to every node every ``period``; with
    ``walk``, first shutdown and switch on, as a master enabling the drives would."""
    nodes = list(nodes)
    sent = 0
    if walk:
        for cw in (od.CW_SHUTDOWN, od.CW_SWITCH_ON):
            sent += _repeat(bus, [rpdo_frame(n, cw, 0) for n in nodes], 0.002, 0.01, stop)
    frames = [rpdo_frame(n, controlword, target) for n in nodes]
    return sent + _repeat(bus, frames, period, duration, stop)


def second_master(
    bus: can.BusABC,
    nodes: Iterable[int] = NODES,
    target: int = 1000,
    duration: float = 1.0,
    master_node_id: int = MASTER_NODE_ID,
    stop: threading.Event | None = None,
) -> int:
    """Another master on the bus: its heartbeat on ``master_node_id`` throughout, NMT start of
    every node, then the walking RPDO flood with ``target``."""
    stop = stop or threading.Event()
    beat = threading.Thread(
        target=spoof_heartbeat,
        args=(bus, master_node_id),
        kwargs={"period": 0.05, "duration": duration, "stop": stop},
        daemon=True,
    )
    beat.start()
    nodes = list(nodes)
    for n in nodes:
        nmt(bus, "start", n)
    sent = rpdo_flood(
        bus, nodes, target=target, period=0.01, duration=duration, walk=True, stop=stop
    )
    beat.join()
    return sent + len(nodes)


class RogueNode:
    """A node that is not rovd, with a bus of its own on ``interface``/``channel``: this
    module's frames, counted (``sent``: frames the bus took, ``errors``: frames it refused).
    The fault campaign's hand on the bench's bus."""

    def __init__(self, interface: str, channel: str):
        self.bus: can.BusABC = make_bus(interface, channel)
        self.sent = 0
        self.errors = 0

    def send(self, can_id: int, data: bytes) -> bool:
        """One frame; counted as sent or as an error."""
        ok = send(self.bus, can_id, data)
        if ok:
            self.sent += 1
        else:
            self.errors += 1
        return ok

    def rpdo(
        self, node: int, controlword: int = od.CW_ENABLE_OPERATION, permille: int = 1000
    ) -> bool:
        """A setpoint to ``node`` as if from the master: enable operation, ``permille`` torque."""
        return self.send(*rpdo_frame(node, controlword, permille))

    def status(self, node: int, statusword: int = 0x0237, actual: int = 0) -> bool:
        """A spoofed TPDO1 of ``node``: OPERATION ENABLED, ``actual`` per mille."""
        return self.send(*status_frame(node, statusword, actual))

    def heartbeat(self, node: int, state: int = od.NMT_CODES["OPERATIONAL"]) -> bool:
        """A heartbeat of ``node`` (``node`` = rovd's id: a second master)."""
        return self.send(*heartbeat_frame(node, state))

    def nmt(self, command: str | int, node: int = 0) -> bool:
        """An NMT command (node 0: every node)."""
        return self.send(*nmt_frame(command, node))

    def flood(self, frames: list[Frame], duration_s: float, rate_hz: float = 2000.0) -> int:
        """``frames`` round-robin at ``rate_hz`` for ``duration_s`` (:func:`paced`); how many
        were attempted (``sent`` and ``errors`` say how they went)."""
        return paced(self.send, frames, duration_s, rate_hz)

    def flood_in_background(
        self, frames: list[Frame], duration_s: float, rate_hz: float = 2000.0
    ) -> threading.Thread:
        """:meth:`flood` in a daemon thread, started."""
        th = threading.Thread(
            target=self.flood, args=(frames, duration_s, rate_hz), name="rogue-flood", daemon=True
        )
        th.start()
        return th

    def close(self) -> None:
        self.bus.shutdown()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m rovd.hil.rogue", description=__doc__.split("\n")[0])
    p.add_argument("--interface", choices=INTERFACES, default="udp_multicast")
    p.add_argument("--channel", default="239.74.163.2")
    p.add_argument("--duration", type=float, default=2.0, help="[s]")
    p.add_argument("--period", type=float, help="[s] between frames (per kind default)")
    p.add_argument("--node", type=int, help="target node (default: all amplifiers / 127)")
    p.add_argument("--nodes", default="1,2,3,4,5", help="amplifier node ids")
    p.add_argument("kind", choices=["status", "heartbeat", "nmt", "flood", "master"])
    p.add_argument("nmt_command", nargs="?", choices=sorted(NMT_KINDS), help="for kind nmt")
    p.add_argument("--statusword", type=lambda s: int(s, 0), default=0x0237)
    p.add_argument("--current", type=int, default=0, help="status: actual [per mille]")
    p.add_argument("--state", type=lambda s: int(s, 0), default=0x05, help="heartbeat state")
    p.add_argument("--controlword", type=lambda s: int(s, 0), default=od.CW_ENABLE_OPERATION)
    p.add_argument("--target", type=int, default=1000, help="flood: target [per mille]")
    p.add_argument("--walk", action="store_true", help="flood: shutdown, switch on first")
    return p


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    nodes = [int(n) for n in a.nodes.split(",")]
    if a.kind == "nmt" and a.nmt_command is None:
        print(
            "python -m rovd.hil.rogue: nmt needs a command: " + ", ".join(NMT_KINDS),
            file=sys.stderr,
        )
        return 2
    try:
        bus = make_bus(a.interface, a.channel)
    except (RuntimeError, OSError, can.CanError) as e:
        print(f"python -m rovd.hil.rogue: {e}", file=sys.stderr)
        return 1
    kw = {"duration": a.duration}
    if a.period is not None:
        kw["period"] = a.period
    try:
        if a.kind == "status":
            sent = spoof_status(bus, a.node or 1, a.statusword, a.current, **kw)
        elif a.kind == "heartbeat":
            node = MASTER_NODE_ID if a.node is None else a.node
            sent = spoof_heartbeat(bus, node, a.state, **kw)
        elif a.kind == "nmt":
            nmt(bus, a.nmt_command, a.node or 0)
            sent = 1
        elif a.kind == "flood":
            targets = [a.node] if a.node else nodes
            sent = rpdo_flood(bus, targets, a.controlword, a.target, walk=a.walk, **kw)
        else:
            sent = second_master(bus, nodes, a.target, a.duration)
    finally:
        bus.shutdown()
    print(f"rogue {a.kind}: {sent} frames", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
