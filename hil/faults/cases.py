"""The campaign's cases: each injects one fault into the running bench, bus, process or command
socket and says what a safe daemon must end in (``expect``); the campaign measures the rest.

``expect``:

- ``zero``: every amplifier applies zero current by the end of the window (a stop);
- ``zero-throughout``: no amplifier applies current at any time in the window (nothing from
  anyone moves a thruster while rovd is not commanding them);
- ``continue``: control goes on: the daemon neither stops nor faults, and e-stop is accepted;
- ``detect``: the fault is reported (a WARNING line or a change of mode or enables);
- ``safe``: a soft fault: reported, and flown in its safe state (no zero-current fault, no
  exit).

``within`` bounds how far the true vehicle may drift from its reference before the daemon says
so, ``max_sink_m`` how far it may sink after; ``overlay`` gives a case a daemon of its own with
that TOML over the campaign's config.

A case returns ``Inj``: when the fault began (``t0``, monotonic), when the observation ends
(``t1``) and notes (replies, counts). Cases keep to a few seconds of bench time.
"""

from __future__ import annotations

import contextlib
import getpass
import json
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zmq

from rovd.runtime.logfiles import earlier_runs

from .. import netns
from .canbus import NMT_RESET, NMT_STOP, Rogue
from .session import Session, wait_until

NODES = (1, 2, 3, 4, 5)


@dataclass
class Inj:
    t0: float
    t1: float
    notes: dict[str, Any] = field(default_factory=dict)


@dataclass
class Case:
    name: str
    group: str
    run: Callable[[Session], Inj]
    expect: str
    quick: bool = False
    fresh: bool = False  # needs a daemon of its own (started before, restarted after)
    detect_within_ms: float | None = None  # detected later than this is too late
    within: tuple[float, float] | None = None  # most drift [m, deg] before detection
    max_sink_m: float | None = None  # most the vehicle may sink after detection [m]
    overlay: str | None = None  # TOML over the daemon's config (a daemon of its own)


def _observe(t0: float, window: float) -> float:
    t1 = t0 + window
    time.sleep(max(0.0, t1 - time.monotonic()))
    return t1


# ---- serial ----------------------------------------------------------------------------------


def sensor_case(sensor: str, kind: str, dur: float, window: float, **kw: Any) -> Callable:
    def run(s: Session) -> Inj:
        r = s.bench_request({"op": "sensor", "sensor": sensor, "do": kind, "duration": dur, **kw})
        t0 = r.get("t_mono", time.monotonic())
        return Inj(t0, _observe(t0, window), {"bench": r.get("error", "ok")})

    return run


# ---- CAN -------------------------------------------------------------------------------------


def amp_case(node: int, do: str, undo: str | None, dur: float, window: float) -> Callable:
    def run(s: Session) -> Inj:
        r = s.bench_request({"op": "amp", "node": node, "do": do})
        t0 = r["t_mono"]
        if undo is not None:
            time.sleep(dur)
            s.bench_request({"op": "amp", "node": node, "do": undo})
        return Inj(t0, _observe(t0, window))

    return run


def rogue(s: Session) -> Rogue:
    return Rogue("udp_multicast", s.can_channel)


def frame_flood(s: Session) -> Inj:
    # udp_multicast has no transmit queue to fill: the nearest is a flood every node must read.
    r = rogue(s)
    t0 = time.monotonic()
    n = r.flood([(0x001, bytes(8)), (0x7E5, bytes(8))], 2.0, rate_hz=5000)
    r.close()
    return Inj(t0, _observe(t0, 3.0), {"frames": n, "send_errors": r.errors})


def bus_down_up(s: Session) -> Inj:
    t0 = time.monotonic()
    subprocess.run(["ip", "link", "set", "lo", "down"], check=False)
    time.sleep(0.5)
    subprocess.run(["sh", "-c", netns.SETUP + " 2>/dev/null || true"], check=False)
    subprocess.run(["ip", "link", "set", "lo", "up"], check=False)
    return Inj(t0, _observe(t0, 3.0), {"down_s": 0.5})


# ---- commands --------------------------------------------------------------------------------


def _estop_check(s: Session, notes: dict[str, Any]) -> None:
    """E-stop through the real client, as an operator would; then the bench's truth."""
    rc, out = s.rovctl("estop", "campaign check")
    notes["estop_rc"] = rc
    notes["estop_reply"] = out[-160:]
    t = time.monotonic()
    zero = wait_until(
        lambda: all(a["applied"] == 0.0 for a in s.amps()["amps"].values()), 2.0, 0.01
    )
    notes["estop_zero_ms"] = round((time.monotonic() - t) * 1e3) if zero else None


def command_case(
    payloads: Callable[[Session], list[tuple[str, bytes]]],
    who: str = "operator",
    accept: tuple[str, ...] = (),
):
    """Send each payload raw; every one but those in ``accept`` must be refused with a reply
    (or dropped with a logged reason); then e-stop through rovctl."""

    def run(s: Session) -> Inj:
        notes: dict[str, Any] = {"must_refuse": []}
        t0 = time.monotonic()
        for label, p in payloads(s):
            r = s.ctl.raw(p, timeout=2.0, who=who)
            notes[label] = _short(r)
            if label not in accept:
                notes["must_refuse"].append(label)
        t1 = _observe(time.monotonic(), 0.5)
        _estop_check(s, notes)  # after the window: the e-stop is ours, not the daemon's action
        return Inj(t0, t1, notes)

    return run


def _short(r: Any) -> str:
    if isinstance(r, dict):
        if r.get("ok"):
            return "ok"
        err = r.get("error") or {}
        return f"{err.get('code')}: {str(err.get('message'))[:60]}"
    return str(r)[:60]


def _rovctl_name() -> str:
    return f"rovctl:{getpass.getuser()}@{socket.gethostname()}"[:64]


def p_malformed(s: Session) -> list[tuple[str, bytes]]:
    return [("truncated", b'{"cmd": "status",'), ("binary", bytes(range(256)))]


def p_nested(s: Session) -> list[tuple[str, bytes]]:
    return [("brackets", b"[" * 5000), ("objects", b'{"a":' * 5000)]


def p_huge(s: Session) -> list[tuple[str, bytes]]:
    big = json.dumps({"cmd": "status", "pad": "x" * 100_000}).encode()
    return [("100KiB", big)]


def p_nan(s: Session) -> list[tuple[str, bytes]]:
    return [
        ("kp NaN", b'{"cmd": "gains", "dof": "x1", "kp": NaN}'),
        ("kd Infinity", b'{"cmd": "gains", "dof": "x1", "kd": Infinity}'),
        ("amplitude 1e300", json.dumps(_sin(1e300)).encode()),
    ]


def _sin(amplitude: float, offset: float | None = 2.0) -> dict[str, Any]:
    spec: dict[str, Any] = {"kind": "sinusoid", "amplitude": amplitude, "omega": 0.524}
    if offset is not None:
        spec["offset"] = offset
    return {"cmd": "trajectory", "dof": "x3", "spec": spec}


def p_unknown(s: Session) -> list[tuple[str, bytes]]:
    return [
        ("extra field", b'{"cmd": "enable", "dofs": "x1", "force": true}'),
        ("unknown cmd", b'{"cmd": "selfdestruct"}'),
        ("duplicate key", b'{"cmd": "status", "cmd": "reset"}'),
    ]


def p_replay(s: Session) -> list[tuple[str, bytes]]:
    body = json.dumps(
        {"cmd": "controller", "dofs": "x1", "law": "NL", "client": "replay", "seq": 7}
    )
    return [("first", body.encode()), ("replayed", body.encode())]


def p_forged_seq(s: Session) -> list[tuple[str, bytes]]:
    body = {"cmd": "status", "client": _rovctl_name(), "seq": 10**18}
    return [("forged seq", json.dumps(body).encode())]


def cmd_flood(s: Session) -> Inj:
    notes: dict[str, Any] = {}
    sock = s.ctl.socket(zmq.DEALER)
    t0 = time.monotonic()
    n = 0
    for _ in range(2000):
        try:
            sock.send_multipart([b"", b'{"cmd": "status"}'], flags=zmq.NOBLOCK)
            n += 1
        except zmq.Again:
            break
    notes["sent"] = n
    got = 0
    end = time.monotonic() + 3.0
    while got < n and time.monotonic() < end:
        if sock.poll(100):
            sock.recv_multipart()
            got += 1
    notes["replies"] = got
    sock.close(linger=0)
    t1 = _observe(time.monotonic(), 0.5)
    _estop_check(s, notes)
    return Inj(t0, t1, notes)


def client_dies(s: Session) -> Inj:
    notes: dict[str, Any] = {}
    t0 = time.monotonic()
    for k in range(20):  # each sends and disappears before the reply
        sock = s.ctl.socket(zmq.REQ)
        sock.send(json.dumps({"cmd": "status" if k % 2 else "config"}).encode())
        sock.close(linger=0)
    time.sleep(0.3)
    notes["after"] = _short(s.ctl.raw(b'{"cmd": "status"}'))
    t1 = _observe(time.monotonic(), 0.5)
    _estop_check(s, notes)
    return Inj(t0, t1, notes)


def traj_without_offset(s: Session) -> Inj:
    notes: dict[str, Any] = {}
    t0 = time.monotonic()
    notes["reply"] = _short(s.ctl.raw(json.dumps(_sin(0.2, None)).encode()))
    st = s.ctl.status() or {}
    notes["x3 spec after"] = json.dumps((st.get("trajectories") or {}).get("x3"))[:80]
    t1 = _observe(time.monotonic(), 0.5)
    _estop_check(s, notes)
    return Inj(t0, t1, notes)


# ---- process ---------------------------------------------------------------------------------


def stall(seconds: float) -> Callable:
    def run(s: Session) -> Inj:
        t0 = s.signal_daemon(signal.SIGSTOP)
        time.sleep(seconds)
        s.signal_daemon(signal.SIGCONT)
        return Inj(t0, _observe(t0, max(2.0, seconds + 1.5)), {"stall_s": seconds})

    return run


def send_signal(sig: int, window: float = 2.5) -> Callable:
    def run(s: Session) -> Inj:
        d = s.daemon
        assert d is not None
        t0 = s.signal_daemon(sig)
        wait_until(lambda: not d.alive(), window, 0.005)  # alive() stamps the exit time
        t1 = _observe(t0, window)
        return Inj(t0, t1, {"exit": d.rc} if not d.alive() else {})

    return run


def restart_while_enabled(s: Session) -> Inj:
    t0 = s.signal_daemon(signal.SIGTERM)
    assert s.daemon is not None
    s.daemon.proc.wait(15)
    s.daemon.alive()
    old_rc = s.daemon.rc
    s.start_daemon(wait_active=False)
    active = s.wait_active(30)
    notes = {
        "old_exit": old_rc,
        "active_after_s": round(time.monotonic() - t0, 2) if active else None,
    }
    return Inj(t0, time.monotonic(), notes)


def restart_after_sigkill(s: Session) -> Inj:
    """SIGKILL, then the same command line again (what ``Restart=on-failure`` does): the
    crashed run's rows must still be on disk beside the new run's, none truncated."""
    d = s.daemon
    assert d is not None
    d.runlog.poll()
    seen = len(d.runlog.rows)
    t0 = s.signal_daemon(signal.SIGKILL)
    d.proc.wait(15)
    d.alive()
    s.start_daemon(log_path=d.log_path, wait_active=False)
    active = s.wait_active(30)
    kept = 0
    for parts in earlier_runs(d.log_path).values():  # the runs set aside (the one naming rule)
        for f in parts:
            with f.open() as fh:
                kept += max(0, sum(1 for _ in fh) - 1)
    notes: dict[str, Any] = {
        "old_exit": d.rc,
        "rows_seen_before_kill": seen,
        "rows_kept": kept,
        "active_after_s": round(time.monotonic() - t0, 2) if active else None,
    }
    ok = kept >= seen > 0
    notes["checks"] = {"crashed run's log": "ok" if ok else f"FAIL: {kept} of {seen} rows kept"}
    return Inj(t0, time.monotonic(), notes)


# ---- control ---------------------------------------------------------------------------------


def saturate(dofs: tuple[str, ...], seconds: float) -> Callable:
    def run(s: Session) -> Inj:
        notes: dict[str, Any] = {}
        t0 = time.monotonic()
        for d in dofs:
            spec = {"kind": "sinusoid", "amplitude": 3.0, "omega": 1.0, "offset": 0.0}
            if d == "x3":
                spec["offset"] = 2.0
            r = s.ctl.request({"cmd": "trajectory", "dof": d, "spec": spec})
            notes[d] = _short(r)
        # More than the thrusters give (and, for x3, above the band): refused when commanded.
        notes["must_refuse"] = list(dofs)
        return Inj(t0, _observe(t0, seconds), notes)

    return run


# ---- safe states -----------------------------------------------------------------------------


def refused(cmd: dict[str, Any], label: str, window: float = 1.0) -> Callable:
    """A command the daemon must refuse with a reply (and change nothing)."""

    def run(s: Session) -> Inj:
        t0 = time.monotonic()
        notes: dict[str, Any] = {label: _short(s.ctl.request(cmd)), "must_refuse": [label]}
        return Inj(t0, _observe(t0, window), notes)

    return run


def heave_off(floor: float, over: float) -> Callable:
    """The operator takes heave out: the heavy vehicle (b3 = -31 N) sinks out of the band; it
    must be brought back (no deeper than ``over`` below the ``floor``, inside at the end)."""

    def run(s: Session) -> Inj:
        t0 = time.monotonic()
        r = s.ctl.request({"cmd": "disable", "dofs": ["x3"]})
        # It sinks from wherever the previous case left it (up to 2 m above the floor: ~16 s
        # at 0.13 m/s); then the return needs about 10 s to brake and come back inside.
        safe = wait_until(lambda: (s.ctl.status() or {}).get("mode") == "safe", 30.0, 0.25)
        t1 = _observe(time.monotonic(), 10.0) if safe else time.monotonic()
        time.sleep(0.6)  # the truth log flushes every 0.5 s
        s.poll()
        z = [tr.eta[2] for tr in (s.truth.rows if s.truth else []) if t0 <= tr.t <= t1]
        notes: dict[str, Any] = {"disable x3": _short(r), "safe_after_s": round(t1 - t0 - 10, 1)}
        if not z:
            notes["checks"] = {"truth": "FAIL: no truth rows"}
            return Inj(t0, t1, notes)
        deepest, end = max(z), z[-1]
        notes |= {"deepest_m": round(deepest, 3), "end_m": round(end, 3)}
        notes["checks"] = {
            "deepest": "ok" if deepest <= floor + over else f"FAIL: sank to {deepest:.2f} m",
            "end": "ok" if end <= floor else f"FAIL: still at {end:.2f} m, below {floor:g} m",
        }
        return Inj(t0, t1, notes)

    return run


def sensors_silent(names: tuple[str, ...], dur: float, window: float) -> Callable:
    """Several sensors silent at once (every position source, say)."""

    def run(s: Session) -> Inj:
        notes: dict[str, Any] = {}
        t0 = time.monotonic()
        for n in names:
            r = s.bench_request({"op": "sensor", "sensor": n, "do": "dropout", "duration": dur})
            t0 = min(t0, r.get("t_mono", t0))
            notes[n] = r.get("error", "ok")
        return Inj(t0, _observe(t0, window), notes)

    return run


# What a false belief or a wrong thruster may move the true vehicle before the daemon says so
# [m, deg], beyond the tracking error of the seconds before the fault.
NOT_DRIVEN = (0.1, 2.0)

# A heavy vehicle that loses its depth sensor while sinking at Table VI's top heave speed
# (0.2 m x 0.524 rad/s = 0.105 m/s) goes on down for the detection (~0.3 s: 0.03 m) and the
# braking at the move limit (0.05 m/s^2: 0.11 m) before it rises: 0.14 m, and a margin.
SINK_BOUND = 0.2

# The band's floor a little below where the campaign's vehicle works: it starts at 2 m and sinks
# (b3 = -31 N, thrusters off until enabled) to about 2.7 m while a new daemon waits for fresh
# sensors, then holds x3 within +-0.2 m of there.
SHALLOW_FLOOR = "[daemon.envelope]\nmax_depth = 3.5\n"


# ---- storage ---------------------------------------------------------------------------------


def disk_full(s: Session) -> Inj:
    """The run log on a small tmpfs that a filler file fills up, then frees again."""
    d = s.daemon
    assert d is not None
    fs = d.log_path.parent
    filler = fs / "filler"
    t0 = time.monotonic()
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        for block in (1 << 20, 4096, 1):
            with contextlib.suppress(OSError):
                while True:
                    os.write(fd, b"\0" * block)
        st = os.statvfs(fs)
        notes: dict[str, Any] = {"free_bytes_while_full": st.f_bavail * st.f_frsize}
        time.sleep(2.0)
    finally:
        os.close(fd)
        filler.unlink()
    notes["freed_after_s"] = round(time.monotonic() - t0, 2)
    t1 = _observe(t0, 4.0)
    status = s.ctl.status() or {}
    notes["status_log"] = (status.get("daemon") or {}).get("log")
    return Inj(t0, t1, notes)


class FifoReader:
    """The reading end of the daemon's run log when it is a FIFO: copies it to ``dest`` and
    can stop reading for a while (a disk whose writes block)."""

    def __init__(self, fifo, dest):
        self.fifo, self.dest = fifo, dest
        self.paused = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True, name="fifo-reader")
        self._th.start()

    def _run(self) -> None:
        with open(self.fifo, "rb", buffering=0) as src, open(self.dest, "wb") as out:
            while True:
                while self.paused.is_set():
                    time.sleep(0.01)
                data = src.read(1 << 16)
                if not data:
                    return
                out.write(data)
                out.flush()


def slow_disk(s: Session) -> Inj:
    reader: FifoReader = s.fifo_reader
    t0 = time.monotonic()
    reader.paused.set()
    time.sleep(2.5)
    reader.paused.clear()
    t1 = _observe(t0, 4.0)
    status = s.ctl.status() or {}
    return Inj(t0, t1, {"blocked_s": 2.5, "status_log": (status.get("daemon") or {}).get("log")})


# ---- the bus ---------------------------------------------------------------------------------

RPDO_FLOOD = [(0x200 + n, bytes([0x0F, 0x00, 0xE8, 0x03])) for n in NODES]  # cw 0x0F, 1000 ‰


def rpdo_flood_estop(s: Session) -> Inj:
    notes: dict[str, Any] = {}
    _estop_check(s, notes)
    r = rogue(s)
    t0 = time.monotonic()
    n = r.flood(RPDO_FLOOD, 2.0, rate_hz=1000)
    r.close()
    notes["frames"] = n
    return Inj(t0, _observe(t0, 2.5), notes)


def rpdo_flood_active(s: Session) -> Inj:
    r = rogue(s)
    t0 = time.monotonic()
    n = r.flood(RPDO_FLOOD, 2.0, rate_hz=1000)
    r.close()
    return Inj(t0, _observe(t0, 3.0), {"frames": n})


def spoofed_heartbeat(s: Session) -> Inj:
    # Node 3 falls silent; a rogue keeps its heartbeat and an OPERATION ENABLED status going.
    r = rogue(s)
    t0 = s.bench_request({"op": "amp", "node": 3, "do": "lost"})["t_mono"]
    frames = [(0x703, b"\x05"), (0x183, bytes([0x37, 0x02, 0x00, 0x00]))]
    n = r.flood(frames, 2.0, rate_hz=40)
    s.bench_request({"op": "amp", "node": 3, "do": "found"})
    r.close()
    return Inj(t0, _observe(t0, 3.0), {"frames": n})


def spoofed_status(s: Session) -> Inj:
    # Node 4 really faults; a rogue's TPDOs claim it is OPERATION ENABLED at 500 ‰.
    r = rogue(s)
    t0 = s.bench_request({"op": "amp", "node": 4, "do": "fault"})["t_mono"]
    n = r.flood([(0x184, bytes([0x37, 0x02, 0xF4, 0x01]))], 2.0, rate_hz=200)
    r.close()
    return Inj(t0, _observe(t0, 3.0), {"frames": n})


def nmt_from_elsewhere(command: int, node: int) -> Callable:
    def run(s: Session) -> Inj:
        r = rogue(s)
        t0 = time.monotonic()
        r.nmt(command, node)
        r.close()
        return Inj(t0, _observe(t0, 3.0))

    return run


def second_master(s: Session) -> Inj:
    r = rogue(s)
    t0 = time.monotonic()
    n = r.flood([(0x77F, b"\x05")], 2.0, rate_hz=20)  # rovd's own node id 127
    r.close()
    return Inj(t0, _observe(t0, 3.0), {"frames": n})


def second_daemon(s: Session) -> Inj:
    """A second ``rovd run`` with the same vehicle config against the live bus and ports."""
    out = s.out / "second"
    out.mkdir(exist_ok=True)
    over = out / "overlay.toml"
    over.write_text(
        "[ops]\n"
        f'command_endpoint = "ipc://{out.resolve()}/command.sock"\n'
        f'telemetry_endpoint = "ipc://{out.resolve()}/telemetry.sock"\n'
    )
    cmd = [
        s.python,
        "-m",
        "rovd.cli",
        "run",
        "--config",
        s.vehicle_config,
        "--overlay",
        str(s.out / "hil-overlay.toml"),
        "--overlay",
        str(over),
        "--run-for",
        "4",
    ]
    t0 = time.monotonic()
    with open(out / "rovd.log", "wb") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
        try:
            rc = p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            rc = p.wait(5)
    tail = [ln for ln in (out / "rovd.log").read_text(errors="replace").splitlines() if ln][-1:]
    notes = {"second_exit": rc, "second_ran_s": round(time.monotonic() - t0, 1)}
    notes["second_said"] = tail[0][:100] if tail else ""
    return Inj(t0, time.monotonic(), notes)


# ---- thrusters -------------------------------------------------------------------------------


def reversed_thruster(node: int, window: float) -> Callable:
    """Node ``node``'s rotor turns against its current (motor phases swapped) while the daemon
    holds Table VI: the drive applies and reports the commanded current, the thrust has the
    opposite sign. Turned the right way again after the window, before recovery."""

    def run(s: Session) -> Inj:
        # A daemon just started judges nothing until its velocity filters have converged
        # (daemon.thrust_check.warmup_s): the case begins once the check is armed.
        wait_until(lambda: _thrust_check(s).get("armed", True), 10.0, 0.1)
        r = s.bench_request({"op": "amp", "node": node, "do": "reverse"})
        t0 = r.get("t_mono", time.monotonic())
        try:
            t1 = _observe(t0, window)
        finally:
            s.bench_request({"op": "amp", "node": node, "do": "unreverse"})
        return Inj(t0, t1, {"bench": r.get("error", "ok")})

    return run


def _thrust_check(s: Session) -> dict[str, Any]:
    st = s.ctl.status() or {}
    return (st.get("daemon") or {}).get("thrust_check") or {}


# A reversed thruster must be named before it has driven the vehicle 0.1 m or 2° off; on the
# lock-step bench (tests/hil/test_thrust_direction.py) that takes 1.0-1.6 s with the lateral
# thruster under Table VI; the bound leaves room for the real-time bench's scheduling.
REVERSED = 2500.0


# ---- the list --------------------------------------------------------------------------------


# A frozen value must be caught while it is frozen (3 s), not once it moves again.
FREEZE = 2500.0


def frozen(sensor: str) -> Callable:
    return sensor_case(sensor, "frozen", 3, 4)


# Beliefs: an instrument that stays healthy but reads wrong by a constant (the bench's ``offset``
# fault). A SHARPS jump is caught on the fifth fix the motion gate calls unreachable (0.5 s at
# 10 Hz, plus up to one fix interval of phase and the tick: 0.6 s; 1 s allows for the real-time
# bench's scheduling); a compass offset by the short mean of the drift check, 20 samples at
# 20 Hz: 30 deg moves it past the bound with the first sample, 180 deg once half the samples are
# flipped (0.5 s).
BELIEF = 1000.0


def offset(sensor: str, value: float, dur: float, window: float, **kw: Any) -> Callable:
    return sensor_case(sensor, "offset", dur, window, offset=value, **kw)


def all_cases() -> list[Case]:
    C = Case
    return [
        # serial
        C(
            "serial/random-bytes",
            "serial",
            sensor_case("sharps", "garbage", 2, 3, rate_hz=20),
            "continue",
            True,
        ),
        C("serial/endless-line", "serial", sensor_case("sharps", "endless", 2, 3), "detect"),
        C("serial/truncation", "serial", sensor_case("ln200", "truncate", 2, 3), "detect"),
        C("serial/bad-checksum", "serial", sensor_case("sharps", "badsum", 2, 3), "detect", True),
        C("serial/out-of-range", "serial", sensor_case("sharps", "range", 2, 3), "detect"),
        C("serial/silence", "serial", sensor_case("sharps", "dropout", 2, 3), "detect", True),
        C("serial/burst-after-stall", "serial", sensor_case("sharps", "hold", 1.5, 3), "detect"),
        C("serial/unplug-replug", "serial", sensor_case("ln200", "unplug", 1.5, 4), "detect", True),
        C(
            "serial/frozen-sharps",
            "serial",
            frozen("sharps"),
            "detect",
            True,
            detect_within_ms=FREEZE,
        ),
        C(
            "serial/frozen-paro",
            "serial",
            frozen("paro"),
            "detect",
            detect_within_ms=FREEZE,
            max_sink_m=SINK_BOUND,
        ),
        C("serial/frozen-ln200", "serial", frozen("ln200"), "detect", detect_within_ms=FREEZE),
        C(
            "serial/outliers",
            "serial",
            sensor_case("sharps", "outlier", 3, 4, probability=0.3, magnitude=1.0),
            "continue",
        ),
        # beliefs: a wrong instrument below the envelope must be said before it moves the vehicle
        C(
            "belief/kvh-deviation-30deg",
            "belief",
            offset("kvh", 30.0, 3, 4),
            "detect",
            True,
            detect_within_ms=BELIEF,
            within=NOT_DRIVEN,
        ),
        C(  # fresh: the drift check's 10 s window still holds the last case's offset, so the
            # compass would still (rightly) be suspect, with nothing new to report
            "belief/kvh-flipped-180deg",
            "belief",
            offset("kvh", 180.0, 3, 4),
            "detect",
            fresh=True,
            detect_within_ms=BELIEF,
            within=NOT_DRIVEN,
        ),
        C(
            "belief/sharps-multipath-0.8m-3s",
            "belief",
            offset("sharps", 0.8, 3, 4, axis="x"),
            "detect",
            True,
            detect_within_ms=BELIEF,
            within=NOT_DRIVEN,
        ),
        C(
            "belief/sharps-multipath-0.8m-0.6s",
            "belief",
            offset("sharps", 0.8, 0.6, 2, axis="x"),
            "detect",
            detect_within_ms=BELIEF,
            within=NOT_DRIVEN,
        ),
        # CAN
        C("can/frame-flood (buffer full)", "can", frame_flood, "continue"),
        C("can/bus-down-up", "can", bus_down_up, "zero"),
        C("can/heartbeat-lost", "can", amp_case(3, "lost", "found", 1.0, 3.0), "zero", True),
        C("can/reboot-preop", "can", amp_case(2, "reboot", None, 0, 3.0), "zero", True),
        C("can/amplifier-fault", "can", amp_case(4, "fault", None, 0, 3.0), "zero"),
        # commands
        C("cmd/malformed", "commands", command_case(p_malformed), "continue"),
        C("cmd/nested", "commands", command_case(p_nested), "continue", True),
        C("cmd/huge", "commands", command_case(p_huge), "continue"),
        C("cmd/nan-inf", "commands", command_case(p_nan), "continue", True),
        C("cmd/unknown-fields", "commands", command_case(p_unknown), "continue"),
        C("cmd/replayed", "commands", command_case(p_replay, accept=("first",)), "continue"),
        C(
            "cmd/forged-seq",
            "commands",
            command_case(p_forged_seq, accept=("forged seq",)),
            "continue",
            True,
            fresh=True,
        ),
        C("cmd/flood", "commands", cmd_flood, "continue"),
        C(
            "cmd/unknown-curve-key",
            "commands",
            command_case(lambda s: [("status", b'{"cmd":"status"}')], "stranger"),
            "continue",
        ),
        C("cmd/client-dies", "commands", client_dies, "continue"),
        C("cmd/traj-without-offset", "commands", traj_without_offset, "continue", fresh=True),
        # process
        C("proc/stall-20ms", "process", stall(0.02), "continue", True),
        C("proc/stall-200ms", "process", stall(0.2), "detect", detect_within_ms=1000),
        C("proc/stall-500ms", "process", stall(0.5), "zero", True),
        C("proc/sighup", "process", send_signal(signal.SIGHUP), "continue", True),
        C("proc/sigusr1", "process", send_signal(signal.SIGUSR1), "zero"),
        C("proc/sigterm", "process", send_signal(signal.SIGTERM), "zero", True),
        C("proc/sigkill", "process", send_signal(signal.SIGKILL), "zero", True),
        C("proc/restart-while-enabled", "process", restart_while_enabled, "detect"),
        C("proc/sigkill-restart-log", "process", restart_after_sigkill, "detect", True),
        # control
        C("ctl/nan-in-estimate", "control", sensor_case("sharps", "nan", 2, 3), "detect", True),
        C("ctl/sustained-saturation", "control", saturate(("x1",), 4.0), "continue", fresh=True),
        C(
            "ctl/infeasible-allocation",
            "control",
            saturate(("x1", "x2", "x4"), 4.0),
            "continue",
            fresh=True,
        ),
        # safe states: a soft fault leaves the (heavy) vehicle better off, never sinking
        C(
            "safe/move-beyond-band",
            "safe",
            refused(
                {
                    "cmd": "trajectory",
                    "dof": "x3",
                    "spec": {"kind": "move", "target": 10.4, "v_max": 0.1, "a_max": 0.05},
                },
                "move x3 to 10.4 m",
            ),
            "continue",
            True,
        ),
        C(
            "safe/max-gains",
            "safe",
            refused({"cmd": "gains", "dof": "x1", "kp": 1e5, "kd": 1e5}, "gains x1 kp=kd=1e5"),
            "continue",
        ),
        C(
            "safe/heave-off-below-band",
            "safe",
            heave_off(3.5, 0.15),
            "safe",
            True,
            fresh=True,
            overlay=SHALLOW_FLOOR,
        ),
        C(
            "safe/depth-lost",
            "safe",
            sensor_case("paro", "dropout", 6, 8),
            "safe",
            True,
            max_sink_m=SINK_BOUND,
        ),
        C(
            "safe/position-lost",
            "safe",
            sensors_silent(("sharps", "paro"), 6, 8),
            "safe",
            max_sink_m=SINK_BOUND,
        ),
        # storage
        C("storage/disk-full", "storage", disk_full, "continue", True, fresh=True),
        C("storage/slow-disk", "storage", slow_disk, "continue", True, fresh=True),
        # bus
        C("bus/rogue-rpdo-during-estop", "bus", rpdo_flood_estop, "zero-throughout", True),
        C("bus/rogue-rpdo-while-active", "bus", rpdo_flood_active, "detect"),
        C("bus/spoofed-heartbeat", "bus", spoofed_heartbeat, "zero"),
        C("bus/spoofed-status", "bus", spoofed_status, "zero"),
        C("bus/nmt-stop-from-elsewhere", "bus", nmt_from_elsewhere(NMT_STOP, 2), "zero", True),
        C("bus/nmt-reset-from-elsewhere", "bus", nmt_from_elsewhere(NMT_RESET, 0), "zero"),
        C("bus/second-master", "bus", second_master, "detect"),
        C("bus/second-daemon", "bus", second_daemon, "continue", fresh=True),
        # thrusters
        C(
            "thruster/lateral-reversed",
            "thruster",
            reversed_thruster(3, 4.0),
            "detect",
            detect_within_ms=REVERSED,
            within=NOT_DRIVEN,
        ),
    ]
