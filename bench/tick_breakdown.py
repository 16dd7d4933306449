"""Where the daemon's tick goes, beside the bench: per-stage breakdown, lateness, CPU.

One trial = ``rov-hil`` and ``rovd run`` as two processes in a private network namespace (as
``bench/loop_timing.py``: CAN over udp_multicast on loopback, sensors over ptys, Table VI
sinusoids on x1-x4, NL), ``--seconds`` after a 5 s start. From the daemon's run log: lateness of
each wake-up, overruns (woke more than a period late or skipped grid points), compute (wake-up
to the last setpoint frame) and compute without the transport (less the backend's ``send``);
from the daemon's own stage histograms (``run.stages.json``, ``rovd.runtime.stages``): p50/p99 of
each stage; CPU of the daemon from its rusage over the trial.

Several code trees in one invocation, alternating (``--tree name=path``, each path with its own
``.venv``; default: this tree only), so a before/after comparison sees the same load on this
shared machine. The bench emulator runs from the same tree as the daemon.

Run (as root): ``.venv/bin/python bench/tick_breakdown.py --seconds 60 --rates 100,250
--tree before=/work/wt/lean-base --tree after=.``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

if __package__:  # re-executed inside the namespace as ``python -m bench.tick_breakdown``
    from bench import stall_probe
    from bench.loop_timing import daemon_stats  # one owner of the tick statistics
else:
    import stall_probe
    from loop_timing import daemon_stats
from rovd.hil import netns
from rovd.hil.experiments import trial as trial_module
from rovd.hil.experiments.trial import Trial, run_trial
from rovd.hil.metrics import read_csv

from rovd.runtime.stages import STAGES

ROOT = Path(__file__).resolve().parents[1]


def trial_stats(
    res: dict, rate: float, skip_s: float, gaps: list | None = None, probe_used: bool = False
) -> dict:
    """The loop statistics of :func:`loop_timing.daemon_stats` plus the daemon's stages; with
    ``gaps`` (:mod:`stall_probe`), how many overruns a probe's stall explains."""
    stats = daemon_stats(res, rate, skip_s)
    stages_path = Path(res["out"]) / "run.stages.json"
    stats["stages"] = json.loads(stages_path.read_text()) if stages_path.exists() else {}
    if probe_used and gaps is None:
        stats["overruns_in_host_stalls"] = None  # the probes could not run at SCHED_FIFO
    if gaps is not None:
        run = read_csv(Path(res["out"]) / "run.csv")
        t, lat, missed = run["t"], run["lateness_us"] * 1e-6, run["missed"]
        keep = t >= t[0] + skip_s
        over = np.flatnonzero(keep & ((lat > 1.0 / rate) | (missed > 0)))
        period = 1.0 / rate
        stats["overruns_in_host_stalls"] = sum(
            stall_probe.explained(float(t[i]), float(lat[i]), gaps, period, float(t[i - 1]))
            for i in over
        )
        stats["host_stalls"] = len(gaps)
        (Path(res["out"]) / "stall_gaps.json").write_text(json.dumps(gaps) + "\n")
    return stats


def one_trial(
    tree: Path,
    rate: float,
    seconds: float,
    out: Path,
    probe: bool = False,
    pin: int | None = None,
    overlays: tuple[str, ...] = (),
) -> dict:
    """A trial with the daemon (and the bench) of ``tree``.

    The processes start in ``tree``: ``python -m`` puts the working directory first on the
    module path, so started anywhere else a tree's ``rovd`` folder there would shadow the
    interpreter's own install."""
    trial_module.PY = str(tree / ".venv" / "bin" / "python")
    trial = Trial("NL", ["x1", "x2", "x3", "x4"], seconds, out.resolve(), rate_hz=rate)
    # A tree from before the bench's --quiet flag (the "before" of BENCHMARKS.md) runs without.
    trial.bench_quiet = "--quiet" in (tree / "hil" / "cli.py").read_text()
    if pin is not None:  # the daemon on one CPU (its caches stay its own across sleeps)
        out.mkdir(parents=True, exist_ok=True)
        pin_toml = out.resolve() / "pin-overlay.toml"
        pin_toml.write_text(f"[daemon.realtime]\ncpu_affinity = [{pin}]\n")
        trial.extra_rovd += ["--overlay", str(pin_toml)]
    for o in overlays:  # the daemon's own settings for this trial (e.g. wake_early_s = 0)
        trial.extra_rovd += ["--overlay", str(Path(o).resolve())]
    cwd = Path.cwd()
    os.chdir(tree)
    probes = stall_probe.start(seconds + 20.0) if probe else []
    try:
        res = run_trial(trial, approach_s=5.0)
    finally:
        os.chdir(cwd)
        for p in probes:
            p.terminate()
    gaps = stall_probe.collect(probes) if probe else None
    return trial_stats(res, rate, skip_s=5.0, gaps=gaps, probe_used=probe)


def _cell(s: dict, key: str = "p50_us", key2: str = "p99_us") -> str:
    if not s or not s.get("n"):
        return "—"
    return f"{s[key]:.0f} / {s[key2]:.0f}"


def markdown(results: list[dict]) -> str:
    head = [
        "tree",
        "rate",
        "lateness p50 / p99 / p99.9 / max [µs]",
        "overruns",
        "compute p50 / p99 [µs]",
        "without send p50 / p99 [µs]",
        "CPU daemon, whole run / steady",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        lat, comp, ws = r["lateness_us"], r["compute_us"], r["compute_without_can_send_us"]
        lines.append(
            "| "
            + " | ".join(
                [
                    r["tree"],
                    f"{r['rate_hz']:.0f} Hz",
                    f"{lat['p50']:.0f} / {lat['p99']:.0f} / {lat['p99.9']:.0f} / {lat['max']:.0f}",
                    f"{r['overruns']} of {r['ticks']}",
                    f"{comp['p50']:.0f} / {comp['p99']:.0f}",
                    f"{ws['p50']:.0f} / {ws['p99']:.0f}",
                    f"{r['cpu_percent']['rovd']:.1f} % / "
                    f"{r['cpu_steady_percent'].get('rovd', float('nan')):.1f} %",
                ]
            )
            + " |"
        )
    lines.append("")
    names = [*STAGES, "compute", "tick"]
    lines.append("| tree | rate | " + " | ".join(names) + " |")
    lines.append("|" + "---|" * (len(names) + 2))
    for r in results:
        st = r["stages"]
        cells = [_cell(st.get(n, {})) for n in names]
        lines.append(f"| {r['tree']} | {r['rate_hz']:.0f} Hz | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("(stage cells: p50 / p99 [µs] over the whole run, from the daemon's histograms)")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", default="100,250")
    ap.add_argument("--rounds", type=int, default=1, help="alternations of the trees")
    ap.add_argument(
        "--tree", action="append", default=[], help="name=path of a tree with a .venv (repeat)"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "tick_breakdown")
    ap.add_argument(
        "--stall-probe",
        action="store_true",
        help="run bench/stall_probe.py beside each trial and attribute overruns to host stalls "
        "(the probes preempt the daemon briefly every ms: not for the before/after figures)",
    )
    ap.add_argument("--pin-daemon", type=int, default=None, help="CPU for the daemon alone")
    ap.add_argument(
        "--daemon-overlay",
        action="append",
        default=[],
        help="a vehicle-config overlay for every trial's daemon (repeat)",
    )
    args = ap.parse_args()
    code = netns.reexec_inside("bench.tick_breakdown", sys.argv[1:])
    if code is not None:
        return code
    trees = [(n, Path(p).resolve()) for n, p in (t.split("=", 1) for t in args.tree)] or [
        ("this", ROOT)
    ]
    results = []
    for rnd in range(args.rounds):
        for rate in [float(r) for r in args.rates.split(",")]:
            for name, tree in trees:
                out = args.out / f"{name}-{int(rate)}hz-{rnd}"
                stats = one_trial(
                    tree,
                    rate,
                    args.seconds,
                    out,
                    args.stall_probe,
                    args.pin_daemon,
                    tuple(args.daemon_overlay),
                )
                row = {"tree": name, "round": rnd, "rate_hz": rate, **stats}
                results.append(row)
                print(json.dumps({k: v for k, v in row.items() if k != "stages"}), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    print()
    print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
