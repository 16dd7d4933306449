"""The bench and the daemon as two processes on the kernel's vcan0 (inside ``.ci/vm.py``).

The cases of ``tests/e2e/test_bench_e2e.py`` (NL tracking, an amplifier lost) on
``interface = "socketcan"``, in ONE session (start-up costs ~30 s of emulated CPU): the daemon
tracks Table VI x1, then node 3 falls off the bus. ``candump -L`` captures every frame; the
capture is decoded with the project's DBC and must show the RPDOs, TPDOs and heartbeats at the
rates the configuration asks for.

Rates are the VM's: every period and timeout that counts in control ticks is the host's times
``K = 100 Hz / 10 Hz`` (``.ci/vcan-vm.toml``), the bench's grid and its drives' timer
resolution too (:data:`BENCH_RATE_HZ`, :data:`DRIVE_TICK_S`).

Each trial's folder must be on the guest's tmpfs (pytest's default ``tmp_path``), not on the 9p
work share: the daemon's command and telemetry sockets are unix sockets, which 9p cannot hold.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import threading
import time
from collections import Counter
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from rovd.drivers.can import cia402_od as od
from rovd.hil.experiments.trial import Trial, run_trial
from rovd.hil.metrics import read_csv, tracking_norms

from rovd.config import read_toml

from .rates import BENCH_RATE_HZ, DRIVE_TICK_S, HIL, ROOT, VM, VM_OVERLAY, K

DBC = ROOT / "config" / "jhurov.dbc"
"""The project's description of the CAN frames (the one place its path is written here)."""
CAN = VM.thrusters.can
LOOP_HZ = VM.control.rate_hz

# The session: after the loop starts, the bumpless approach (APPROACH_S), x1 tracked for
# TRACK_S, then node 3 falls silent and the daemon runs on for POST_S. The cut is timed from the
# daemon's own start (its log), not from the bench's clock: the daemon's start-up takes 30-80 s
# here, depending on how much of the host the VM gets.
APPROACH_S = 15.0
TRACK_S = 25.0
POST_S = 5.0
MIN_TRACKED_S = 20.0
SILENT = 3
"""The node that falls off the bus."""
SILENT_IDS = [
    base + SILENT for base in (od.HEARTBEAT_BASE, od.TPDO1_BASE, od.SDO_TX_BASE, od.EMCY_BASE)
]

# A stall of the bench's process (the drives' thread records it) longer than this could make
# the daemon's faults right: the fastest sensor (20 Hz) is stale 0.25 s after its last frame, so
# a 0.2 s silence plus one sample period crosses it. Such a run is void (not failed), reported,
# and run once more; a second void run fails.
_ln200 = VM.sensors.get("ln200")
VOID_STALL_S = _ln200.stale_after_s - 1.0 / HIL["sensors"]["ln200"]["rate_hz"]


def _toml(d: dict, prefix: str = "") -> str:
    """A TOML document from nested tables of numbers, strings and lists (config files only)."""
    scalars = [f"{k} = {json.dumps(v)}" for k, v in d.items() if not isinstance(v, dict)]
    out = ([f"[{prefix}]"] if prefix and scalars else []) + scalars + [""]
    for k, v in d.items():
        if isinstance(v, dict):
            out.append(_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out)


def bench_config(out: Path, iface: str) -> Path:
    """``config/hil.toml`` with the bench on ``iface`` (socketcan) at the VM's rates."""
    cfg = read_toml(ROOT / "config" / "hil.toml")
    cfg["vehicle_config"] = str(ROOT / "config" / cfg["vehicle_config"])
    cfg["rate_hz"] = BENCH_RATE_HZ
    cfg["can"] = {"interface": "socketcan", "channel": iface, "tick_s": DRIVE_TICK_S}
    out.mkdir(parents=True, exist_ok=True)
    path = out / "hil-vcan.toml"
    path.write_text(_toml(cfg))
    return path


class Timeline(threading.Thread):
    """Stamps each new line of the trial's logs with the time it appeared (the daemon's and the
    bench's logs carry none): where the start-up time goes."""

    def __init__(self, files: dict[str, Path]):
        super().__init__(daemon=True)
        self.files = files
        self.t0 = time.monotonic()
        self.lines: list[tuple[float, str, str]] = []
        self.done = threading.Event()

    def run(self) -> None:
        pos = dict.fromkeys(self.files, 0)
        while not self.done.wait(0.2):
            for name, path in self.files.items():
                if not path.exists():
                    continue
                with open(path, errors="replace") as f:
                    f.seek(pos[name])
                    new = f.read()
                cut = new.rfind("\n") + 1
                pos[name] += len(new[:cut].encode())
                t = time.monotonic() - self.t0
                self.lines += [(t, name, ln) for ln in new[:cut].splitlines()]

    def say(self, what: str) -> None:
        """A progress line on the VM's output (a run that hangs shows where)."""
        print(f"vcan session: {time.monotonic() - self.t0:6.1f} s {what}", flush=True)

    def first(self, name: str, pattern: str) -> float | None:
        """When a line of ``name`` matching ``pattern`` first appeared [s]."""
        return next((t for t, n, ln in self.lines if n == name and re.search(pattern, ln)), None)


def silence(iface: str, ids: list[int]) -> None:
    """The kernel drops every frame with one of ``ids`` before anyone receives it (a node
    whose transmitter died: what it sends reaches no one, candump included; it still hears)."""
    match = " ".join(f"sff 0x{i:03X}" for i in ids)
    subprocess.run(["tc", "qdisc", "add", "dev", iface, "clsact"], check=True)
    rule = ["basic", "match", f"canid({match})", "action", "drop"]
    subprocess.run(["tc", "filter", "add", "dev", iface, "egress", *rule], check=True)


def unsilence(iface: str) -> None:
    subprocess.run(["tc", "qdisc", "del", "dev", iface, "clsact"], check=False)


class Cut(threading.Thread):
    """Silences node :data:`SILENT` APPROACH_S + TRACK_S after the daemon's loop started."""

    def __init__(self, timeline: Timeline, iface: str):
        super().__init__(daemon=True)
        self.timeline, self.iface = timeline, iface
        self.at: float | None = None  # [s] on the timeline's clock
        self.stop = threading.Event()

    def run(self) -> None:
        tl = self.timeline
        while (t_ready := tl.first("bench", r"^\{\"ports\"")) is None:
            if self.stop.wait(0.2):
                return
        tl.say(f"bench ready ({t_ready:.1f} s)")
        while (t_loop := tl.first("rovd", r"control loop at")) is None:
            if self.stop.wait(0.2):
                return
        tl.say(f"daemon's loop started ({t_loop:.1f} s)")
        delay = t_loop + APPROACH_S + TRACK_S - (time.monotonic() - self.timeline.t0)
        if not self.stop.wait(max(0.0, delay)):
            silence(self.iface, SILENT_IDS)
            self.at = time.monotonic() - tl.t0
            tl.say(f"node {SILENT} silenced")


def session(out: Path, iface: str) -> dict:
    """Bench + daemon with candump on ``iface``: the result, the frames, the timeline."""
    out.mkdir(parents=True, exist_ok=True)
    log = out / "candump.log"
    timeline = Timeline({"rovd": out / "rovd.log", "bench": out / "hil.log"})
    cut = Cut(timeline, iface)
    with open(log, "w") as f:
        # Line-buffered: a block-buffered candump lost its last ~4 kB (2-3 s) when stopped.
        dump = subprocess.Popen(
            ["stdbuf", "-oL", "candump", "-L", iface], stdout=f, stderr=subprocess.PIPE
        )
    timeline.start()
    cut.start()
    try:
        r = run_trial(
            Trial(
                "NL",
                ["x1"],
                TRACK_S + POST_S,
                out,
                hil_config=str(bench_config(out, iface)),
                extra_rovd=["--overlay", str(VM_OVERLAY)],
                # Bounds on waiting, not timing claims: the bench is stopped when the daemon
                # is done; the daemon's start-up takes 30-80 s here.
                bench_margin_s=300.0,
                bench_start_s=120.0,
                daemon_margin_s=180.0,
            ),
            approach_s=APPROACH_S,
        )
    finally:
        timeline.say("daemon and bench done")
        cut.stop.set()
        cut.join()
        unsilence(iface)
        dump.send_signal(signal.SIGINT)
        dump.wait(10)
        timeline.done.set()
        timeline.join()
        if keep := os.environ.get("ROVD_VCAN_KEEP"):  # a folder on the work share
            shutil.copytree(
                out,
                Path(keep) / out.name,
                ignore=shutil.ignore_patterns("*.sock"),
                dirs_exist_ok=True,
            )
    assert cut.at is not None, "the daemon's loop never ran long enough for the cut"
    r["frames"] = list(can.CanutilsLogReader(log))
    r["timeline"] = timeline
    r["cut_at"] = cut.at
    return r


def _void(r: dict) -> list[float]:
    return [s for s in r["bench"].get("amplifier_stalls_s", []) if s >= VOID_STALL_S]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    """One session; once more if the bench's process stalled (void run, reported)."""
    r = session(tmp_path_factory.mktemp("vcan") / "session", "vcan0")
    _report(r)
    if stalls := _void(r):
        print(f"VOID: the bench stalled {stalls} s (>= {VOID_STALL_S:.2f} s): once more")
        r = session(tmp_path_factory.mktemp("vcan") / "session-again", "vcan0")
        _report(r)
        again = _void(r)
        assert not again, f"the bench stalled in both runs ({stalls}, {again} s): host overloaded"
    return r


def loop_stats(rovd_log: str) -> dict[str, float]:
    """The daemon's own account of its loop (its last ``loop:`` line)."""
    m = re.findall(
        r"loop: (\d+) ticks, (\d+) late, (\d+) missed; worst lateness ([\d.]+) ms "
        r"\(compute ([\d.]+) ms",
        rovd_log,
    )
    ticks, late, missed, worst, compute = m[-1]
    return {
        "ticks": int(ticks),
        "late": int(late),
        "missed": int(missed),
        "worst_ms": float(worst),
        "worst_compute_ms": float(compute),
    }


def _report(r: dict) -> None:
    """What the emulated CPU kept: the numbers the README and the report quote."""
    tl: Timeline = r["timeline"]
    rovd_log = (Path(r["out"]) / "rovd.log").read_text()
    launched = tl.first("bench", r"^\{\"ports\"")
    print(
        json.dumps(
            {
                "K": K,
                "rates_hz": {"loop": LOOP_HZ, "bench": BENCH_RATE_HZ},
                "wall_s": {
                    "bench_ready": launched,
                    "daemon_imports": _since(tl.first("rovd", r"realtime"), launched),
                    "daemon_configured": _since(tl.first("rovd", r"amplifiers ready"), launched),
                    "daemon_loop": _since(tl.first("rovd", r"control loop at"), launched),
                    "daemon_run": r["wall_s"],
                },
                "cpu_s": r["cpu_s"],
                "loop": loop_stats(rovd_log),
                "bench": {k: r["bench"].get(k) for k in ("ticks", "missed")},
                "bench_stalls_s": sorted(r["bench"].get("amplifier_stalls_s", []))[-5:],
                "frames": len(r["frames"]),
                "node_silenced_at_s": _since(r["cut_at"], launched),
            },
            indent=1,
        )
    )


def _since(t: float | None, t0: float | None) -> float | None:
    return None if t is None or t0 is None else round(t - t0, 1)


def decode(frames: list[can.Message]) -> list[tuple[float, str, dict]]:
    """Each captured frame as (capture time, DBC message name, decoded signals); a frame the
    DBC does not describe (SDO, EMCY) as its id in hex."""
    db = cantools.database.load_file(DBC)
    known = {m.frame_id for m in db.messages}
    out = []
    for m in frames:
        if m.arbitration_id in known:
            msg = db.get_message_by_frame_id(m.arbitration_id)
            out.append((m.timestamp, msg.name, msg.decode(bytes(m.data), decode_choices=False)))
        else:
            out.append((m.timestamp, f"0x{m.arbitration_id:03X}", {}))
    return out


def per_second(decoded, t0: float, t1: float) -> dict[str, float]:
    """Frames per second of each message between capture times ``t0`` and ``t1``."""
    n = Counter(name for t, name, _ in decoded if t0 <= t <= t1)
    return {k: v / (t1 - t0) for k, v in n.items()}


def _fault_t(decoded) -> float:
    """Capture time of the silenced node's last frame (status or heartbeat): it fell off the
    bus there (our setpoints to it go on until the daemon notices)."""
    sent = {f"HEARTBEAT_amp{SILENT}", f"TPDO1_amp{SILENT}"}
    return max(t for t, name, _ in decoded if name in sent)


def test_the_emulated_cpu_keeps_the_loop_rate(run):
    stats = loop_stats((Path(run["out"]) / "rovd.log").read_text())
    # Missed ticks are skipped, not replayed: each one is a setpoint that never went out. On
    # the vehicle's CPU none are missed; here at most 2 % (the host may deschedule the VM).
    assert stats["missed"] <= 0.02 * stats["ticks"], stats


def test_nl_tracks_on_socketcan_until_the_amplifier_is_lost(run):
    assert run["rovd_rc"] == 0
    out = Path(run["out"])
    rlog = read_csv(out / "run.csv")
    truth = read_csv(out / "truth.csv")
    modes = list(rlog["mode"])
    # Tracking: only the rows before the fault (the second case below begins there).
    first_fault = modes.index("fault") if "fault" in modes else len(modes)
    before = {k: v[:first_fault] for k, v in rlog.items()}
    norms = tracking_norms(before, truth)
    print(json.dumps(norms))
    assert set(modes[:first_fault]) <= {"off", "active"}, set(modes[:first_fault])
    assert norms["x1"]["seconds"] >= MIN_TRACKED_S, norms
    # Looser than the 100 Hz bound (20 mm) of the host e2e: at 10 Hz the estimate is up to
    # 100 ms old (~20 mm at the 0.2 m/s peak speed of Table VI x1) besides SHARPS' 5 mm noise.
    assert norms["x1"]["x_err"] < 0.04, norms


def test_candump_shows_every_frame_at_its_configured_rate(run):
    frames = run["frames"]
    assert frames, "candump captured nothing"
    decoded = decode(frames)
    # Steady operation: from 5 s after every drive went into operation (the first RPDO with
    # "enable operation" to node 5) to 2 s before the drives were taken out of it (NMT
    # pre-operational) or node 3 fell off, whichever came first.
    enable = od.CW_ENABLE_OPERATION
    t_on = min(t for t, name, s in decoded if name == "RPDO1_amp5" and s["controlword"] == enable)
    pre_op = [t for t, name, s in decoded if name == "NMT" and s["command"] == 0x80 and t > t_on]
    t0, t1 = t_on + 5.0, min([_fault_t(decoded), *pre_op]) - 2.0
    assert t1 - t0 >= 15.0, (t0, t1)
    mid = 0.5 * (t0 + t1)
    print(f"candump -L vcan0: {len(frames)} frames of the session, decoded with {DBC.name}:")
    for name in ("RPDO1_amp1", "TPDO1_amp1", "HEARTBEAT_amp1", "HEARTBEAT_rovd"):
        k = min(
            (k for k, d in enumerate(decoded) if d[1] == name),
            key=lambda k: abs(decoded[k][0] - mid),
        )
        m = frames[k]
        line = f"({m.timestamp:.6f}) vcan0 {m.arbitration_id:03X}#{m.data.hex().upper()}"
        print(f"  {line}  {name} {decoded[k][2]}")
    f = per_second(decoded, t0, t1)
    want = {}
    for n in range(1, 6):
        want[f"RPDO1_amp{n}"] = LOOP_HZ  # one setpoint per control tick
        want[f"TPDO1_amp{n}"] = 1.0 / CAN.status_period  # the event timer the daemon set
        want[f"HEARTBEAT_amp{n}"] = 1.0 / CAN.heartbeat_period
    got = {k: round(f.get(k, 0.0), 2) for k in want}
    print(f"frames/s from {t1 - t0:.0f} s of steady operation: {got}")
    for k, rate in want.items():
        # 5 %: one drive-timer tick (10 ms) in a 500 ms period is 2 %; the rest is the loop's
        # missed ticks (at most 2 %, above) and the window's edges.
        assert abs(got[k] / rate - 1) < 0.05, (k, got[k], rate)
    # Our heartbeat goes out from the loop at the first tick its period has passed: every
    # period, or one tick later.
    p = CAN.master_heartbeat_period
    hb = f.get("HEARTBEAT_rovd", 0.0)
    assert 0.95 / (p + 1.0 / LOOP_HZ) < hb < 1.05 / p, (hb, p)
    # Nothing else on the bus in steady operation.
    assert set(f) <= {*want, "HEARTBEAT_rovd"}, sorted(set(f) - {*want, "HEARTBEAT_rovd"})
    # The setpoints on the wire decode to the currents the daemon logged (per mille of 10 A).
    rlog = read_csv(Path(run["out"]) / "run.csv")
    wire = {s["target_torque"] for _, name, s in decoded if name == "RPDO1_amp1"}
    logged = set(np.round(np.asarray(rlog["i0"]) * 1000 / 10.0).astype(int)) - {0}
    assert logged and logged <= wire, sorted(logged - wire)[:10]


def test_lost_amplifier_on_socketcan_trips_the_failsafe(run):
    out = Path(run["out"])
    log = (out / "rovd.log").read_text()
    pattern = rf"fault: amplifier {SILENT}: (lost \(no heartbeat|status PDOs stopped)"
    assert re.search(pattern, log), log[-2000:]
    assert run["final_truth_currents"] == [0.0] * 5
    rlog = read_csv(out / "run.csv")
    fault = np.flatnonzero(rlog["mode"] == "fault")
    assert fault.size and np.all(np.array([rlog[f"i{j}"] for j in range(5)])[:, fault] == 0.0)
    # On the wire: node 3 falls silent; the daemon notices within 3 heartbeat periods, takes
    # every drive out of operation (NMT pre-operational) and sends no current after that.
    decoded = decode(run["frames"])
    t_lost = _fault_t(decoded)
    # + 3 ticks: the tick that checks, the one that disarms, one of slack.
    bound = t_lost + 3 * CAN.heartbeat_period + 3.0 / LOOP_HZ
    nmt = [t for t, name, s in decoded if name == "NMT" and t > t_lost and s["command"] == 0x80]
    assert nmt and nmt[0] <= bound, (nmt[:1], t_lost, bound)
    late = [s for t, name, s in decoded if name.startswith("RPDO1_") and t > nmt[0]]
    assert all(s["target_torque"] == 0 for s in late), late[:5]
    # Only node 3 went silent: the others' heartbeats go on to the end.
    for n in set(range(1, 6)) - {SILENT}:
        assert any(name == f"HEARTBEAT_amp{n}" for t, name, _ in decoded if t > bound + 2.0), n
