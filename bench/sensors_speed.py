"""Benchmark: frames decoded per second per driver, and the estimator's cost per control tick.

    .venv/bin/python bench/sensors_speed.py [--frames N] [--ticks N] [--json]

Decoding is timed two ways: one ``feed`` call per frame (what a driver sees at Table V rates,
one read per sentence) and 4 KiB reads (a backlog after a stall). The estimator is timed at the
100 Hz control rate with new measurements arriving at Table V rates (SHARPS 10 Hz, Paro 8 Hz,
KVH and LN-200 20 Hz), each tick = ``Estimator.update(latest, now)``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rovd.drivers.kvh import KvhDriver, encode_attitude, encode_hdt
from rovd.drivers.ln200 import Ln200Driver, encode_frame
from rovd.drivers.measurement import Measurement
from rovd.drivers.paro import ParoDriver, encode_reply
from rovd.drivers.sharps import SharpsDriver, encode_psimssb

from rovd.estimation import Estimator


def _streams(n: int) -> dict[str, tuple[type, list[bytes]]]:
    return {
        "sharps": (
            SharpsDriver,
            [encode_psimssb(0.5 * math.cos(k), 0.2 * math.sin(k), 5.0 + k % 7) for k in range(n)],
        ),
        "paro": (ParoDriver, [encode_reply(101_325.0 + 50_000.0 + k % 997) for k in range(n)]),
        "kvh": (
            KvhDriver,
            [
                encode_hdt(k * 0.01) if k % 2 else encode_attitude(0.01, -0.02, k * 0.01)
                for k in range(n)
            ],
        ),
        "ln200": (Ln200Driver, [encode_frame((0.0, 0.0, 1e-4), seq=k) for k in range(n)]),
    }


def bench_decode(n: int) -> dict[str, dict[str, float]]:
    out = {}
    for name, (cls, frames) in _streams(n).items():
        d = cls("loop://")
        t0 = time.perf_counter()
        for i, f in enumerate(frames):
            d.feed(f, float(i))
        per_frame = n / (time.perf_counter() - t0)
        assert d.health.accepted == n, (name, d.health)
        blob = b"".join(frames)
        d = cls("loop://")
        t0 = time.perf_counter()
        for i in range(0, len(blob), 4096):
            d.feed(blob[i : i + 4096], float(i))
        bulk = n / (time.perf_counter() - t0)
        assert d.health.accepted == n, (name, d.health)
        out[name] = {
            "frame_bytes": len(blob) / n,
            "frames_per_s_one_read_per_frame": per_frame,
            "frames_per_s_4k_reads": bulk,
        }
    return out


def bench_estimator(ticks: int) -> dict[str, float]:
    est = Estimator()
    drv = {
        "sharps": SharpsDriver("loop://"),
        "paro": ParoDriver("loop://"),
        "kvh": KvhDriver("loop://"),
        "ln200": Ln200Driver("loop://"),
    }
    latest: dict[str, Measurement | None] = dict.fromkeys(drv)
    times = []
    seq = 0
    for k in range(ticks):
        t = k / 100.0
        x1 = 0.5 * math.cos(0.3925 * t)
        if k % 10 == 0:
            latest["sharps"] = drv["sharps"].feed(encode_psimssb(x1, x1 / 2, 5.0), t)[-1]
        if k == 0 or (k * 8) // 100 != ((k - 1) * 8) // 100:
            p = 101_325.0 + 998.0 * 9.80665 * (5.0 + 0.2 * math.cos(0.524 * t))
            drv["paro"].feed(encode_reply(p), t)
        if k % 5 == 0:
            seq += 1
            latest["kvh"] = drv["kvh"].feed(encode_hdt(0.3 * math.cos(0.3925 * t)), t)[-1]
            latest["ln200"] = drv["ln200"].feed(encode_frame((0, 0, 1e-4), seq=seq), t)[-1]
        latest["paro"] = drv["paro"].latest  # the first reply waits for confirmation (rate gate)
        t0 = time.perf_counter_ns()
        est.update(latest, t)
        times.append(time.perf_counter_ns() - t0)
    us = sorted(x / 1000.0 for x in times[ticks // 10 :])  # after start-up
    return {
        "ticks": len(us),
        "mean_us": statistics.fmean(us),
        "p50_us": us[len(us) // 2],
        "p99_us": us[int(len(us) * 0.99)],
        "max_us": us[-1],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=50_000, help="frames per driver")
    ap.add_argument("--ticks", type=int, default=60_000, help="estimator ticks (100 Hz)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    result = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "decode": bench_decode(args.frames),
        "estimator": bench_estimator(args.ticks),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"Python {result['python']} on {result['machine']}")
    print(
        f"{'driver':8} {'bytes/frame':>11} {'frames/s (1 read/frame)':>24} {'frames/s (4 KiB)':>17}"
    )
    for name, r in result["decode"].items():
        print(
            f"{name:8} {r['frame_bytes']:11.1f} {r['frames_per_s_one_read_per_frame']:24,.0f}"
            f" {r['frames_per_s_4k_reads']:17,.0f}"
        )
    e = result["estimator"]
    print(
        f"estimator per 100 Hz tick ({e['ticks']} ticks): mean {e['mean_us']:.1f} us, "
        f"p50 {e['p50_us']:.1f} us, p99 {e['p99_us']:.1f} us, max {e['max_us']:.1f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
