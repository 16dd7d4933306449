"""Imported by every Python process of the vcan e2e in ``rovd.hil.vm`` (PYTHONPATH is set there).

canopen's client timeouts (SDO answer 0.3 s, CiA 402 status PDO 0.2 s, one state step 0.4 s)
are sized for a real CPU; under qemu's software emulation, on a shared host, Python runs 15-20x
slower and a drive emulator's answer can take longer than that although nothing is wrong on the
bus. The guest scales them by ``ROVD_VM_TIME_SCALE`` (default 5), as it scales the loop rate
(config/vcan-vm.toml); the protocol and the daemon's own supervision times are unchanged.
"""

from __future__ import annotations

import os

SCALE = float(os.environ.get("ROVD_VM_TIME_SCALE", "5"))

if os.environ.get("ROVD_IN_VM") == "1" and SCALE > 1:
    try:
        from canopen.profiles.p402 import BaseNode402
        from canopen.sdo.client import SdoClient
    except ImportError:  # a process that does not use canopen
        pass
    else:
        SdoClient.RESPONSE_TIMEOUT *= SCALE
        for name in (
            "TIMEOUT_CHECK_TPDO",
            "TIMEOUT_SWITCH_STATE_SINGLE",
            "TIMEOUT_SWITCH_OP_MODE",
            "TIMEOUT_RESET_FAULT",
        ):
            setattr(BaseNode402, name, getattr(BaseNode402, name) * SCALE)
