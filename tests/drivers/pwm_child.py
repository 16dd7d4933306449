"""A process that drives a PWM tree and then ends as told (``python pwm_child.py CHIP MODE``):
``return`` (the interpreter exits normally, no stop), ``raise`` (an unhandled exception),
``os_exit`` (no Python exit path at all), ``sigkill`` (killed); ``atexit`` returns like
``return`` but has no neutral guard (only ``atexit`` is left). Prints ``commanding <guard pid>``
once every channel has its pulse, then waits for a line on stdin before ending."""

from __future__ import annotations

import asyncio
import os
import signal
import sys
from types import SimpleNamespace

from rovd.drivers.pwm.backend import PwmBackend

from rovd.config.pwm import PwmConfig

CHANNELS = [3, 0, 7, 12, 5]


def main(chip: str, mode: str) -> None:
    units = [SimpleNamespace(node_id=i + 1, current_limit=1.0, rated_current=1.0) for i in range(5)]
    guard = mode != "atexit"
    backend = PwmBackend(
        units, PwmConfig(chip=chip, channels=CHANNELS, command_timeout=0.0), guard=guard
    )
    asyncio.run(backend.start())
    backend.send([0.5] * 5)
    print("commanding", backend._guard.pid if guard else 0, flush=True)
    sys.stdin.readline()
    if mode == "raise":
        raise RuntimeError("unhandled")
    if mode == "os_exit":
        os._exit(3)
    if mode == "sigkill":
        os.kill(os.getpid(), signal.SIGKILL)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
