"""Host stalls seen from outside the daemon: one probe per CPU, pinned, at SCHED_FIFO.

Each probe sleeps 1 ms at a time and records every gap between two wake-ups longer than
``--gap-ms``, on CLOCK_MONOTONIC (the clock of the daemon's run log). A daemon tick that is
late while a probe on some CPU saw a gap at the same moment was late because the machine did
not run us (the hypervisor or a higher-priority task took the CPU), not because of the daemon's
own work. ``bench/tick_breakdown.py`` runs the probes beside each trial and attributes each
overrun that way.

A late tick counts as the host's when, less the stalls the probes saw, it would have been on
time within its period (:func:`explained`). Run alone: ``python bench/stall_probe.py --seconds
10`` (JSON list of ``[cpu, t, gap_s]``; as root, for SCHED_FIFO).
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
    print(json.dumps({"cpu": cpu, "fifo": fifo, "gaps": out}), flush=True)
    os._exit(0)
out, fifo = [], False
signal.signal(signal.SIGTERM, done)
os.sched_setaffinity(0, {cpu})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    fifo = True
except OSError:
    pass
mono, end = time.monotonic, time.monotonic() + seconds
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


def collect(probes: list[subprocess.Popen]) -> list[list[float]] | None:
    """The gaps ``[cpu, t_start, gap_s]`` every probe saw (waits for them to end); None if a
    probe could not run at SCHED_FIFO or reported nothing: then the daemon's own ticks can
    hold it off, and its gaps would not tell the host's stalls from the daemon's."""
    gaps: list[list[float]] = []
    ok = True
    for p in probes:
        out, _ = p.communicate()
        try:
            rep = json.loads(out or "{}")
        except ValueError:
            rep = {}
        ok = ok and bool(rep.get("fifo"))
        gaps += rep.get("gaps", [])
    return sorted(gaps, key=lambda g: g[1]) if ok and probes else None


def explained(
    t_late: float,
    late_s: float,
    gaps: list[list[float]],
    period: float,
    t_from: float | None = None,
    sleep_s: float = 0.001,
) -> bool:
    """True if, without the stalls the probes saw, a tick that woke ``late_s`` late at
    ``t_late`` would have been less than a ``period`` late: their gaps, each less the probe's
    own ``sleep_s``, cover more than ``late_s - period`` of the time from ``t_from`` (the
    previous tick's wake-up: a stall during that tick delays this one too; default the due
    time) to ``t_late``. A short stall inside a long delay explains nothing."""
    t0 = t_late - late_s if t_from is None else t_from
    spans = sorted((max(g0 + sleep_s, t0), min(g0 + g, t_late)) for _, g0, g in gaps)
    covered, end = 0.0, t0  # the union of the gaps in the window (probes may overlap)
    for a, b in spans:
        a = max(a, end)
        if b > a:
            covered += b - a
            end = b
    return late_s - covered < period


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--gap-ms", type=float, default=2.5)
    args = ap.parse_args()
    t0 = time.monotonic()
    gaps = collect(start(args.seconds, args.gap_ms / 1e3))
    if gaps is None:
        print("stall_probe: the probes could not run at SCHED_FIFO (run as root)", file=sys.stderr)
        return 2
    print(json.dumps([[c, round(t - t0, 4), round(g, 6)] for c, t, g in gaps]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
