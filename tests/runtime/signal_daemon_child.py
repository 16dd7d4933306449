"""Child process for the daemon's signal tests: the real ``Daemon`` (no sensors, emulated
amplifiers on an in-process virtual bus) whose loop also streams non-zero setpoints, standing in
for a controller holding station.

Prints ``READY`` once every amplifier applies current, ``CONTINUED`` when 20 more ticks with
current applied followed a SIGHUP, and on the way out one JSON line: the daemon's exit code,
stop reason, the last RPDO1 target per node and the currents the emulators apply.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from rovd.hil.amplifier import AmplifierEmulator

from rovd.config import load_config
from rovd.config.base import deep_merge
from rovd.runtime.daemon import Daemon
from rovd.runtime.logfmt import configure_logging
from tests.drivers.can.harness import Recorder, wait_until

ROOT = Path(__file__).resolve().parents[2]
DEMAND = [3.0, 3.0, -2.0, 1.0, 1.0]


class Holding(Daemon):
    """The daemon, with a controller that always wants current while the loop runs."""

    def __init__(self, cfg, emu):
        super().__init__(cfg)
        self.emu = emu
        self.nodes = [u.node_id for u in cfg.thrusters.unit]
        self.ready = False
        self.hup_tick: int | None = None
        self.continued = False

    def step(self, tick):
        # In place of the control core: every tick the drives are commanded (and so walked to
        # OPERATION ENABLED by the backend) with current on every thruster.
        self.ticks += 1
        res = self.backend.send(DEMAND, enable=True)
        applied = all(self.emu.applied_current(n) != 0.0 for n in self.nodes)
        if applied and not self.ready:
            self.ready = True
            print("READY", flush=True)
        if self.signals_seen.get("SIGHUP") and self.hup_tick is None:
            self.hup_tick = self.ticks
        late = self.hup_tick is not None and self.ticks - self.hup_tick >= 20
        if late and applied and not self.continued:
            self.continued = True
            print("CONTINUED", flush=True)
        return res


def main() -> None:
    configure_logging()
    channel = f"rovd-signal-{sys.argv[1]}"
    base = load_config(ROOT / "config" / "jhurov.toml")
    over = {
        "sensors": {n: {"enabled": False} for n in ("sharps", "paro", "kvh", "ln200")},
        "thrusters": {"can": {"interface": "virtual", "channel": channel}},
        "ops": {"command_endpoint": None, "telemetry_endpoint": None},
        "daemon": {"overrun_limit_s": 5.0, "realtime": {"gc_freeze": False}},
    }
    cfg = type(base).model_validate(deep_merge(base.model_dump(), over))
    nodes = [u.node_id for u in cfg.thrusters.unit]
    emu = AmplifierEmulator(nodes, channel=channel)
    rec = Recorder(channel)
    emu.start()
    daemon = Holding(cfg, emu)
    try:
        code = asyncio.run(daemon.run())
    finally:
        last = {n: rec.setpoints(n)[-1][1] for n in nodes if rec.setpoints(n)}
        wait_until(lambda: all(emu.applied_current(n) == 0.0 for n in nodes), timeout=2.0)
        applied = {n: emu.applied_current(n) for n in nodes}
        emu.stop()
        rec.close()
    out = {"code": code, "reason": daemon.stop_reason, "last": last, "applied": applied}
    print(json.dumps(out), flush=True)
    sys.exit(code)


if __name__ == "__main__":
    main()
