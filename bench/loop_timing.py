"""Control-loop timing of ``rovd run`` beside the bench (issue 5, item 5).

For each loop rate (100, 250, 500 Hz) and load (idle; two CPU-hog processes) one trial runs the
daemon against ``rov-hil`` (two processes, CAN over udp_multicast in a private network
namespace, sensors over ptys, Table VI trajectories on x1-x4, NL) and reads the daemon's
per-tick run log: lateness of each wake-up against its absolute deadline, overruns (ticks that
woke more than one period late or skipped grid points), compute per tick (wake-up to the last
CAN frame sent), the age of the newest sensor sample when its effect left on CAN, and the CPU
share of daemon and bench. Baseline in the same invocation: a plain ``await
asyncio.sleep(period)`` loop under the same load, with its drift against the absolute grid.

Run (as root): ``.venv/bin/python bench/loop_timing.py`` (``--seconds 10`` for a short run).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from rovd.hil import netns
from rovd.hil.experiments.trial import Trial, run_trial
from rovd.hil.metrics import read_csv

from rovd.runtime.clock import SleepClock

ROOT = Path(__file__).resolve().parents[1]
HOG = "while True: pass"


def pct(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else float("nan")


def daemon_stats(res: dict, rate: float, skip_s: float) -> dict:
    run = read_csv(Path(res["out"]) / "run.csv")
    t = run["t"]
    keep = t >= t[0] + skip_s  # leave out start-up and the enable tick
    lat = run["lateness_us"][keep]
    comp = run["compute_us"][keep]
    age = run["sample_age_ms"][keep]
    age = age[np.isfinite(age)]
    send = run["send_us"][keep]
    missed = run["missed"][keep]
    period_us = 1e6 / rate
    return {
        "ticks": int(keep.sum()),
        "lateness_us": {
            "p50": pct(lat, 50),
            "p99": pct(lat, 99),
            "p99.9": pct(lat, 99.9),
            "max": float(lat.max()),
        },
        "overruns": int(np.sum((lat > period_us) | (missed > 0))),
        "missed_ticks": int(missed.sum()),
        "compute_us": {"p50": pct(comp, 50), "p99": pct(comp, 99), "max": float(comp.max())},
        "compute_without_can_send_us": {"p50": pct(comp - send, 50), "p99": pct(comp - send, 99)},
        "can_send_us": {"p50": pct(send, 50), "p99": pct(send, 99)},
        "sample_age_ms": {"p50": pct(age, 50), "p99": pct(age, 99), "max": float(age.max())},
        "cpu_percent": {k: 100.0 * v / res["wall_s"] for k, v in res["cpu_s"].items()},
        # the loop's steady state (SteadyCpu: after the approach, before the end), no start-up
        "cpu_steady_percent": res.get("cpu_steady_percent", {}),
        "faulted": bool(np.any(run["mode"] == "fault")),
    }


async def sleep_loop(rate: float, seconds: float) -> dict:
    clock = SleepClock(1.0 / rate)
    lat = []
    n = round(seconds * rate)
    for _ in range(n):
        tk = await clock.next_tick()
        lat.append(tk.lateness)
    lat_us = np.array(lat) * 1e6
    achieved = (n - 1) / (lat[-1] - lat[0] + (n - 1) / rate)
    return {
        "lateness_us": {"p50": pct(lat_us, 50), "p99": pct(lat_us, 99), "max": float(lat_us.max())},
        "drift_after_run_ms": float(lat_us[-1] / 1e3),
        "rate_error_percent": 100.0 * (achieved - rate) / rate,
    }


def hogs(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(n)]


HEADER = (
    "| rate | load | lateness p50 / p99 / p99.9 / max [µs] | overruns | compute p50 / p99 [µs] "
    "| of which CAN send p50 / p99 [µs] | sample age p50 / max [ms] | CPU daemon / bench "
    "| sleep loop: lateness p50, drift, rate error |"
)


def markdown(results: list[dict]) -> str:
    lines = [HEADER, "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lat, comp, age = r["lateness_us"], r["compute_us"], r["sample_age_ms"]
        send, cpu, b = r["can_send_us"], r["cpu_percent"], r["baseline_sleep_loop"]
        cells = [
            f"{r['rate_hz']:.0f} Hz",
            r["load"],
            f"{lat['p50']:.0f} / {lat['p99']:.0f} / {lat['p99.9']:.0f} / {lat['max']:.0f}",
            f"{r['overruns']} of {r['ticks']}",
            f"{comp['p50']:.0f} / {comp['p99']:.0f}",
            f"{send['p50']:.0f} / {send['p99']:.0f}",
            f"{age['p50']:.1f} / {age['max']:.1f}",
            f"{cpu['rovd']:.0f} % / {cpu['bench']:.0f} %",
            f"{b['lateness_us']['p50']:.0f} µs, {b['drift_after_run_ms']:.0f} ms, "
            f"{b['rate_error_percent']:+.2f} %",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", default="100,250,500")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "loop_timing")
    args = ap.parse_args()
    code = netns.reexec_inside("bench.loop_timing", sys.argv[1:])
    if code is not None:
        return code
    results = []
    for rate in [float(r) for r in args.rates.split(",")]:
        for load in ("idle", "2 CPU hogs"):
            procs = hogs(2) if load != "idle" else []
            try:
                time.sleep(0.5)
                trial = Trial(
                    "NL",
                    ["x1", "x2", "x3", "x4"],
                    args.seconds,
                    args.out / f"{int(rate)}hz-{'idle' if load == 'idle' else 'hog'}",
                    rate_hz=rate,
                )
                res = run_trial(trial, approach_s=5.0)
                stats = daemon_stats(res, rate, skip_s=5.0)
                stats["baseline_sleep_loop"] = asyncio.run(sleep_loop(rate, args.seconds))
            finally:
                for p in procs:
                    p.kill()
                    p.wait()
            row = {"rate_hz": rate, "load": load, **stats}
            results.append(row)
            print(json.dumps(row), flush=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print()
    print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
