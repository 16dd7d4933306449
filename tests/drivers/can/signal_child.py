"""Child process for the SIGTERM/SIGINT test: emulator, backend and a recorder in one process.

Streams non-zero setpoints until a signal arrives; prints ``READY`` once current flows, then on
the way out one JSON line: the last RPDO1 target per node and the emulated applied currents.
The daemon follows the same pattern: signals cancel the main task, ``async with`` stops the
backend.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

from rovd.drivers.can import make_backend
from rovd.drivers.can.safety import cancel_on_signals
from rovd.hil.amplifier import AmplifierEmulator

from rovd.config import load_config

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
from tests.drivers.can.harness import Recorder, virtual_cfg, wait_until

ROOT = Path(__file__).resolve().parents[3]


async def control(cfg, emu) -> None:
    cancel_on_signals(asyncio.current_task())  # type: ignore[arg-type]
    async with make_backend(cfg) as backend:
        announced = False
        while True:
            backend.send([3.0, 3.0, -2.0, 1.0, 1.0])
            if not announced and all(emu.applied_current(n) != 0.0 for n in (1, 2, 3, 4, 5)):
                print("READY", flush=True)
                announced = True
            await asyncio.sleep(0.01)


def main() -> None:
    cfg = virtual_cfg(load_config(ROOT / "config" / "jhurov.toml").thrusters, "signal-child")
    nodes = [u.node_id for u in cfg.unit]
    emu = AmplifierEmulator(nodes, channel=cfg.can.channel)
    rec = Recorder(cfg.can.channel)
    emu.start()
    try:
        asyncio.run(control(cfg, emu))
    except asyncio.CancelledError:
        pass
    finally:
        last = {n: rec.setpoints(n)[-1][1] for n in nodes if rec.setpoints(n)}
        # the emulator takes the last frames on its own thread: give it a moment (bounded)
        wait_until(lambda: all(emu.applied_current(n) == 0.0 for n in nodes), timeout=2.0)
        applied = {n: emu.applied_current(n) for n in nodes}
        print(json.dumps({"last": last, "applied": applied}), flush=True)
        emu.stop()
        rec.close()


if __name__ == "__main__":
    main()
