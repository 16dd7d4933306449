"""``make demo``: the daemon against the bench on the paper's trajectories, then a table and plots.

Each controller runs as its own trial (bench + daemon, two processes, CAN over udp_multicast in
a private network namespace, sensors over ptys): all four DOFs follow their Table VI sinusoid
for ``--duration`` seconds after the bumpless approach. The norms are the paper's ``X_err`` and
``V_err`` against the bench's truth.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from rovd import DOFS
from rovd.control.controllers import LAW_NAMES, Law

from . import netns
from .experiment import Trial, run_trial
from .metrics import read_csv, truth_at

UNITS = {"x1": "m", "x2": "m", "x3": "m", "x4": "rad"}


def plots(out: Path, results: list[dict]) -> None:
    from rovd.analysis import plots as rp

    names = [r["controller"] for r in results]
    for r in results:
        run = read_csv(Path(r["out"]) / "run.csv")
        truth = read_csv(Path(r["out"]) / "truth.csv")
        eta, vel = truth_at(truth, run["t"])
        t = run["t"] - run["t"][0]
        for i, d in enumerate(DOFS):
            series = {"x_d": run[f"{d}_x_d"], "x_p": eta[i], "v_d": run[f"{d}_v_d"], "v_p": vel[i]}
            title = f"{r['controller']} on the bench, DOF {d} (truth vs reference)"
            rp.tracking_figure(out / f"bench_{d}_{r['controller']}.png", title, d, t, series)
    for d in DOFS:
        xs = np.array([r["norms"].get(d, {}).get("x_err", np.nan) for r in results])
        vs = np.array([r["norms"].get(d, {}).get("v_err", np.nan) for r in results])
        rp.bar_figure(
            out / f"bench_errors_{d}.png", f"Bench tracking error norms, DOF {d}", d, names, xs, vs
        )


def table(results: list[dict]) -> str:
    head = f"{'DOF':<4} {'controller':<10} {'X_err':>10} {'V_err':>10}  units     tracked [s]"
    lines = [head, "-" * len(head)]
    for d in DOFS:
        for r in results:
            n = r["norms"].get(d)
            if n is None:
                lines.append(f"{d:<4} {r['controller']:<10} {'--':>10} {'--':>10}")
                continue
            u = UNITS[d]
            lines.append(
                f"{d:<4} {r['controller']:<10} {n['x_err']:10.5f} {n['v_err']:10.5f}  "
                f"[{u}, {u}/s]  {n['seconds']:8.1f}"
            )
    return "\n".join(lines)


def _can_interface(hil_config: str) -> str:
    from .config import load_hil_config

    return load_hil_config(hil_config)[0].can.interface


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rovd.hil.demo", description=__doc__.splitlines()[0])
    p.add_argument(
        "--controllers", default="PD,NL", help=f"comma list of {', '.join(LAW_NAMES)} or all"
    )
    p.add_argument("--duration", type=float, default=60.0, help="seconds of trajectory per run")
    p.add_argument("--out", type=Path, default=Path("out/demo"))
    p.add_argument("--hil-config", default="config/hil.toml", help="the bench's config")
    args = p.parse_args(argv)
    names = list(LAW_NAMES) if args.controllers == "all" else args.controllers.split(",")
    try:
        laws = [Law.parse(n) for n in names]
    except ValueError as e:
        print(f"demo: {e}", file=sys.stderr)
        return 2
    code = netns.reexec_inside(
        "rovd.hil.demo", sys.argv[1:] if argv is None else argv, _can_interface(args.hil_config)
    )
    if code is not None:
        return code
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for law in laws:
        print(
            f"demo: {law.label}: bench + daemon, {args.duration:g} s of Table VI trajectories"
            " on x1-x4 ...",
            flush=True,
        )
        trial = Trial(
            law.name, list(DOFS), args.duration, args.out / law.name, hil_config=args.hil_config
        )
        r = run_trial(trial)
        r["controller"] = law.label
        if r["rovd_rc"] != 0:
            print(f"demo: rovd exited {r['rovd_rc']}: see {r['out']}/rovd.log", file=sys.stderr)
        zero = all(c == 0.0 for c in r["final_truth_currents"])
        print(f"demo: {law.label} done; amplifiers at zero current: {zero}", flush=True)
        results.append(r)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    plots(args.out, results)
    print()
    print(table(results))
    print(f"\nplots and logs in {args.out}/")
    return 0 if all(r["rovd_rc"] == 0 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
