"""Open a python-can bus by config name, and drop our own frames where the bus echoes them.

``socketcan`` (``can0``, ``vcan0``) on a vehicle or a Linux bench; ``virtual`` in one process
(tests); ``udp_multicast`` across processes, only inside a private network namespace
(HARDWARE_PROTOCOLS.md §6). udp_multicast echoes the sender's own frames even with
``receive_own_messages=False`` (kernel multicast loopback), so the receive side filters the
CAN ids this node transmits: see :class:`DropOwnFrames`.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterable

import can

INTERFACES = ("socketcan", "virtual", "udp_multicast")


def make_bus(interface: str, channel: str, bitrate: int | None = None) -> can.BusABC:
    """A python-can bus for ``interface`` ∈ {socketcan, virtual, udp_multicast}.

    For udp_multicast, ``channel`` is the multicast group (e.g. ``239.74.163.2``); for
    socketcan the bitrate is set on the link (``ip link``), not here.

    Raises:
        ValueError: unknown interface.
        can.CanError: the bus could not be opened.
    """
    if interface not in INTERFACES:
        raise ValueError(f"unknown CAN interface {interface!r}; use one of {INTERFACES}")
    if interface == "virtual":
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    if interface == "udp_multicast":
        check_private_network()
        return can.Bus(interface="udp_multicast", channel=channel, receive_own_messages=False)
    return can.Bus(interface="socketcan", channel=channel, receive_own_messages=False)


def check_private_network() -> None:
    """Refuse udp_multicast unless this process sits in a network namespace with only loopback.

    CAN frames sent as UDP multicast must never reach a real network; a private namespace
    (``unshare -n``) whose only interface is ``lo`` guarantees that. ``ROVD_ALLOW_MULTICAST=1``
    overrides the check for someone who has isolated the traffic another way.

    Raises:
        RuntimeError: naming the interfaces that are present.
    """
    if os.environ.get("ROVD_ALLOW_MULTICAST") == "1":
        return
    # if_nameindex asks the kernel about this process's namespace (sysfs may show the host's).
    others = sorted(name for _, name in socket.if_nameindex() if name != "lo")
    if others:
        raise RuntimeError(
            "udp_multicast CAN runs only inside a private network namespace with loopback alone "
            f"(found {', '.join(others)}); start it under `unshare -n` (see README) or use "
            "socketcan/vcan0"
        )


def echoes_own_frames(interface: str) -> bool:
    """True for buses that deliver a node's own transmissions back to it."""
    return interface == "udp_multicast"


class DropOwnFrames(can.Listener):
    """Wraps a listener and drops frames whose id this node transmits itself.

    Used on udp_multicast, where our RPDOs, NMT commands, SDO requests and our heartbeat come
    back to us; on a real bus no one else may use those ids, so dropping them loses nothing.
    """

    def __init__(self, inner: can.Listener, own_ids: Iterable[int]):
        self.inner = inner
        self.own_ids = frozenset(own_ids)
        self.dropped = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.arbitration_id in self.own_ids:
            self.dropped += 1
            return
        self.inner.on_message_received(msg)

    def on_error(self, exc: Exception) -> None:
        self.inner.on_error(exc)

    def stop(self) -> None:
        self.inner.stop()
