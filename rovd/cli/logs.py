"""The commands on run logs: ``rovd report`` (the paper's norms and figures),
``rovd identify`` (the plant model of eq. 3 per DOF) and ``rovd log convert`` (CSV, MCAP,
Parquet); the work is :mod:`rovd.analysis`'s, the command lines are here."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from rovd import DOFS
from rovd.analysis import identify, logconvert, report, segments
from rovd.analysis.logread import read_run, thruster_names
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet

LOG_EXIT_HELP = exit_help(e0="done", e2="bad input (unreadable, not a run log, unknown suffix)")


def add_report_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="tracking norms and figures of a run log (CSV, MCAP or Parquet)",
        description="The paper's norms (§V-B) per DOF over the ticks it tracked its trajectory, "
        "loop timing, and figures (300 dpi PNG + PDF).",
        epilog=exit_help(e0="done", e2="unreadable, or not a run log"),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "log", nargs="+", help="run log: CSV, MCAP or Parquet (several: rotated parts, in order)"
    )
    p.add_argument("--out", help="directory for the figures (default: LOG without its suffix)")
    p.add_argument(
        "--config",
        help="vehicle config naming the thrusters of a CSV log (default: the one `rovd run` "
        "finds; an MCAP log names them itself)",
    )
    p.add_argument("--no-plots", action="store_true", help="norms only")
    p.add_argument("--json", action="store_true", help="print the norms as JSON")
    add_quiet(p)
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    """``rovd report``: the norms, loop timing and events, then the figures."""
    try:
        log, info = read_run(args.log)
    except (OSError, ValueError, StopIteration) as e:
        print(f"rovd report: {e}", file=sys.stderr)
        return 2
    missing = [c for c in ("t", "x1_x_d", "x1_x", "x1_dv", "x1_en") if c not in log]
    if missing:
        print(
            f"rovd report: {args.log[0]}: not a run log (no {', '.join(missing)})", file=sys.stderr
        )
        return 2
    if len(log["t"]) == 0:
        print(f"rovd report: {args.log[0]}: no rows", file=sys.stderr)
        return 2
    result = report.norms(log)
    stats = report.loop_stats(log)
    if args.json:
        print(json.dumps({"dofs": result, "loop": stats}, indent=2))
    else:
        print(report.format_table(result) if result else "no DOF tracked a trajectory in this log")
        print(
            f"loop: {stats['ticks']} rows, lateness p99 {stats['lateness_p99_us']:.0f} µs "
            f"(max {stats['lateness_max_us']:.0f}), compute p99 {stats['compute_p99_us']:.0f} µs, "
            f"{stats['missed']} missed"
        )
        if info.events:
            warn = sum(1 for e in info.events if e.get("level", 0) >= 3)
            print(f"events: {len(info.events)} ({warn} warnings or errors)")
    if not args.no_plots:
        out = Path(args.out) if args.out else Path(args.log[0]).with_suffix("")
        n = sum(1 for c in log if c[:1] == "i" and c[1:].isdigit())
        try:
            names = info.thrusters or thruster_names(args.config, n)
        except (OSError, ValueError) as e:  # ConfigError: one line per problem
            return config_error("rovd report", e)
        total = report.figure_count(log)
        with Progress("rovd report", total, "figures", quiet=args.quiet) as prog:
            written = report.write_plots(log, out, Path(args.log[0]).stem, names, prog.update)
        print(f"{len(written) // 2} figures (PNG and PDF) in {out}", file=sys.stderr)
    return 0


def add_identify_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the plant model (eq. 3) per DOF from run logs",
        description="Fit the plant model (eq. 3) per DOF from run logs.",
        epilog=exit_help(e0="done", e2="bad option or config, unreadable log, no fit"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("log", nargs="+", help="run logs (CSV, MCAP or Parquet), each one trial")
    p.add_argument("--dof", help="DOFs to identify, e.g. x1 or x1,x3 (default: every enabled)")
    p.add_argument(
        "--method",
        choices=("lsq", "adaptive"),
        default="lsq",
        help="output-error least squares or the stable adaptive identifier",
    )
    p.add_argument(
        "--holdout", type=float, default=0.25, help="held-out end of each segment (fraction)"
    )
    p.add_argument(
        "--config",
        help="vehicle config: thrust from the logged currents and its k_t and geometry "
        "(default: the logged force, saturated ticks left out)",
    )
    p.add_argument(
        "--velocity",
        choices=segments.VELOCITY_SOURCES,
        default="positions",
        help="positions: zero-phase derivative of the logged positions; estimate: "
        "the daemon's causal estimate xN_v (lags, biasing the drag low)",
    )
    p.add_argument(
        "--smooth", type=float, default=segments.SMOOTH_S, help="zero-phase velocity window [s]"
    )
    p.add_argument("--json", action="store_true", help="print the fits as JSON")
    p.add_argument("--out", help="write the [vehicle.model.xN] overlay TOML here (default: none)")
    add_quiet(p)
    p.set_defaults(func=run_identify)


def run_identify(args: argparse.Namespace) -> int:
    """``rovd identify``: the fits per DOF, their table or JSON, the overlay."""
    dofs = args.dof.split(",") if args.dof else None
    if dofs is not None and (bad := [d for d in dofs if d not in DOFS]):
        print(f"rovd identify: unknown DOF {', '.join(bad)} (x1..x4)", file=sys.stderr)
        return 2
    if not 0.0 <= args.holdout < 1.0:
        print("rovd identify: --holdout must be in [0, 1)", file=sys.stderr)
        return 2
    if not (math.isfinite(args.smooth) and args.smooth > 0):
        print("rovd identify: --smooth must be a time > 0 s", file=sys.stderr)
        return 2
    allocator = None
    if args.config:
        from rovd.config import ConfigError, load_config
        from rovd.control.allocation import Allocator

        try:
            allocator = Allocator(load_config(args.config).thrusters)
        except (ConfigError, OSError, ValueError) as e:
            return config_error("rovd identify", e)
    prog = Progress("rovd identify", len(dofs) if dofs else None, "DOFs fitted", quiet=args.quiet)
    now = {"done": 0.0, "note": "reading the logs"}

    def on_progress(done: float, note: str) -> None:
        now.update(done=done, note=note)
        prog.update(done, note)

    try:  # a fit can take a while: a line a second from a thread, the fit's own in between
        with prog.follow(lambda: now["done"], lambda: str(now["note"])):
            results = identify.identify_logs(
                args.log,
                dofs,
                args.method,
                args.holdout,
                allocator,
                on_progress,
                args.velocity,
                args.smooth,
            )
    except identify.IdentifyError as e:
        print(f"rovd identify: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"dofs": results}, indent=2))
    else:
        print(identify.format_table(results))
    if args.out:
        header = f"rovd identify --method {args.method}: {' '.join(map(str, args.log))}"
        Path(args.out).write_text(identify.fragment_toml(results, header))
        print(f"model overlay written to {args.out}", file=sys.stderr)
    return 0


def add_log_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "log",
        help="run-log tools (convert between CSV, MCAP and Parquet)",
        description="Tools for the daemon's run logs.",
        epilog=LOG_EXIT_HELP,
        formatter_class=HelpFormatter,
    )
    lsub = p.add_subparsers(dest="log_command", required=True, metavar="TOOL")
    c = lsub.add_parser(
        "convert",
        help="a run log to CSV, MCAP or Parquet, by OUT's suffix",
        description="Convert a run log (several IN: rotated parts of one run, in order) to the "
        "format OUT's suffix names (.csv, .mcap, or .parquet for pandas, which needs pyarrow: "
        "pip install 'rovd[parquet]').",
        epilog=LOG_EXIT_HELP,
        formatter_class=HelpFormatter,
    )
    c.add_argument("inputs", nargs="+", metavar="IN", help="run log(s): CSV, MCAP or Parquet")
    c.add_argument("output", metavar="OUT", help="file to write: .csv, .mcap or .parquet")
    c.add_argument(
        "--config",
        help="vehicle config naming the thrusters of a CSV input (default: the one `rovd run` "
        "finds; else i0, i1, ...)",
    )
    c.set_defaults(func=run_convert)


def run_convert(args: argparse.Namespace) -> int:
    """``rovd log convert``: the run log in OUT's format."""
    out = Path(args.output)
    if out.suffix not in logconvert.SUFFIXES:
        print(
            f"rovd log convert: {out}: the suffix must be one of {', '.join(logconvert.SUFFIXES)}",
            file=sys.stderr,
        )
        return 2
    if any(Path(i).resolve() == out.resolve() for i in args.inputs):
        print(f"rovd log convert: {out}: is also an input", file=sys.stderr)
        return 2
    try:
        cols, info = read_run(args.inputs)
        if "x1_x_d" not in cols or "lateness_us" not in cols:
            raise ValueError(f"{args.inputs[0]}: not a run log")
    except (OSError, ValueError) as e:
        print(f"rovd log convert: {e}", file=sys.stderr)
        return 2
    n_thr = sum(1 for c in cols if c[:1] == "i" and c[1:].isdigit())
    if out.suffix == ".csv":
        n = logconvert.write_csv(out, logconvert.records(cols), n_thr)
        if info.events or info.metadata:
            print(
                f"rovd log convert: {len(info.events)} events and the metadata have no place in "
                "a CSV: left out",
                file=sys.stderr,
            )
    else:
        try:
            names = info.thrusters or thruster_names(args.config, n_thr)
        except (OSError, ValueError) as e:  # ConfigError: one line per problem
            return config_error("rovd log convert", e)
        names = names or [f"i{j}" for j in range(n_thr)]
        meta = {
            **info.metadata,
            "converted_from": json.dumps([str(i) for i in args.inputs]),
            "thrusters": json.dumps(list(names)),
        }
        if "t_utc" not in cols:
            meta["utc"] = "unknown: the input has no t_utc; times are monotonic seconds"
        try:
            if out.suffix == ".parquet":
                n = logconvert.write_parquet(out, cols, names, meta)
            else:
                n = logconvert.write_mcap(out, logconvert.records(cols), names, meta)
        except ValueError as e:  # pyarrow missing: nothing written
            print(f"rovd log convert: {e}", file=sys.stderr)
            return 2
    print(f"{n} ticks written to {out}", file=sys.stderr)
    return 0
