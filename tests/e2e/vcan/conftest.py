"""Tests that need a kernel with SocketCAN: they run in ``.ci/vm.py``'s VM (``make vcan-e2e``).

Outside the VM this folder is not collected (the default ``make test`` runs on a kernel without
CAN); inside it, a missing ``vcan0`` fails every test instead of skipping it.
"""

from __future__ import annotations

import os
import socket
import subprocess

import pytest

IN_VM = os.environ.get("ROVD_IN_VM") == "1"
collect_ignore_glob = [] if IN_VM else ["test_*.py"]

VCAN = "vcan0"


@pytest.fixture(autouse=True)
def vcan() -> str:
    """The interface name, after checking it is there and up (as ``.ci/vm.py`` leaves it)."""
    names = {name for _, name in socket.if_nameindex()}
    if VCAN not in names:
        pytest.fail(f"{VCAN} missing: run these tests with `make vcan-e2e` (.ci/vm.py)")
    subprocess.run(["ip", "link", "set", VCAN, "up"], check=True)
    return VCAN


def pytest_report_header() -> str:
    from canopen.sdo.client import SdoClient

    return f"vcan e2e in .ci/vm.py: canopen SDO answer timeout {SdoClient.RESPONSE_TIMEOUT:.2f} s"
