"""Run a command inside a private network namespace whose loopback carries multicast.

python-can's ``udp_multicast`` bus must never reach a real network. ``unshare -n`` (as root)
gives a fresh namespace with only ``lo``; bringing it up with a multicast route keeps every CAN
frame of the bench and the daemon on that loopback. Processes started from inside share it.
"""

from __future__ import annotations

import os
import shutil

SETUP = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"


def available() -> tuple[bool, str]:
    """Whether a private namespace can be made here, and why not."""
    if os.geteuid() != 0:
        return False, (
            "CAN over udp_multicast runs only in a private network namespace, which needs root "
            "(`sudo make demo`); or set up vcan0 (README, systemd/) and set [can] interface = "
            '"socketcan", channel = "vcan0" in config/hil.toml'
        )
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return False, f"`{tool}` not found (util-linux, iproute2)"
    return True, ""


def wrap(cmd: list[str]) -> list[str]:
    """``cmd`` prefixed so that it runs in a new private network namespace."""
    return ["unshare", "-n", "--", "sh", "-c", f'{SETUP} && exec "$@"', "rovd-netns", *cmd]


def in_private_namespace() -> bool:
    """True when this process's network namespace has loopback alone."""
    import socket

    return all(name == "lo" for _, name in socket.if_nameindex())


def reexec_inside(module: str, argv: list[str], can_interface: str = "udp_multicast") -> int | None:
    """Run ``python -m module argv`` in a fresh private namespace unless already in one.

    Only udp_multicast needs the namespace; on ``socketcan`` (vcan0, can0) the caller goes on
    where it is. Returns the child's exit code, or None when the caller should go on. Prints
    why and returns 2 when no namespace can be made here.
    """
    import subprocess
    import sys

    if can_interface != "udp_multicast" or in_private_namespace():
        return None
    ok, why = available()
    if not ok:
        print(f"{module}: {why}", file=sys.stderr)
        return 2
    return subprocess.call(wrap([sys.executable, "-m", module, *argv]))
