"""Cost of the thruster path per control tick, and sustained CAN frame rate (issue 4, item 8).

Measured in this one invocation, against five emulated CiA 402 amplifiers (``rovd.hil.amplifier``)
on python-can's in-process ``virtual`` bus (the emulator's receive thread competes for the GIL,
as the bench's would):

1. allocation alone: τ → forces → currents (``Allocator.allocate``), µs p50/p99;
2. one tick: allocation + encoding + sending the five RPDO1 setpoints (``backend.send``),
   back to back, µs p50/p99;
3. the same tick paced at the control rate (``--rate``, default 100 Hz), µs p50/p99/max;
4. sustained: ``backend.send`` as fast as it goes for ``--seconds``: frames/s.

Run: ``.venv/bin/python bench/thrusters_speed.py`` (``--quick`` for a short smoke run;
``--json`` for machine-readable output).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from rovd.drivers.can import make_backend
from rovd.hil.amplifier import AmplifierEmulator

from rovd.config import load_config
from rovd.control.allocation import Allocator

ROOT = Path(__file__).resolve().parents[1]


def percentiles(samples_ns: list[int]) -> dict[str, float]:
    a = np.asarray(samples_ns, dtype=float) / 1000.0
    return {
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
        "n": len(a),
    }


def taus(n: int, seed: int = 1) -> np.ndarray:
    # A mix of ordinary and saturating wrenches [N, N, N, N m].
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, [80.0, 60.0, 80.0, 30.0], size=(n, 4))


def bench_allocation(alloc: Allocator, n: int) -> dict[str, float]:
    samples = []
    for tau in taus(n):
        t0 = time.perf_counter_ns()
        alloc.allocate(tau)
        samples.append(time.perf_counter_ns() - t0)
    return percentiles(samples)


def bench_tick(alloc: Allocator, backend, n: int, period: float | None) -> dict[str, float]:
    samples = []
    next_t = time.perf_counter()
    for tau in taus(n, seed=2):
        if period is not None:
            next_t += period
            time.sleep(max(0.0, next_t - time.perf_counter()))
        t0 = time.perf_counter_ns()
        backend.send(alloc.allocate(tau).currents.tolist())
        samples.append(time.perf_counter_ns() - t0)
    return percentiles(samples)


def bench_sustained(backend, seconds: float) -> dict[str, float]:
    currents = [1.0, -1.0, 0.5, 0.2, 0.2]
    calls = 0
    t0 = time.perf_counter()
    end = t0 + seconds
    while time.perf_counter() < end:
        backend.send(currents)
        calls += 1
    elapsed = time.perf_counter() - t0
    return {"frames_per_s": 5 * calls / elapsed, "ticks_per_s": calls / elapsed, "s": elapsed}


async def run(args: argparse.Namespace) -> dict[str, object]:
    cfg = load_config(ROOT / "config" / "jhurov.toml").thrusters
    can_cfg = cfg.can.model_copy(update={"interface": "virtual", "channel": "bench-thr"})
    cfg = cfg.model_copy(update={"can": can_cfg})
    alloc = Allocator(cfg)
    emu = AmplifierEmulator([u.node_id for u in cfg.unit], channel="bench-thr")
    emu.start()
    backend = make_backend(cfg)
    n = 2000 if args.quick else 20000
    try:
        await backend.start()
        out = {
            "allocation": bench_allocation(alloc, n),
            "tick_back_to_back": bench_tick(alloc, backend, n, None),
            "tick_paced": bench_tick(alloc, backend, n // 10, 1.0 / args.rate),
            "sustained": bench_sustained(backend, 0.5 if args.quick else args.seconds),
            "errors": dict(backend.errors),
        }
    finally:
        await backend.stop()
        emu.stop()
    out["host"] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "rate_hz": args.rate,
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short smoke run")
    ap.add_argument("--rate", type=float, default=100.0, help="paced tick rate [Hz]")
    ap.add_argument("--seconds", type=float, default=3.0, help="sustained-rate duration [s]")
    ap.add_argument("--json", action="store_true", help="print JSON only")
    args = ap.parse_args()
    out = asyncio.run(run(args))
    if args.json:
        print(json.dumps(out, indent=2))
        return
    for key in ("allocation", "tick_back_to_back", "tick_paced"):
        r = out[key]
        print(
            f"{key:18s} p50 {r['p50_us']:7.1f} µs   p99 {r['p99_us']:7.1f} µs   "
            f"max {r['max_us']:8.1f} µs   (n={r['n']})"
        )
    s = out["sustained"]
    print(f"{'sustained':18s} {s['frames_per_s']:9.0f} frames/s ({s['ticks_per_s']:.0f} ticks/s)")
    print(f"errors {out['errors']}  host {out['host']}")


if __name__ == "__main__":
    main()
