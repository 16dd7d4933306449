"""Cost per control tick of the thrust-direction check, beside the allocation's in the same run.

``ThrustCheck.update`` (``rovd.control.thrust_check``) runs once per tick after the setpoints
went (the ``supervise`` stage); the baseline is ``Allocator.allocate``, which every tick runs
too. Both are fed a Table VI-like vehicle (a sinusoidal wrench, the JHUROV's five thrusters);
µs per call p50/p99 over ``--ticks`` calls, and the ratio of the medians.

Run: ``.venv/bin/python bench/thrust_check_speed.py`` (``--json`` for machine-readable output).
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from rovd import DOFS
from rovd.config import load_config
from rovd.config.locate import VEHICLE
from rovd.control.allocation import Allocator
from rovd.control.thrust_check import ThrustCheck
from rovd.estimation.estimator import accel_bounds


def _quantiles(ns: list[int]) -> dict[str, float]:
    a = np.sort(np.asarray(ns)) / 1e3
    return {"p50_us": float(a[len(a) // 2]), "p99_us": float(a[int(0.99 * (len(a) - 1))])}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", help=f"vehicle config ({VEHICLE.help})")
    p.add_argument("--ticks", type=int, default=20000)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    cfg = load_config(a.config)
    alloc = Allocator(cfg.thrusters)
    amax = accel_bounds(cfg)
    check = ThrustCheck(
        alloc.b.tolist(),
        alloc.names,
        [cfg.vehicle.model[d].psi for d in DOFS],
        [amax[d] for d in DOFS],
    )
    ns = time.perf_counter_ns
    t_alloc, t_check = [], []
    sigma = [0.011, 0.011, 0.014, 0.0017]
    for k in range(a.ticks):
        t = k * 0.01
        tau = np.array([20.0, 15.0, -31.0, 3.0]) * np.sin(0.39 * t + np.arange(4))
        v = [0.1 * math.cos(0.39 * t + i) for i in range(4)]
        t0 = ns()
        res = alloc.allocate(tau)
        t1 = ns()
        check.update(t, v, [True] * 4, res.forces.tolist(), sigma)
        t2 = ns()
        t_alloc.append(t1 - t0)
        t_check.append(t2 - t1)
    out = {
        "ticks": a.ticks,
        "allocate": _quantiles(t_alloc),
        "thrust_check": _quantiles(t_check),
    }
    out["ratio_p50"] = out["thrust_check"]["p50_us"] / out["allocate"]["p50_us"]
    if a.json:
        print(json.dumps(out, indent=2))
        return
    for name in ("allocate", "thrust_check"):
        q = out[name]
        print(f"{name:13s} p50 {q['p50_us']:6.1f} µs  p99 {q['p99_us']:6.1f} µs")
    print(f"thrust_check / allocate (p50): {out['ratio_p50']:.2f}")


if __name__ == "__main__":
    main()
