"""The bench and the daemon as two processes on the kernel's vcan0 (inside ``rovd.hil.vm``).

The cases of ``tests/e2e/test_bench_e2e.py`` (NL tracking, an amplifier lost) on
``interface = "socketcan"``, with ``candump`` capturing every frame of the session. Rates are
the VM's (``config/vcan-vm.toml``: 20 Hz control; the bench's grid 20 Hz, the fastest sensor's
rate): under software emulation the daemon's ~0.6 ms tick costs ~10 ms.

Each trial's folder must be on the guest's tmpfs (pytest's default ``tmp_path``), not on the 9p
work share: the daemon's command and telemetry sockets are unix sockets, which 9p cannot hold.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from collections import Counter
from pathlib import Path

import can
import numpy as np
from rovd.drivers.can import cia402_od as od
from rovd.hil.experiment import Trial, run_trial
from rovd.hil.metrics import read_csv

from rovd.config import read_toml

ROOT = Path(__file__).resolve().parents[3]
VM_OVERLAY = ROOT / "config" / "vcan-vm.toml"
BENCH_RATE_HZ = 20.0
CONTROL_RATE_HZ = read_toml(VM_OVERLAY)["control"]["rate_hz"]
HB_PERIOD = read_toml(VM_OVERLAY)["thrusters"]["can"]["heartbeat_period"]


def _toml(d: dict, prefix: str = "") -> str:
    """A TOML document from nested tables of numbers, strings and lists (config files only)."""
    scalars = [f"{k} = {json.dumps(v)}" for k, v in d.items() if not isinstance(v, dict)]
    out = ([f"[{prefix}]"] if prefix and scalars else []) + scalars + [""]
    for k, v in d.items():
        if isinstance(v, dict):
            out.append(_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(out)


def bench_config(out: Path, iface: str) -> Path:
    """``config/hil.toml`` with the bench on ``iface`` (socketcan) at the VM's grid rate."""
    cfg = read_toml(ROOT / "config" / "hil.toml")
    cfg["vehicle_config"] = str(ROOT / "config" / cfg["vehicle_config"])
    cfg["rate_hz"] = BENCH_RATE_HZ
    cfg["can"] = {"interface": "socketcan", "channel": iface}
    out.mkdir(parents=True, exist_ok=True)
    path = out / "hil-vcan.toml"
    path.write_text(_toml(cfg))
    return path


def trial(out: Path, iface: str, duration: float, faults=()) -> tuple[dict, list[can.Message]]:
    """One bench + daemon run with candump on ``iface``; the result and the captured frames."""
    out.mkdir(parents=True, exist_ok=True)
    log = out / "candump.log"
    with open(log, "w") as f:
        dump = subprocess.Popen(["candump", "-L", iface], stdout=f, stderr=subprocess.PIPE)
    try:
        r = run_trial(
            Trial(
                "NL",
                ["x1"],
                duration,
                out,
                list(faults),
                hil_config=str(bench_config(out, iface)),
                extra_rovd=["--overlay", str(VM_OVERLAY)],
                bench_margin_s=120.0,  # the daemon's start-up takes ~45 s here
                bench_start_s=120.0,  # and the bench's ~15 s, more on a busy host
                daemon_margin_s=150.0,
            )
        )
    finally:
        dump.send_signal(signal.SIGINT)
        dump.wait(10)
        if keep := os.environ.get("ROVD_VCAN_KEEP"):  # a folder on the work share
            shutil.copytree(
                out,
                Path(keep) / out.name,
                ignore=shutil.ignore_patterns("*.sock"),
                dirs_exist_ok=True,
            )
    frames = list(can.CanutilsLogReader(log))
    return r, frames


def rates(frames: list[can.Message], t0: float, t1: float) -> Counter:
    """Frames per second of each CAN id between ``t0`` and ``t1`` (capture timestamps)."""
    n = Counter(m.arbitration_id for m in frames if t0 <= m.timestamp <= t1)
    return Counter({k: v / (t1 - t0) for k, v in n.items()})


def test_nl_tracks_on_socketcan_and_candump_sees_the_session(tmp_path, vcan):
    r, frames = trial(tmp_path / "nl", vcan, 30.0)
    print(json.dumps({k: r[k] for k in ("norms", "cpu_s", "wall_s", "rovd_rc")}, indent=1))
    assert r["rovd_rc"] == 0
    assert r["final_truth_currents"] == [0.0] * 5
    run = read_csv(Path(r["out"]) / "run.csv")
    assert "fault" not in set(run["mode"])
    assert r["norms"]["x1"]["seconds"] >= 30.0
    # Looser than the 100 Hz bound (20 mm) of the host e2e: at 20 Hz the estimate is up to
    # 50 ms old and the bench's sensors sit on a 50 ms grid.
    assert r["norms"]["x1"]["x_err"] < 0.04, r["norms"]
    # candump on vcan0 saw the session: our setpoints at the loop rate, the drives' status
    # and heartbeats at the rates the daemon configured, our heartbeat.
    assert frames, "candump captured nothing"
    print(f"candump -L {vcan}: {len(frames)} frames of the session, e.g.:")
    for base, what in (
        (od.RPDO1_BASE, "RPDO1 (controlword, target per mille)"),
        (od.TPDO1_BASE, "TPDO1 (statusword, actual per mille)"),
        (od.HEARTBEAT_BASE, "heartbeat (NMT state)"),
    ):
        m = next(m for m in reversed(frames) if m.arbitration_id == base + 1)
        body = od.PDO_FORMAT.unpack(bytes(m.data)) if base != od.HEARTBEAT_BASE else m.data[0]
        print(
            f"  {m.timestamp:.3f} {vcan} {m.arbitration_id:03X}#{m.data.hex().upper()}  "
            f"{what}: {body}"
        )
    mid = 0.5 * (frames[0].timestamp + frames[-1].timestamp)
    f = rates(frames, mid - 10.0, mid + 10.0)  # 20 s in the middle: running, not starting
    for n in range(1, 6):
        assert abs(f[od.RPDO1_BASE + n] / CONTROL_RATE_HZ - 1) < 0.1, (n, f)
        assert abs(f[od.HEARTBEAT_BASE + n] * HB_PERIOD - 1) < 0.15, (n, f)
        # The drives' status at least about once per control tick: the emulator's 10 ms event
        # timer is not kept under emulation (~19/s measured), the loop's own rate is.
        assert f[od.TPDO1_BASE + n] > 0.8 * CONTROL_RATE_HZ, (n, f)
    assert abs(f[od.HEARTBEAT_BASE + 127] * HB_PERIOD - 1) < 0.15, f
    # The setpoints candump saw decode to the currents the daemon logged.
    rpdo = [m for m in frames if m.arbitration_id == od.RPDO1_BASE + 1]
    targets = np.array([od.PDO_FORMAT.unpack(bytes(m.data))[1] for m in rpdo])
    logged = np.round(np.asarray(run["i0"]) * 1000 / 10.0)  # per mille of the 10 A rating
    assert np.abs(targets).max() > 0
    assert set(np.unique(logged)) <= set(np.unique(targets)) | {0.0}


def test_lost_amplifier_on_socketcan_trips_the_failsafe(tmp_path, vcan):
    # The daemon takes ~20 s to start here (imports, SDO set-up): node 3 drops out after that.
    r, frames = trial(tmp_path / "amp", vcan, 20.0, faults=["amplifier_loss:3@30"])
    print(json.dumps({k: r[k] for k in ("cpu_s", "wall_s", "rovd_rc")}))
    log = (Path(r["out"]) / "rovd.log").read_text()
    assert "fault: amplifier lost: node(s) 3" in log, log[-2000:]
    assert r["final_truth_currents"] == [0.0] * 5
    run = read_csv(Path(r["out"]) / "run.csv")
    fault = np.flatnonzero(run["mode"] == "fault")
    assert fault.size and np.all(np.array([run[f"i{j}"] for j in range(5)])[:, fault] == 0.0)
    # On the wire: node 3's heartbeat stops, and after the fault every setpoint is zero.
    hb3 = [m.timestamp for m in frames if m.arbitration_id == od.HEARTBEAT_BASE + 3]
    last_hb3 = max(hb3)
    later = [m for m in frames if m.timestamp > last_hb3 + 1.0]
    rpdos = [m for m in later if od.RPDO1_BASE < m.arbitration_id <= od.RPDO1_BASE + 5]
    assert rpdos and all(od.PDO_FORMAT.unpack(bytes(m.data))[1] == 0 for m in rpdos)
