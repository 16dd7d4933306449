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
from rovd.cli.argtypes import controller_list, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.config import ConfigError
from rovd.config.locate import BENCH
from rovd.control.controllers import LAW_NAMES, Law

from . import netns
from .config import load_hil_config
from .experiments.trial import Trial, run_trial
from .metrics import UNITS, read_csv, truth_at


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
            ux, uv = UNITS[d]
            lines.append(
                f"{d:<4} {r['controller']:<10} {n['x_err']:10.5f} {n['v_err']:10.5f}  "
                f"[{ux}, {uv}]  {n['seconds']:8.1f}"
            )
    return "\n".join(lines)


PROG = "python -m rovd.hil.demo"


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description=__doc__.splitlines()[0],
        epilog=exit_help(
            e0="done, every daemon exited 0",
            e1="a daemon exited otherwise or a trial could not run (see OUT/LAW/rovd.log)",
            e2="bad command line or config, or no private network namespace here",
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--controllers",
        type=controller_list,
        default="PD,NL",
        help=f"comma list of {', '.join(LAW_NAMES)} or all",
    )
    p.add_argument(
        "--duration", type=positive("seconds"), default=60.0, help="seconds of trajectory per run"
    )
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="plots, logs, results")
    p.add_argument("--hil-config", help=f"the bench's config ({BENCH.help})")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    laws = [Law.parse(n) for n in args.controllers]
    try:
        bench, _ = load_hil_config(args.hil_config)
    except ConfigError as e:
        return config_error(PROG, e)
    code = netns.reexec_inside(
        "rovd.hil.demo", sys.argv[1:] if argv is None else argv, bench.can.interface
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
        try:
            r = run_trial(trial)
        except RuntimeError as e:  # the bench did not start, the daemon left no run log
            print(f"demo: {e}", file=sys.stderr)
            return 1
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
