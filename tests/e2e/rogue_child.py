"""Inside a private network namespace: bench + rovd, e-stop, then a rogue RPDO flood.

Run by ``test_rogue_e2e.py`` as ``python tests/e2e/rogue_child.py OUT`` under ``rovd.hil.netns``;
writes ``OUT/result.json``: the largest current the emulated amplifiers applied during each
flood, the daemon's status after it, exit codes.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from rovd.hil.experiments.trial import Trial, _hold_overlay
from rovd.hil.metrics import read_csv

PY = sys.executable
CHANNEL = "239.74.163.2"  # config/hil.toml


def rovctl(out: Path, *args: str) -> dict:
    p = subprocess.run(
        [PY, "-m", "rovd.cli.rovctl", "--endpoint", f"ipc://{out}/command.sock", "--json", *args],
        capture_output=True,
        text=True,
        timeout=10,
    )
    try:
        return json.loads(p.stdout)
    except json.JSONDecodeError:
        return {"rc": p.returncode, "out": p.stdout, "err": p.stderr}


def flood(*extra: str, duration: float = 2.0) -> tuple[float, float]:
    t0 = time.monotonic()
    subprocess.run(
        [
            PY,
            "-m",
            "rovd.hil.rogue",
            "--interface",
            "udp_multicast",
            "--channel",
            CHANNEL,
            "--duration",
            str(duration),
            "flood",
            *extra,
        ],
        check=True,
        timeout=30,
    )
    return t0, time.monotonic()


def main(out: Path) -> int:
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "trial-overlay.toml").write_text(_hold_overlay(Trial("PD", [], 0.0, out)))
    overlay = out / "hil-overlay.toml"
    res: dict = {}
    with open(out / "hil.log", "w") as hl, open(out / "rovd.log", "w") as rl:
        bench = subprocess.Popen(
            [
                PY,
                "-m",
                "rovd.hil.cli",
                "run",
                "--overlay-out",
                str(overlay),
                "--truth-log",
                str(out / "truth.csv"),
                "--duration",
                "90",
            ],
            stdout=hl,
            stderr=subprocess.STDOUT,
        )
        rovd = None
        try:
            end = time.monotonic() + 20
            while not overlay.exists() and time.monotonic() < end:
                time.sleep(0.05)
            rovd = subprocess.Popen(
                [
                    PY,
                    "-m",
                    "rovd.cli",
                    "run",
                    "--config",
                    "config/jhurov.toml",
                    "--overlay",
                    str(overlay),
                    "--overlay",
                    str(out / "trial-overlay.toml"),
                    "--log",
                    str(out / "run.csv"),
                    "--run-for",
                    "60",
                    "--enable",
                    "x1,x2,x3,x4",
                    "--controller",
                    "PD",
                ],
                stdout=rl,
                stderr=subprocess.STDOUT,
            )
            end = time.monotonic() + 30
            st: dict = {}
            while time.monotonic() < end:
                st = rovctl(out, "status")
                if st.get("state", st).get("mode") == "active":
                    break
                time.sleep(0.2)
            res["before"] = st
            time.sleep(1.0)
            res["estop"] = rovctl(out, "estop", "e2e")
            time.sleep(0.3)
            res["floods"] = [flood(), flood("--walk")]
            time.sleep(0.3)
            res["after"] = rovctl(out, "status")
        finally:
            if rovd is not None:
                rovd.send_signal(signal.SIGTERM)
                res["rovd_rc"] = rovd.wait(20)
            time.sleep(0.2)
            bench.send_signal(signal.SIGTERM)
            res["bench_rc"] = bench.wait(20)
    truth = read_csv(out / "truth.csv")
    worst = []
    for t0, t1 in res["floods"]:
        during = (truth["t_mono"] >= t0) & (truth["t_mono"] <= t1 + 0.2)
        worst.append(
            {
                "rows": int(during.sum()),
                "max_abs_current": max(float(abs(truth[f"i{j}"][during]).max()) for j in range(5)),
            }
        )
    res["during_flood"] = worst
    (out / "result.json").write_text(json.dumps(res, indent=2, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
