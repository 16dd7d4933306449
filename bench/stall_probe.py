"""Host stalls seen from outside the daemon: one probe per CPU, pinned, at SCHED_FIFO.

Each probe sleeps 1 ms at a time and records every gap between two wake-ups longer than
``--gap-ms``, on CLOCK_MONOTONIC (the clock of the daemon's run log). A daemon tick that is
late while a probe on some CPU saw a gap at the same moment was late because the machine did
not run us (the hypervisor or a higher-priority task took the CPU), not because of the daemon's
own work. ``bench/tick_breakdown.py`` runs the probes beside each trial and attributes each
overrun that way.

Run alone: ``python bench/stall_probe.py --seconds 10`` (JSON list of ``[cpu, t, gap_s]``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

PROBE = """
import json, os, signal, sys, time
cpu, seconds, gap = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
def done(*_):
    print(json.dumps(out), flush=True)
    os._exit(0)
signal.signal(signal.SIGTERM, done)
os.sched_setaffinity(0, {cpu})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
except OSError:
    pass
out, mono, end = [], time.monotonic, time.monotonic() + seconds
prev = mono()
while prev < end:
    time.sleep(0.001)
    now = mono()
    if now - prev > gap:
        out.append([cpu, prev, now - prev])
    prev = now
done()
"""


def start(seconds: float, gap_s: float = 0.0025) -> list[subprocess.Popen]:
    """One probe per CPU this process may use, each for ``seconds`` or until terminated."""
    return [
        subprocess.Popen(
            [sys.executable, "-c", PROBE, str(cpu), str(seconds), str(gap_s)],
            stdout=subprocess.PIPE,
            text=True,
        )
        for cpu in sorted(os.sched_getaffinity(0))
    ]


def collect(probes: list[subprocess.Popen]) -> list[list[float]]:
    """The gaps ``[cpu, t_start, gap_s]`` every probe saw (waits for them to end)."""
    gaps: list[list[float]] = []
    for p in probes:
        out, _ = p.communicate()
        gaps += json.loads(out or "[]")
    return sorted(gaps, key=lambda g: g[1])


def explained(t_late: float, late_s: float, gaps: list[list[float]]) -> bool:
    """True if a probe's gap overlaps the window in which a tick due at ``t_late - late_s``
    was waiting to run (it woke at ``t_late``)."""
    t_due = t_late - late_s
    return any(g0 < t_late and g0 + g > t_due for _, g0, g in gaps)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--gap-ms", type=float, default=2.5)
    args = ap.parse_args()
    t0 = time.monotonic()
    gaps = collect(start(args.seconds, args.gap_ms / 1e3))
    print(json.dumps([[c, round(t - t0, 4), round(g, 6)] for c, t, g in gaps]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
