"""Imported by every Python process of the vcan e2e in ``.ci/vm.py`` (PYTHONPATH is set there).

canopen's client timeouts (SDO answer 0.3 s, CiA 402 status PDO 0.2 s, one state step 0.4 s)
are sized for a real CPU; under qemu's software emulation Python runs 15-20x slower and a drive
emulator's answer can take longer than that although nothing is wrong on the bus. They are
scaled by the factor the VM's config scales everything else by:
``K = rate_hz(config/jhurov.toml) / rate_hz(.ci/vcan-vm.toml)``; the protocol is unchanged.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[4]


def scale() -> float:
    """``K``: the host's control rate over the VM's (10 for 100 Hz and 10 Hz)."""

    def rate(path: Path) -> float:
        with open(path, "rb") as f:
            return float(tomllib.load(f)["control"]["rate_hz"])

    return rate(_ROOT / "config" / "jhurov.toml") / rate(_ROOT / ".ci" / "vcan-vm.toml")


if os.environ.get("ROVD_IN_VM") == "1":
    try:
        from canopen.profiles.p402 import BaseNode402
        from canopen.sdo.client import SdoClient
    except ImportError:  # a process that does not use canopen
        pass
    else:
        k = scale()
        SdoClient.RESPONSE_TIMEOUT *= k
        for name in (
            "TIMEOUT_CHECK_TPDO",
            "TIMEOUT_SWITCH_STATE_SINGLE",
            "TIMEOUT_SWITCH_OP_MODE",
            "TIMEOUT_RESET_FAULT",
        ):
            setattr(BaseNode402, name, getattr(BaseNode402, name) * k)
