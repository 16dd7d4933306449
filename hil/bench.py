"""The bench's real-time loop: CAN currents -> thrust -> plant -> sensor bytes on ptys.

One asyncio loop on an absolute timerfd grid at ``rate_hz``: read the current each emulated
amplifier applies (or the throttle each emulated ESC, a VESC on CAN, runs at), turn it into
thrust (``f = k_t i_c``, or the bench's T200 curve at the battery's voltage; optional lag),
body wrench ``tau = B f``, integrate the plant over the elapsed period, and let every sensor
emulator emit what is due (on a pty each; the supply voltage into a file, as sysfs shows it).
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import gc
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from rovd.config import RovdConfig
from rovd.control.allocation import Allocator
from rovd.runtime.clock import TimerfdClock

from .amplifier import AmplifierEmulator
from .config import HilConfig
from .plant import plant_from_config, thruster_truth
from .sensors import PtyPort, Truth, make_emulators


def _toml_value(v: object) -> str:
    return json.dumps(v)  # strings and numbers are valid TOML when written as JSON


class Bench:
    """Stands in for the vehicle: plant, sensor emulators, amplifier emulators."""

    def __init__(self, cfg: HilConfig, vehicle: RovdConfig):
        self.cfg = cfg
        self.vehicle = vehicle
        self.allocator = Allocator(vehicle.thrusters)
        self.plant = plant_from_config(cfg, vehicle)
        self.thrust = thruster_truth(self.allocator, vehicle, cfg.actuators)
        self.emulators = make_emulators(cfg)
        self.ports = {name: _port_for(emu) for name, emu in self.emulators.items()}
        self.nodes = self.allocator.node_ids
        self.amps = _drives_for(cfg, vehicle, self.nodes)
        self.tau = np.zeros(4)
        self.currents = np.zeros(self.allocator.n)
        self._stop = asyncio.Event()
        self.ticks = 0
        self.missed = 0

    def overlay_toml(self) -> str:
        """A config overlay that points the daemon at this bench's ports and bus."""
        lines = ["# written by rov-hil: the bench's ports and CAN bus"]
        for name, port in self.ports.items():
            lines += [f"[sensors.{name}]", f"port = {_toml_value(port.name)}", ""]
        lines += [
            "[thrusters.can]",
            f"interface = {_toml_value(self.cfg.can.interface)}",
            f"channel = {_toml_value(self.cfg.can.channel)}",
            "",
        ]
        return "\n".join(lines)

    def stop(self) -> None:
        self._stop.set()

    @property
    def volts(self) -> float:
        """The supply's true voltage [V] (NaN: current-mode thrusters, no battery)."""
        return getattr(self.thrust, "volts", float("nan"))

    def _apply_faults(self, t: float) -> None:
        for f in self.cfg.faults:
            if f.kind == "amplifier_loss" and f.node is not None:
                self.amps.set_lost(f.node, f.active(t))
            elif f.kind == "thruster_reversed" and f.node is not None:
                self.thrust.set_reversed(self.nodes.index(f.node), f.active(t))

    async def run(self, duration: float | None = None, overlay_out: Path | None = None) -> None:
        loop = asyncio.get_running_loop()
        self.amps.start()
        try:
            for name, emu in self.emulators.items():
                port = self.ports[name]
                if port.master is not None:  # a file port has nothing to read back
                    loop.add_reader(port.master, lambda p=port, e=emu: p.write(e.service(p.read())))
            if overlay_out is not None:
                overlay_out.write_text(self.overlay_toml())
            # The start-up heap (object dictionaries, numpy) is never scanned again: a full
            # collection would pause the emulated hardware's thread with the rest.
            gc.collect()
            gc.freeze()
            print(
                json.dumps(
                    {
                        "ports": {k: p.name for k, p in self.ports.items()},
                        "can": self.cfg.can.model_dump(),
                    }
                ),
                flush=True,
            )
            await self._loop(duration)
        finally:
            for port in self.ports.values():
                if port.master is not None:
                    loop.remove_reader(port.master)
            self.amps.stop()
            for port in self.ports.values():
                port.close()

    async def _loop(self, duration: float | None) -> None:
        period = 1.0 / self.cfg.rate_hz
        clock = TimerfdClock(period)
        t0 = clock.start
        epoch = time.time() - (time.monotonic() - t0)  # the Unix time of bench time 0
        for emu in self.emulators.values():
            if hasattr(emu, "epoch"):  # stamps in UTC, as the daemon's drivers read them
                emu.epoch = epoch
        b = self.allocator.b
        log = None
        writer = None
        if self.cfg.truth_log:
            log = open(self.cfg.truth_log, "w", newline="")  # noqa: SIM115 - closed below
            writer = csv.writer(log)
            writer.writerow(
                [
                    "t_mono",
                    "t",
                    *[f"eta{i}" for i in range(4)],
                    *[f"nu{i}" for i in range(4)],
                    *[f"tau{i}" for i in range(4)],
                    *[f"i{j}" for j in range(self.allocator.n)],
                ]
            )
        last_flush = time.monotonic()
        try:
            while not self._stop.is_set():
                tick = await clock.next_tick()
                t = tick.deadline - t0
                if duration is not None and t >= duration:
                    break
                self._apply_faults(t)
                self.currents = np.array([self.amps.applied_current(n) for n in self.nodes])
                h = period * (1 + tick.missed)
                f = self.thrust.step(self.currents, h)
                self.tau = b @ f
                self.plant.step(self.tau, h)
                self.ticks += 1
                self.missed += tick.missed
                truth = Truth(t, self.plant.eta, self.plant.nu, self.volts)
                for name, emu in self.emulators.items():
                    self.ports[name].write(emu.poll(truth))
                if writer is not None and self.ticks % 4 == 0:
                    writer.writerow(
                        [
                            f"{tick.deadline:.6f}",
                            f"{t:.4f}",
                            *(f"{v:.6f}" for v in self.plant.eta),
                            *(f"{v:.6f}" for v in self.plant.nu),
                            *(f"{v:.3f}" for v in self.tau),
                            *(f"{v:.4f}" for v in self.currents),
                        ]
                    )
                    if tick.now - last_flush > 0.5:
                        log.flush()  # type: ignore[union-attr]
                        last_flush = tick.now
        finally:
            clock.close()
            if log is not None:
                log.close()


def _port_for(emu):
    """Where an emulator's bytes go: a pty, or a file for the supply voltage (sysfs)."""
    if getattr(emu, "port_kind", "pty") == "file":
        from .emulators.power import FilePort

        return FilePort()
    return PtyPort()


def _drives_for(cfg: HilConfig, vehicle: RovdConfig, nodes: list[int]):
    """The emulated drives on the bench's bus: CiA 402 amplifiers, or VESCs (ESC thrusters,
    the throttle as the duty cycle) for a ``vesc`` backend."""
    if vehicle.thrusters.backend == "vesc":
        from .vesc_drives import VescDrives

        duty = vehicle.thrusters.vesc.command == "duty"
        return VescDrives(nodes, interface=cfg.can.interface, channel=cfg.can.channel, duty=duty)
    return AmplifierEmulator(
        nodes,
        rated_current={t.node_id: t.rated_current for t in vehicle.thrusters.unit},
        interface=cfg.can.interface,
        channel=cfg.can.channel,
        tick=cfg.can.tick_s,
    )


async def run_bench(bench: Bench, duration: float | None, overlay_out: Path | None) -> int:
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(sig, bench.stop)
    await bench.run(duration, overlay_out)
    frames = {k: e.frames for k, e in bench.emulators.items()}
    print(
        json.dumps(
            {
                "stopped": True,
                "ticks": bench.ticks,
                "missed": bench.missed,
                "frames": frames,
                "amplifier_stalls_s": [round(gap, 4) for _, gap in bench.amps.stalls],
            }
        ),
        file=sys.stderr,
        flush=True,
    )
    return 0
