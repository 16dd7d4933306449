"""Benchmark: the control loop's lateness, quiet and under a flood of command requests.

    .venv/bin/python bench/command_flood.py                  # ~1 min; --quick, --json

A 100 Hz loop on the daemon's timerfd clock runs the operations hooks exactly as
``Daemon.step`` does (``before_tick`` -> ``ControlCore.step`` -> ``after_tick`` with telemetry
published every tick), with a fixed state estimate in place of the drivers and no CAN. Phase 1
is quiet; in phase 2 a client in another process sends 10^4 requests over ipc:// (a DEALER
keeping up to 64 in flight: status, gain changes, heartbeats, trajectories (not with
``--mix light``), refused and malformed ones)
and waits for every reply. Reported: tick lateness (wake time - deadline) and the tick's
compute time for both phases, missed ticks, request throughput and round-trip times.

This is a benchmark, not a test: figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rovd.config import load_config  # noqa: E402
from rovd.config.base import deep_merge  # noqa: E402
from rovd.control.allocation import Allocator  # noqa: E402
from rovd.control.core import ControlCore  # noqa: E402
from rovd.ops.operations import Operations  # noqa: E402
from rovd.ops.sdnotify import SdNotifier  # noqa: E402
from rovd.runtime.clock import TimerfdClock  # noqa: E402


class State:
    def __init__(self) -> None:
        self.x = np.zeros(4)
        self.v = np.zeros(4)
        self.valid = np.ones(4, dtype=bool)
        self.x_dot = np.zeros(4)
        self.age = np.zeros(4)


class Target:
    def __init__(self, cfg) -> None:
        self.core = ControlCore(cfg, Allocator(cfg.thrusters))

    def status(self) -> dict:
        return {"mode": self.core.mode.value}


def requests(n: int, mix: str) -> list[bytes]:
    kinds = [
        {"cmd": "status"},
        {"cmd": "heartbeat"},
        {"cmd": "gains", "dof": "x2", "kd": 210.0},
        {"cmd": "gains", "dof": "x2", "kd": 200.0},
        {"cmd": "trajectory", "dof": "x3", "spec": {"kind": "hold", "setpoint": 0.1}},
        {"cmd": "gains", "dof": "x1", "kp": -1.0},  # refused
    ]
    if mix == "light":  # no trajectories: nothing that builds a move (milliseconds each)
        kinds = [k for k in kinds if k["cmd"] != "trajectory"]
    out = []
    for i in range(n):
        if i % 10 == 9:
            out.append(b"{not json")
        else:
            out.append(json.dumps(kinds[i % len(kinds)]).encode())
    return out


def client(endpoint: str, n: int, window: int, mix: str, q: mp.Queue) -> None:
    import zmq

    ctx = zmq.Context()
    s = ctx.socket(zmq.DEALER)
    s.connect(endpoint)
    msgs = requests(n, mix)
    sent_at: dict[int, float] = {}
    rtt, codes = [], {}
    nxt = got = 0
    t0 = time.perf_counter()
    while got < n:
        while nxt < n and nxt - got < window:
            sent_at[nxt] = time.perf_counter()
            s.send_multipart([b"", str(nxt).encode(), msgs[nxt]])
            nxt += 1
        frames = s.recv_multipart()
        # The reply echoes the envelope: [b"", id, reply].
        k = int(frames[1])
        rtt.append(time.perf_counter() - sent_at.pop(k))
        r = json.loads(frames[-1])
        code = "ok" if r["ok"] else r["error"]["code"]
        codes[code] = codes.get(code, 0) + 1
        got += 1
    elapsed = time.perf_counter() - t0
    s.close(linger=0)
    ctx.term()
    q.put({"n": n, "elapsed_s": elapsed, "rtt": rtt, "codes": codes})


def pct(a, qs=(50, 99, 99.9)) -> dict[str, float]:
    a = np.asarray(a) * 1e6
    out = {f"p{q:g}": float(np.percentile(a, q)) for q in qs}
    out["max"] = float(a.max())
    return out


async def run(quiet_s: float, n_req: int, window: int, mix: str) -> dict:
    tmp = tempfile.mkdtemp(prefix="rovd-flood-")
    ep = f"ipc://{tmp}/cmd.sock"
    base = load_config(ROOT / "config" / "jhurov.toml")
    ops_over = {"command_endpoint": ep, "telemetry_endpoint": f"ipc://{tmp}/tel.sock"}
    cfg = type(base).model_validate(deep_merge(base.model_dump(), {"ops": ops_over}))
    target = Target(cfg)
    ops = Operations(target, cfg, notifier=SdNotifier(None))
    await ops.start()
    state = State()
    target.core.enable(["x1", "x2", "x3", "x4"], state, time.monotonic())
    clock = TimerfdClock(1.0 / cfg.control.rate_hz)
    phases: dict[str, dict[str, list]] = {
        p: {"late": [], "compute": [], "missed": []} for p in ("quiet", "flood")
    }
    q: mp.Queue = mp.get_context("spawn").Queue()
    proc = None
    phase = "quiet"
    t_quiet_end = time.monotonic() + quiet_s
    prev = None
    try:
        while True:
            tick = await clock.next_tick()
            t_wake = time.perf_counter()
            ops.before_tick(state, tick.now)
            dt = 0.0 if prev is None else tick.now - prev
            prev = tick.now
            res = target.core.step(tick.now, dt, state)
            compute = time.perf_counter() - t_wake
            ops.after_tick(res, state, tick.lateness, tick.missed, compute, [])
            rec = phases[phase]
            rec["late"].append(tick.lateness)
            rec["compute"].append(time.perf_counter() - t_wake)
            rec["missed"].append(tick.missed)
            if phase == "quiet" and tick.now >= t_quiet_end:
                phase = "flood"
                proc = mp.get_context("spawn").Process(
                    target=client, args=(ep, n_req, window, mix, q)
                )
                proc.start()
            elif phase == "flood" and not q.empty():
                break
    finally:
        clock.close()
        result_client = q.get() if proc is not None else None
        if proc is not None:
            proc.join(10)
        ops.stopping("benchmark over")
        await ops.close()
    out: dict = {"rate_hz": cfg.control.rate_hz, "mix": mix}
    for p, rec in phases.items():
        out[p] = {
            "ticks": len(rec["late"]),
            "lateness_us": pct(rec["late"]),
            "compute_us": pct(rec["compute"]),
            "missed": int(sum(rec["missed"])),
        }
    assert result_client is not None
    out["requests"] = {
        "n": result_client["n"],
        "per_s": result_client["n"] / result_client["elapsed_s"],
        "rtt_us": pct(result_client["rtt"]),
        "replies": result_client["codes"],
        "applied_per_tick_max": cfg.ops.max_requests_per_tick,
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s quiet, 2000 requests")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--window", type=int, default=64, help="requests in flight")
    ap.add_argument(
        "--mix",
        choices=["mixed", "light"],
        default="mixed",
        help="mixed: 1 in 6 valid requests is a trajectory (builds a move)",
    )
    a = ap.parse_args()
    quiet_s, n = (5.0, 2000) if a.quick else (30.0, 10_000)
    r = asyncio.run(run(quiet_s, n, a.window, a.mix))
    if a.json:
        print(json.dumps(r, indent=2))
        return
    print(f"loop {r['rate_hz']:.0f} Hz, {r['mix']} requests; lateness and compute in µs")
    print(f"{'phase':<6} {'ticks':>6} {'late p50':>9} {'p99':>8} {'p99.9':>8} {'max':>9} "
          f"{'compute p50':>12} {'p99':>8} {'max':>8} {'missed':>7}")  # fmt: skip
    for p in ("quiet", "flood"):
        x = r[p]
        la, co = x["lateness_us"], x["compute_us"]
        print(
            f"{p:<6} {x['ticks']:>6} {la['p50']:>9.0f} {la['p99']:>8.0f} {la['p99.9']:>8.0f} "
            f"{la['max']:>9.0f} {co['p50']:>12.0f} {co['p99']:>8.0f} {co['max']:>8.0f} "
            f"{x['missed']:>7}"
        )
    rq = r["requests"]
    print(
        f"requests: {rq['n']} at {rq['per_s']:.0f}/s; round trip p50 {rq['rtt_us']['p50']:.0f} "
        f"µs, p99 {rq['rtt_us']['p99']:.0f} µs, max {rq['rtt_us']['max']:.0f} µs; replies "
        + ", ".join(f"{k} {v}" for k, v in sorted(rq["replies"].items()))
    )


if __name__ == "__main__":
    main()
