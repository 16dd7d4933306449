"""An operator session against the HIL bench: rov-hil + rovd, driven only through rovctl.

    sudo .venv/bin/python bench/ops_session.py [--out out/ops-session]

Runs inside a private network namespace (``rovd.hil.netns``: CAN over udp_multicast on its own
loopback). The daemon starts with nothing enabled; every change comes from ``rovctl``: enable
all DOFs, switch x1 to ANL, change x1's gains, give x3 a move, read the estimates, e-stop,
reset, re-enable. Then ``rovd report`` turns the run log into norms and plots. Each step prints
the rovctl command, its exit status and its first output line; a transcript is kept in OUT.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rovd.hil import netns  # noqa: E402

PY = sys.executable


def inside(out: Path) -> int:
    os.chdir(ROOT)
    cmd_ep, tel_ep = f"ipc://{out}/cmd.sock", f"ipc://{out}/tel.sock"
    (out / "ops-overlay.toml").write_text(
        f'[ops]\ncommand_endpoint = "{cmd_ep}"\ntelemetry_endpoint = "{tel_ep}"\n'
        "telemetry_decimation = 10\n"
        # As rovd.hil.experiments.trial does: the bench's and rovctl's work must not preempt the
        # loop.
        "[daemon.realtime]\nsched_fifo_priority = 40\nmlockall = true\n"
    )
    overlay = out / "hil-overlay.toml"
    overlay.unlink(missing_ok=True)
    hil_log = open(out / "hil.log", "w")  # noqa: SIM115
    bench = subprocess.Popen(
        [PY, "-m", "rovd.hil.cli", "run", "--config", "config/hil.toml", "--overlay-out",
         str(overlay), "--duration", "200"],
        stdout=hil_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    while not overlay.exists():
        time.sleep(0.05)
    rovd_log = open(out / "rovd.log", "w")  # noqa: SIM115
    daemon = subprocess.Popen(
        [PY, "-m", "rovd.cli", "run", "--config", "config/jhurov.toml", "--overlay",
         str(overlay), "--overlay", str(out / "ops-overlay.toml"), "--log",
         str(out / "run.csv"), "--run-for", "120"],
        stdout=rovd_log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    transcript = open(out / "transcript.txt", "w")  # noqa: SIM115

    def ctl(*args: str, expect: int = 0) -> str:
        r = subprocess.run(
            [PY, "-m", "rovd.cli.rovctl", "--endpoint", cmd_ep, "--telemetry", tel_ep, *args],
            capture_output=True,
            text=True,
        )
        first = (r.stdout or r.stderr).strip().splitlines()[:1]
        line = f"$ rovctl {' '.join(args)}  -> exit {r.returncode}: {first[0] if first else ''}"
        print(line, flush=True)
        transcript.write(line + "\n" + r.stdout + r.stderr + "\n")
        if r.returncode != expect:
            raise SystemExit(f"unexpected exit {r.returncode} (expected {expect})")
        return r.stdout

    try:
        while not (out / "cmd.sock").exists():
            time.sleep(0.05)
        time.sleep(3.0)  # sensors fresh
        ctl("status")
        ctl("enable")
        time.sleep(10.0)
        ctl("controller", "x1", "ANL")
        ctl("gains", "x1", "--kp", "550", "--kd", "220")  # inside x1's stability region
        ctl("traj", "x3", "move", "2.3", "--v-max", "0.05", "--a-max", "0.02")
        ctl("gains", "x2", "--kp", "-1", expect=1)  # refused, changes nothing
        ctl("controller", "x9", "PD", expect=1)
        time.sleep(20.0)
        ctl("params", "--dof", "x1")
        ctl("watch", "--count", "1")
        ctl("estop", "session test")
        ctl("enable", expect=1)  # latched
        ctl("reset")
        ctl("enable")
        time.sleep(5.0)
        ctl("--json", "status")
    finally:
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(30)
        bench.send_signal(signal.SIGTERM)
        bench.wait(30)
    r = subprocess.run(
        [PY, "-m", "rovd.cli", "report", str(out / "run.csv"), "--out", str(out / "report")],
        capture_output=True,
        text=True,
    )
    print(r.stdout + r.stderr)
    transcript.write(r.stdout + r.stderr)
    return daemon.returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/ops-session")
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if a.inside:
        return inside(out)
    ok, why = netns.available()
    if not ok:
        print(f"ops_session: {why}", file=sys.stderr)
        return 2
    return subprocess.call(netns.wrap([PY, __file__, "--inside", "--out", str(out)]))


if __name__ == "__main__":
    sys.exit(main())
