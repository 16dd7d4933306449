"""The bench of the fault campaign: ``rovd.hil.bench.Bench`` plus faults injected while it runs.

``python -m rovd.hil.faults.benchproc --control SOCK --links DIR ...`` runs the ordinary bench
(plant,
sensor emulators on ptys, amplifier emulators on CAN, truth log) and serves one JSON request per
line on the unix socket ``SOCK``:

- ``{"op": "amps"}``: what every emulated amplifier really does: CiA 402 state, NMT state,
  applied current [A], command timeouts; with the bench's monotonic time;
- ``{"op": "amp", "node": N, "do": "lost"|"found"|"fault"|"reboot"|"reverse"|"unreverse"}``:
  an amplifier falls off the bus or comes back, enters FAULT (EMCY), or reboots (boot-up
  message, PRE-OPERATIONAL, SWITCH ON DISABLED, as after a power cycle); or its thruster's
  rotor turns against its current (motor phases swapped: the drive applies and reports the
  commanded current, the thrust has the opposite sign, ``ThrusterTruth.set_reversed``) or
  turns the right way again;
- ``{"op": "sensor", "sensor": S, "do": KIND, "duration": s, ...}``: a serial fault on one
  line for ``duration`` seconds of bench time: ``garbage`` (random bytes mixed in),
  ``dropout`` (silence), ``frozen``, ``outlier`` (``magnitude``, ``probability``), ``offset``
  (``offset`` added to what the sensor reports, on SHARPS coordinate ``axis``), ``badsum``
  (every frame's checksum wrong), ``truncate`` (every frame cut in half), ``range`` /
  ``nan`` (SHARPS fixes out of range / with ``nan`` fields), ``endless`` (printable bytes and
  no line end), ``hold`` (frames kept back, then sent in one burst), ``unplug`` (the device
  node disappears, and comes back as a new pty when the time is up).

The daemon opens each sensor through a symlink in ``DIR`` (written into its overlay), so a
replugged sensor comes back under the same name, as a USB serial adapter does with a udev rule.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from rovd.drivers import sharps
from rovd.drivers.can import cia402_od as od

from rovd.cli.argtypes import int_range
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.config import ConfigError, load_config
from rovd.config.locate import BENCH

from ..bench import Bench
from ..config import Fault, HilConfig, load_hil_config
from ..sensors import PtyPort

_NO_FD = os.open(os.devnull, os.O_RDONLY)
_NATIVE = ("garbage", "dropout", "frozen", "outlier", "offset", "stall", "bottom_lock")
_MANGLE = ("badsum", "truncate", "range", "nan", "endless", "hold", "unplug")


class SwitchPort:
    """A sensor line the campaign can mangle, hold back or unplug; the bench writes through it.

    Looks like :class:`rovd.hil.sensors.PtyPort` to the bench (``write``, ``read``, ``master``,
    ``name``, ``close``); ``name`` is the symlink the daemon opens.
    """

    def __init__(self, link: Path):
        self.link = link
        self.pty: PtyPort | None = None
        self.mode: str | None = None
        self.until = 0.0
        self.held = bytearray()
        self.reader: Any = None  # the bench's read callback, re-registered on replug
        self.truth_frame: Any = None  # () -> bytes: a frame built from the truth (range, nan)
        self._plug()

    @property
    def name(self) -> str:
        return str(self.link)

    @property
    def master(self) -> int:
        # Unplugged: an fd that is never registered, so the bench's remove_reader is a no-op.
        return _NO_FD if self.pty is None else self.pty.master

    def _plug(self) -> None:
        self.pty = PtyPort()
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(self.pty.name)
        os.replace(tmp, self.link)

    def unplug(self, loop: asyncio.AbstractEventLoop) -> None:
        if self.pty is None:
            return
        with contextlib.suppress(Exception):
            loop.remove_reader(self.pty.master)
        self.link.unlink(missing_ok=True)
        self.pty.close()
        self.pty = None

    def replug(self, loop: asyncio.AbstractEventLoop) -> None:
        if self.pty is not None:
            return
        self._plug()
        if self.reader is not None:
            assert self.pty is not None
            loop.add_reader(self.pty.master, self.reader)

    def write(self, data: bytes) -> None:
        if self.pty is None or (not data and self.mode != "endless"):
            return
        m = self.mode
        if m == "hold":
            self.held += data
            return
        if m == "badsum":
            data = b"".join(_bad_checksum(f) for f in data.split(b"\r\n") if f)
        elif m == "truncate":
            data = data[: max(1, len(data) // 2)]
        elif m in ("range", "nan") and self.truth_frame is not None:
            data = self.truth_frame(m)
        elif m == "endless":
            data = b"A" * 64  # 12.8 kB/s at 200 Hz, about a 115200 baud line, never a line end
        self.pty.write(data)

    def read(self) -> bytes:
        return b"" if self.pty is None else self.pty.read()

    def close(self) -> None:
        if self.pty is not None:
            self.pty.close()
        self.link.unlink(missing_ok=True)


def _bad_checksum(frame: bytes) -> bytes:
    """``frame`` (without CR LF) with its last checksum digit changed; as is if it has none."""
    if len(frame) > 3 and frame[-3:-2] == b"*":
        last = frame[-1:]
        return frame[:-1] + (b"0" if last != b"0" else b"1") + b"\r\n"
    if frame:
        return frame[:-1] + bytes([frame[-1] ^ 0x01])  # binary frames: break the CRC
    return frame


class FaultBench(Bench):
    """The bench with the campaign's control socket and switchable sensor lines."""

    def __init__(self, cfg: HilConfig, vehicle: Any, links: Path, control: Path):
        super().__init__(cfg, vehicle)
        links.mkdir(parents=True, exist_ok=True)
        for name, p in list(self.ports.items()):
            if p.master is not None:  # a serial line (a file port, the voltage, stays)
                p.close()
                self.ports[name] = SwitchPort(links / name)  # type: ignore[assignment]
        if "sharps" in self.ports:
            self.ports["sharps"].truth_frame = self._sharps_frame  # type: ignore[attr-defined]
        self.control = control
        self.t = 0.0
        self.injected: list[dict[str, Any]] = []

    def _sharps_frame(self, kind: str) -> bytes:
        x, y, z = (float(v) for v in self.plant.eta[:3])
        if kind == "range":
            return sharps.encode_psimssb(x + 1e6, y - 1e6, z + 5e3, t=self.t)
        return sharps.encode_psimssb(float("nan"), y, float("inf"), t=self.t)

    def _apply_faults(self, t: float) -> None:
        self.t = t
        super()._apply_faults(t)
        loop = asyncio.get_running_loop()
        for port in self.ports.values():
            if not isinstance(port, SwitchPort):
                continue
            sp: SwitchPort = port
            if sp.mode is not None and t >= sp.until:
                mode, sp.mode = sp.mode, None
                if mode == "hold" and sp.pty is not None:
                    burst, sp.held = bytes(sp.held), bytearray()
                    sp.pty.write(burst)  # one burst after the stall (what fits, as a UART)
                elif mode == "unplug":
                    sp.replug(loop)
            elif sp.mode == "endless":
                sp.write(b"")

    # ---- control socket ------------------------------------------------------------------

    def handle(self, req: dict[str, Any]) -> dict[str, Any]:
        op = req.get("op")
        if op == "amps":
            return {
                "t_mono": time.monotonic(),
                "t": self.t,
                "amps": {
                    str(n): {
                        "state": self.amps.state(n),
                        "nmt": self.amps.nmt_state(n),
                        "applied": self.amps.applied_current(n),
                        "timeouts": self.amps.timeouts(n),
                    }
                    for n in self.nodes
                },
            }
        if op == "amp":
            n, do = int(req["node"]), req["do"]
            if do in ("lost", "found"):
                self.amps.set_lost(n, do == "lost")
            elif do == "fault":
                self.amps.inject_fault(n)
            elif do == "reboot":
                self._reboot(n)
            elif do in ("reverse", "unreverse"):
                self.thrust.set_reversed(self.nodes.index(n), do == "reverse")
            else:
                return {"ok": False, "error": f"unknown amp action {do!r}"}
            return {"ok": True, "t_mono": time.monotonic()}
        if op == "sensor":
            return self._sensor(req)
        return {"ok": False, "error": f"unknown op {op!r}"}

    def _reboot(self, n: int) -> None:
        """A power cycle of drive ``n`` seen from the bus: boot-up, PRE-OPERATIONAL, disabled."""
        d = self.amps._drives[n]  # the emulator has no reboot of its own; its state under lock
        with d.lock:
            d.node.nmt._state = od.NMT_CODES["PRE-OPERATIONAL"]
            self.amps._set_state(d, "SWITCH ON DISABLED")
            d.applied, d.target, d.master_hb = 0.0, 0, None
        self.amps._send(od.HEARTBEAT_BASE + n, b"\x00")

    def _sensor(self, req: dict[str, Any]) -> dict[str, Any]:
        name, kind = req["sensor"], req["do"]
        dur = float(req.get("duration", 1.0))
        if name not in self.emulators:
            return {"ok": False, "error": f"no sensor {name!r}"}
        if kind in _NATIVE:
            keys = ("magnitude", "probability", "rate_hz", "offset", "axis")
            extra = {k: req[k] for k in keys if k in req}
            f = Fault(kind=kind, sensor=name, start_s=self.t, duration_s=dur, **extra)
            self.emulators[name].faults.append(f)
        elif kind in _MANGLE and isinstance(self.ports[name], SwitchPort):
            port: SwitchPort = self.ports[name]  # type: ignore[assignment]
            port.mode, port.until = kind, self.t + dur
            if kind == "unplug":
                port.unplug(asyncio.get_running_loop())
        else:
            return {"ok": False, "error": f"unknown sensor fault {kind!r}"}
        self.injected.append({**req, "t": self.t})
        return {"ok": True, "t_mono": time.monotonic()}

    async def serve(self) -> asyncio.AbstractServer:
        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while line := await reader.readline():
                    try:
                        reply = self.handle(json.loads(line))
                    except Exception as e:  # a bad request is answered, the bench goes on
                        reply = {"ok": False, "error": repr(e)}
                    writer.write((json.dumps(reply) + "\n").encode())
                    await writer.drain()
            finally:
                writer.close()

        self.control.unlink(missing_ok=True)
        return await asyncio.start_unix_server(client, path=str(self.control))

    async def run(self, duration: float | None = None, overlay_out: Path | None = None) -> None:
        for name, port in self.ports.items():
            emu = self.emulators[name]
            port.reader = lambda p=port, e=emu: p.write(e.service(p.read()))  # type: ignore[attr-defined]
        server = await self.serve()
        try:
            await super().run(duration, overlay_out)
        finally:
            server.close()
            self.control.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(
        prog="python -m rovd.hil.faults.benchproc",
        description="The fault campaign's bench: rov-hil run with faults set while it runs "
        "(started by rov-hil faults, one per session).",
        epilog=exit_help(e0="stopped (SIGTERM, SIGINT)", e2="bad command line or config"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument(
        "--control", type=Path, required=True, help="Unix socket the campaign drives it on"
    )
    p.add_argument("--links", type=Path, required=True, help="folder of the sensors' pty links")
    p.add_argument(
        "--overlay-out", type=Path, required=True, help="where to write the daemon's overlay"
    )
    p.add_argument("--truth-log", required=True, help="CSV of the true state")
    p.add_argument(
        "--sched-fifo",
        type=int_range(1, 99),
        metavar="PRIO",
        help="run under SCHED_FIFO at PRIO (default: normal scheduling)",
    )
    args = p.parse_args(argv)
    try:
        cfg, vehicle_path = load_hil_config(args.config, {"truth_log": args.truth_log})
        vehicle = load_config(vehicle_path)
    except ConfigError as e:  # one line per problem
        return config_error("rovd.hil.faults.benchproc", e)
    bench = FaultBench(cfg, vehicle, args.links, args.control)
    if args.sched_fifo is not None:
        from rovd.config import RealtimeConfig
        from rovd.runtime.realtime import apply_realtime

        apply_realtime(RealtimeConfig(sched_fifo_priority=args.sched_fifo))
    from ..bench import run_bench

    return asyncio.run(run_bench(bench, None, args.overlay_out))


if __name__ == "__main__":
    sys.exit(main())
