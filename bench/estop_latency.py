"""Benchmark: from typing ``rovctl estop`` (a new process) to zero current on every amplifier.

    sudo .venv/bin/python bench/estop_latency.py [--rounds 10] [--out out/estop-latency] [--json]

The HIL bench and the real daemon (``rovd run``, CURVE on, every DOF enabled and holding) run
inside a private network namespace (``rovd.hil.netns``), started as the fault campaign starts
them (``rovd.hil.faults.session``). Each trial spawns a new client process and polls the
bench's control socket until every emulated amplifier *applies* 0 A (the bench's view: its
``t_mono``, the same CLOCK_MONOTONIC as ours); the daemon's view is its run log's first tick
out of mode ``active`` (the e-stop's fault); the client's exit is an upper bound on its own
time. Then ``reset`` + ``enable`` and a wait until every DOF is active again.

Variants, interleaved round by round so that they share the machine's state:

- ``old``: the client with the work it did before its light path, done before ``main`` runs:
  the old module's top-level imports (``rovd.config.root``: pydantic and every model;
  ``rovd.ops.telemetry``: numpy, the control core) and the version lookup its parser made;
- ``new``: ``rovctl estop`` as it is, endpoint on the command line;
- ``new-config``: the same, the endpoint read from a config file's ``[ops]`` (tomllib).

This is a benchmark, not a test: figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rovd.hil import netns  # noqa: E402

PY = sys.executable
# What the client did before its light path, ahead of sending: its module's imports, and the
# version looked up for --version while building the parser.
OLD_IMPORTS = (
    "import rovd.config.root, rovd.ops.telemetry, rovd.runtime.stages, numpy; "
    "from rovd.cli import version; version()"
)
VARIANTS = ("old", "new", "new-config")
POLL_S = 0.005  # the bench's resolution; the daemon's view is exact to its tick


def client_cmd(variant: str, s, config: Path) -> list[str]:
    """The command line that e-stops through ``s``'s daemon, as a new process."""
    keys = ["--server-key", str(s.keys.dir / "server.key")]
    keys += ["--client-cert", str(s.keys.dir / "operator.key_secret")]
    where = ["--config", str(config)] if variant == "new-config" else ["--endpoint", s.endpoint]
    pre = OLD_IMPORTS + "; " if variant == "old" else ""
    code = f"{pre}import sys; from rovd.cli.rovctl import main; sys.exit(main())"
    return [PY, "-c", code, *where, *keys, "--timeout", "5", "estop", "bench"]


def trial(s, cmd: list[str]) -> dict[str, float | None]:
    """One e-stop: ms from spawning ``cmd`` to zero current (bench) and to estop (daemon)."""
    from rovd.hil.faults.session import wait_until

    assert s.daemon is not None
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    zero_at: float | None = None
    end = t0 + 5.0
    while time.monotonic() < end:
        r = s.amps()
        if all(a["applied"] == 0.0 for a in r["amps"].values()):
            zero_at = r["t_mono"]
            break
        # 5 ms between looks: a tighter poll would take CPU from the client it times (two
        # cores, shared with the bench's physics and the daemon)
        time.sleep(POLL_S)
    rc = proc.wait(10)
    exited = time.monotonic()
    err = proc.stderr.read().decode() if proc.stderr else ""
    if rc != 0:
        raise RuntimeError(f"rovctl estop exited {rc}: {err.strip()[-300:]}")
    # the daemon's view: its run log's first tick in e-stop after the spawn
    wait_until(lambda: (s.poll(), _estop_row(s, t0))[1] is not None, 2.0)
    row_t = _estop_row(s, t0)
    return {
        "zero_ms": None if zero_at is None else (zero_at - t0) * 1e3,
        "daemon_ms": None if row_t is None else (row_t - t0) * 1e3,
        "exit_ms": (exited - t0) * 1e3,  # an upper bound: seen after the bench said zero
    }


def _estop_row(s, t0: float) -> float | None:
    """The loop time of the daemon's first tick out of active (the e-stop) after ``t0``."""
    with s.daemon.runlog.lock:
        ts = [r.t for r in s.daemon.runlog.rows if r.t >= t0 and r.mode != "active"]
    return ts[0] if ts else None


def recover(s) -> None:
    """Reset, enable every DOF, wait until they are active again."""
    for args in (("reset",), ("enable",)):
        rc, out = s.rovctl(*args)
        if rc != 0:
            raise RuntimeError(f"rovctl {' '.join(args)}: {out[-300:]}")
    if not s.wait_active(30):
        raise RuntimeError("daemon not active again after reset + enable")
    time.sleep(1.0)  # holding again, the loop settled


def summary(xs: list[float]) -> dict[str, float]:
    xs = sorted(xs)
    return {
        "n": len(xs),
        "median_ms": round(statistics.median(xs), 1),
        "min_ms": round(xs[0], 1),
        "max_ms": round(xs[-1], 1),
    }


def inside(out: Path, rounds: int, as_json: bool) -> int:
    from rovd.hil.faults.session import Session

    os.chdir(ROOT)
    s = Session(out)
    results: dict[str, list[dict[str, float | None]]] = {v: [] for v in VARIANTS}
    try:
        s.start_bench()
        s.start_daemon()
        config = out / "client.toml"
        config.write_text(f'[ops]\ncommand_endpoint = "{s.endpoint}"\n')
        time.sleep(2.0)
        for k in range(rounds):
            for v in VARIANTS:
                r = trial(s, client_cmd(v, s, config))
                results[v].append(r)
                if not as_json:
                    print(f"round {k + 1} {v:10s} zero {r['zero_ms']:.0f} ms  "
                          f"daemon e-stop {r['daemon_ms']:.0f} ms  client exit "
                          f"{r['exit_ms']:.0f} ms", flush=True)  # fmt: skip
                recover(s)
    finally:
        s.close()
    report = {}
    for v in VARIANTS:
        zero = [r["zero_ms"] for r in results[v] if r["zero_ms"] is not None]
        daemon = [r["daemon_ms"] for r in results[v] if r["daemon_ms"] is not None]
        exits = [r["exit_ms"] for r in results[v] if r["exit_ms"] is not None]
        report[v] = {"zero": summary(zero), "daemon": summary(daemon), "exit": summary(exits)}
    old = report["old"]["zero"]["median_ms"]
    for v in VARIANTS:
        report[v]["zero"]["vs_old"] = round(report[v]["zero"]["median_ms"] / old, 2)
    if as_json:
        print(json.dumps(report, indent=1))
    else:
        print("\nms from spawn, median [min, max]:")
        print(f"{'variant':10s}  {'zero current (bench)':22s}  {'e-stop tick (daemon)':22s}"
              f"  {'client exit':11s}  zero / old")  # fmt: skip
        for v in VARIANTS:
            z, d, e = report[v]["zero"], report[v]["daemon"], report[v]["exit"]
            zs = f"{z['median_ms']:.1f} [{z['min_ms']:.0f}, {z['max_ms']:.0f}]"
            ds = f"{d['median_ms']:.1f} [{d['min_ms']:.0f}, {d['max_ms']:.0f}]"
            print(f"{v:10s}  {zs:22s}  {ds:22s}  {e['median_ms']:<11.1f}  {z['vs_old']:.2f}")
    (out / "estop_latency.json").write_text(json.dumps(report, indent=1) + "\n")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10, help="trials per variant")
    ap.add_argument("--out", default="out/estop-latency")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if a.inside or netns.in_private_namespace():
        return inside(out, a.rounds, a.json)
    ok, why = netns.available()
    if not ok:
        print(f"estop_latency: {why}", file=sys.stderr)
        return 2
    args = ["--inside", "--out", str(out), "--rounds", str(a.rounds), *(["--json"] * a.json)]
    return subprocess.call(netns.wrap([PY, __file__, *args]))


if __name__ == "__main__":
    sys.exit(main())
