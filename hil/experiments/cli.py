"""``rov-hil experiment NAME``: re-run an experiment of the paper's §V on the bench.

Lock-step by default (the daemon's own tick on simulated time; deterministic for a seed);
``--realtime`` runs each case as the two-process bench (``rovd.hil.experiments.trial``) instead.
Prints the paper's norms per case, controller and DOF (against the daemon's logged estimate,
as the paper could, and against the bench's truth, which it could not), writes the rows as
JSON, the time series as CSV and the bar charts into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from rovd.cli.argtypes import int_range, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet
from rovd.config import ConfigError, load_config
from rovd.config.locate import BENCH

from ..config import load_hil_config
from .runner import SERIES, Outcome, run_case
from .specs import EXPERIMENTS, Case, cases


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "name",
        choices=[*EXPERIMENTS, "all", "identify"],
        help="the experiment of §V; identify: the bench check of rovd identify "
        "(rovd.hil.identify_bench, its own options: identify --help)",
    )
    p.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    p.add_argument(
        "--duration",
        type=positive("seconds"),
        help="tracked seconds per case (default: the experiment's own, "
        + ", ".join(f"{k} {v:g} s" for k, (_, v) in EXPERIMENTS.items())
        + ")",
    )
    p.add_argument("--seed", type=int, help="the bench's noise seed (default: the config's)")
    p.add_argument("--out", type=Path, default=Path("out/experiments"), help="results folder")
    p.add_argument("--json", action="store_true", help="print the rows as JSON, not a table")
    p.add_argument("--realtime", action="store_true", help="two-process bench in real time")
    p.add_argument(
        "--jobs", type=int_range(1), default=os.cpu_count() or 1, help="cases in parallel"
    )
    p.add_argument("--no-charts", action="store_true", help="skip the PNG charts")
    add_quiet(p)


def _duration(case: Case, given: float | None) -> float:
    return given if given is not None else EXPERIMENTS[case.experiment][1]


def _one(args: tuple[Case, str | None, float, int | None, bool, Path]) -> Outcome:
    case, config, duration, seed, realtime, out = args
    config = config if config is not None else case.bench  # a case may name its own bench
    if case.scenario is not None:
        from .second_vehicle import COLUMNS, run_scenario

        row, series = run_scenario(case, config, duration, seed)
        return Outcome(row, series, COLUMNS)
    if realtime:
        from .realtime import run_case_realtime

        return run_case_realtime(case, config, duration, seed, out / "realtime" / case.key)
    return run_case(case, config, duration, seed)


def run_all(
    todo: list[Case],
    config: str | None,
    duration: float | None,
    seed: int | None,
    jobs: int,
    realtime: bool = False,
    out: Path = Path("out/experiments"),
    done: list[Outcome] | None = None,
) -> list[Outcome]:
    """Every case of ``todo``, in order; lock-step cases in ``jobs`` processes. ``done``: a
    list the outcomes are appended to as they come (a progress line counts it)."""
    work = [(c, config, _duration(c, duration), seed, realtime, out) for c in todo]
    results = [] if done is None else done
    if jobs <= 1 or len(work) == 1 or realtime:  # real-time trials must not share the CPU
        results += (_one(w) for w in work)
        return list(results)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        results += pool.map(_one, work)
    return list(results)


def write_outputs(outcomes: list[Outcome], out: Path) -> None:
    """``out/<experiment>/<case>.csv`` time series and ``out/results.json``."""
    for o in outcomes:
        folder = out / o.row["experiment"]
        folder.mkdir(parents=True, exist_ok=True)
        key = f"{o.row['case']}_{o.row['label']}_{o.row['dof']}".replace(" ", "-")
        header = ",".join(o.columns or SERIES)
        np.savetxt(folder / f"{key}.csv", o.series, delimiter=",", header=header, comments="")
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps([o.row for o in outcomes], indent=1) + "\n")


def _fmt(v: Any) -> str:
    return "—" if v is None else f"{v:.4g}"


def table(rows: list[dict[str, Any]]) -> str:
    """The paper's norms as a plain-text table, one line per run."""
    head = ("experiment", "case", "controller", "dof", "X_err", "V_err", "X_err true", "V_err true")
    lines = ["  ".join(f"{h:>11}" for h in head) + "  stable / units"]
    for r in rows:
        vals = [r["experiment"], r["case"], r["label"], r["dof"]]
        vals += [_fmt(r[k]) for k in ("x_err", "v_err", "x_err_truth", "v_err_truth")]
        tail = ", ".join(r["units"]) if r["stable"] else f"UNSTABLE: {r['reason']}"
        lines.append("  ".join(f"{v:>11}" for v in vals) + "  " + tail)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    given = sys.argv[1:] if argv is None else argv
    if given[:1] == ["identify"]:
        from ..identify_bench import main as identify_main

        return identify_main(given[1:])
    p = ArgumentParser(
        prog="rov-hil experiment",
        description=__doc__.splitlines()[0],
        epilog=exit_help(e0="done", e2="bad config or option"),
        formatter_class=HelpFormatter,
    )
    add_arguments(p)
    args = p.parse_args(argv)
    try:  # a bad config is one line per problem here, not a traceback from every worker
        bench, vehicle_path = load_hil_config(args.config)
        load_config(vehicle_path)
    except ConfigError as e:
        return config_error("rov-hil experiment", e)
    if args.realtime:  # CAN over udp_multicast only inside a private network namespace
        from .. import netns

        code = netns.reexec_inside(
            "rovd.hil.experiments.cli", sys.argv[1:] if argv is None else argv, bench.can.interface
        )
        if code is not None:
            return code
    todo = cases(args.name)
    t0 = time.perf_counter()
    done: list[Outcome] = []
    prog = Progress("rov-hil experiment", len(todo), "cases", quiet=args.quiet)
    with prog.follow(lambda: len(done)):
        outcomes = run_all(
            todo, args.config, args.duration, args.seed, args.jobs, args.realtime, args.out, done
        )
    wall = time.perf_counter() - t0
    write_outputs(outcomes, args.out)
    if not args.no_charts:
        from .charts import write_charts

        write_charts(outcomes, args.out)
    rows = [o.row for o in outcomes]
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(table(rows))
    sys.stdout.flush()
    mode = "real time" if args.realtime else "lock-step"
    print(
        f"rov-hil experiment {args.name}: {len(rows)} runs ({mode}) in {wall:.1f} s wall; "
        f"results in {args.out}",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
