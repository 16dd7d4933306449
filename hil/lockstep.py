"""Lock-step experiments: the daemon's own tick against the bench's plant, faster than real time.

The same ``Daemon.step`` as on the vehicle (estimator, ControlCore, allocation, backend), on a
``LockstepClock`` that this runner advances: between two ticks the plant is integrated on the
bench grid and every sensor emulator's bytes go straight into the daemon's driver with the
simulated arrival time. Only the transports are left out, each through a public seam: no ptys
(bytes are handed to ``SerialSensorDriver.feed``, the drivers' entry point for bytes that did
not come through their port; the depth sensor's emulator is put straight into streaming with
``ParoEmulatorPort.start_streaming``, there being no serial start-up exchange) and no CAN bus
(``LoopbackBackend.applied`` gives the currents the plant then applies).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time

import numpy as np
from pydantic import ValidationError
from rovd.drivers.can.loopback import LoopbackBackend

from rovd import DOFS
from rovd.cli.argtypes import controller, dof_list, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.config import ConfigError, RovdConfig, deep_merge, load_config
from rovd.config.locate import BENCH
from rovd.frames import wrap_angle
from rovd.runtime.clock import LockstepClock
from rovd.runtime.daemon import Daemon

from .config import HilConfig, load_hil_config
from .emulators import EPOCH
from .metrics import norms_table
from .plant import plant_from_config, thruster_truth
from .sensors import Truth, make_emulators


class LockstepRun:
    """Daemon and bench in one process on simulated time (t = 0 at the first tick)."""

    def __init__(self, vehicle: RovdConfig, bench: HilConfig, enable: list[str] | None = None):
        over = {"thrusters": {"backend": "loopback"}, "daemon": {"log": {"path": None}}}
        if enable is not None:
            over["daemon"]["enable_on_start"] = enable
        vehicle = vehicle.merged(over, "the bench's overlay")
        self.clock = LockstepClock(1.0 / vehicle.control.rate_hz)
        self.daemon = Daemon(vehicle, clock=self.clock)
        backend = self.daemon.backend
        if not isinstance(backend, LoopbackBackend):  # pragma: no cover - the override above
            raise TypeError(f"lock-step runs need the loopback backend, not {backend!r}")
        asyncio.run(backend.start())
        self.backend = backend
        self.plant = plant_from_config(bench, vehicle)
        self.thrust = thruster_truth(self.daemon.allocator, vehicle, bench.actuators)
        self.emulators = make_emulators(bench)
        for emu in self.emulators.values():
            emu.start_streaming()  # no serial start-up exchange here
        usbl = self.daemon.drivers.get("usbl")
        if usbl is not None:  # a fix's age: its GGA time against the simulated arrival
            usbl.utc_of = lambda t: EPOCH + t
        self.substeps = max(1, round(bench.rate_hz / vehicle.control.rate_hz))
        # The bench's thruster faults (physics of the truth); sensor faults belong to the
        # emulators, which apply their own.
        self.faults = [f for f in bench.faults if f.kind == "thruster_reversed"]
        self.nodes = self.daemon.allocator.node_ids

    @property
    def volts(self) -> float:
        """The supply's true voltage [V] (NaN: current-mode thrusters, no battery)."""
        return getattr(self.thrust, "volts", float("nan"))

    def run(self, duration: float) -> dict[str, np.ndarray]:
        """Step for ``duration`` simulated seconds; returns per-tick arrays (t, x_d, v_d, truth
        eta and world velocity, mode code, tracking flags, currents)."""
        d = self.daemon
        period = self.clock.period
        h = period / self.substeps
        n = round(duration / period)
        rec = {k: np.zeros((n, 4)) for k in ("x_d", "v_d", "eta", "vel", "tracking", "tau")}
        rec["t"] = np.zeros(n)
        rec["active"] = np.zeros(n, dtype=bool)
        t_bench = 0.0
        for k in range(n):
            tick = self.clock.advance()
            res = d.step(tick)
            currents = np.asarray(self.backend.applied)
            rec["t"][k] = tick.now
            rec["x_d"][k], rec["v_d"][k] = res.x_d, res.v_d
            rec["eta"][k], rec["vel"][k] = self.plant.eta, self.plant.world_velocity
            rec["tracking"][k] = res.tracking
            rec["tau"][k] = res.tau
            rec["active"][k] = res.mode.value == "active"
            t_bench = self.advance_bench(currents, t_bench, h)
        return rec

    def advance_bench(self, currents: np.ndarray, t_bench: float, h: float) -> float:
        """One control period of the bench after a tick: the amplifiers' ``currents`` through the
        thrust lag into the plant, ``substeps`` steps of ``h`` [s], each followed by the sensor
        emulators' bytes fed to the daemon's drivers. Returns the bench time [s] after it."""
        d = self.daemon
        b = d.allocator.b
        for _ in range(self.substeps):
            for f in self.faults:
                if f.node in self.nodes:
                    self.thrust.set_reversed(self.nodes.index(f.node), f.active(t_bench))
            tau = b @ self.thrust.step(currents, h)
            self.plant.step(tau, h)
            t_bench += h
            truth = Truth(t_bench, self.plant.eta, self.plant.nu, self.volts)
            for name, emu in self.emulators.items():
                data = emu.poll(truth)
                if data and name in d.drivers:
                    d.drivers[name].feed(data, t_bench)
        return t_bench


def norms(rec: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """The paper's X_err, V_err per DOF over the ticks where it tracks (vs the plant's truth)."""
    out = {}
    for i, dof in enumerate(DOFS):
        on = (rec["tracking"][:, i] > 0) & rec["active"]
        if on.any():
            dx = rec["x_d"][on, i] - rec["eta"][on, i]
            if dof == "x4":
                dx = wrap_angle(dx)
            out[dof] = {
                "x_err": float(np.mean(np.abs(dx))),
                "v_err": float(np.mean(np.abs(rec["v_d"][on, i] - rec["vel"][on, i]))),
                "seconds": float(on.sum() * (rec["t"][1] - rec["t"][0])),
            }
    return out


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="python -m rovd.hil.lockstep",
        description=__doc__.splitlines()[0],
        epilog=exit_help(e0="done", e2="bad command line or config"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument(
        "--controller", type=controller, default="NL", help="the law of every DOF (PD ... EANL)"
    )
    p.add_argument(
        "--traj",
        type=dof_list,
        default="x1",
        help="DOFs on their sinusoid, a comma list or all; the others hold",
    )
    p.add_argument("--duration", type=positive("seconds"), default=60.0, help="simulated seconds")
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (SI units) instead of a table"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = "python -m rovd.hil.lockstep"
    over = {
        "control": {"dof": {d: {"controller": args.controller} for d in DOFS}},
        "trajectory": {d: {"kind": "hold"} for d in DOFS if d not in args.traj},
    }
    try:
        bench, vehicle_path = load_hil_config(args.config)
        merged = deep_merge(load_config(vehicle_path).model_dump(), over)
        vehicle = RovdConfig.model_validate(merged)
    except (ConfigError, ValidationError) as e:  # one line per problem
        return config_error(prog, e)
    run = LockstepRun(vehicle, bench, enable=list(DOFS))
    t0 = time.perf_counter()
    rec = run.run(args.duration)
    wall = time.perf_counter() - t0
    result = {
        "controller": args.controller,
        "simulated_s": args.duration,
        "wall_s": wall,
        "x_real_time": args.duration / wall,
        "norms": norms(rec),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(
            f"{args.controller} on {','.join(args.traj)}: {args.duration:g} s simulated in "
            f"{wall:.2f} s wall ({result['x_real_time']:.1f}x real time)"
        )
        print("\n".join(norms_table(result["norms"])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
