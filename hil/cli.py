"""``rov-hil run``: the hardware-in-the-loop bench standing in for the vehicle."""

from __future__ import annotations

import argparse
import asyncio
import re
import sys
from pathlib import Path
from typing import Any

from rovd.cli import version
from rovd.cli.argtypes import int_range, positive
from rovd.cli.common import ArgumentParser, HelpFormatter, config_error, exit_help
from rovd.cli.progress import Progress, add_quiet
from rovd.config import ConfigError, load_config
from rovd.config.locate import BENCH

from .bench import Bench, run_bench
from .config import load_hil_config

_FAULT = re.compile(
    r"^(?P<kind>dropout|garbage|frozen|stall|outlier|offset|amplifier_loss|thruster_reversed)"
    r":(?P<target>\w+)(?:\.(?P<axis>[xyz]))?@(?P<start>[0-9.]+)(?:\+(?P<dur>[0-9.]+))?"
    r"(?:=(?P<value>[-+]?[0-9.]+(?:e[-+]?[0-9]+)?))?$"
)


def parse_fault(spec: str) -> dict[str, Any]:
    """``KIND:TARGET[.AXIS]@START[+DURATION][=OFFSET]``, e.g. ``dropout:sharps@10+5``,
    ``amplifier_loss:3@20``, ``thruster_reversed:3@10`` (node 3's thrust against its current
    from 10 s on), ``offset:kvh@20+10=30`` (deg), ``offset:sharps.x@20+3=0.8`` (m)."""
    m = _FAULT.match(spec.strip())
    if m is None or (m["kind"] == "offset") != (m["value"] is not None):
        raise ValueError(
            f"bad --fault {spec!r}: use KIND:TARGET@START[+DURATION], KIND one of dropout, "
            "garbage, frozen, stall, outlier, amplifier_loss, thruster_reversed; TARGET a sensor "
            "or an amplifier node id; or offset:SENSOR[.AXIS]@START[+DURATION]=OFFSET (deg for a "
            "heading, m)"
        )
    fault: dict[str, Any] = {"kind": m["kind"], "start_s": float(m["start"])}
    if m["dur"]:
        fault["duration_s"] = float(m["dur"])
    if m["value"] is not None:
        fault["offset"] = float(m["value"])
    if m["axis"]:
        fault["axis"] = m["axis"]
    if m["kind"] in ("amplifier_loss", "thruster_reversed"):
        fault["node"] = int(m["target"])
    else:
        fault["sensor"] = m["target"]
    return fault


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="rov-hil",
        description="Hardware-in-the-loop bench for rovd.",
        epilog=exit_help(e0="done", e1="failed at run time", e2="bad command line or config"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"rov-hil {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run_parser = sub.add_parser(
        "run",
        help="run the plant and the sensor and amplifier emulators",
        description="Run the plant and the sensor and amplifier emulators, standing in for the "
        "vehicle; writes the daemon's config overlay (ports, CAN bus).",
        epilog=exit_help(
            e0="stopped (SIGTERM, SIGINT or --duration)",
            e1="the bench failed (e.g. CAN multicast outside a private network namespace)",
            e2="bad config or option",
        ),
        formatter_class=HelpFormatter,
    )
    run_parser.add_argument("--config", help=f"the bench's config ({BENCH.help})")
    run_parser.add_argument(
        "--duration",
        type=positive("seconds"),
        help="stop after this many seconds (default: until stopped)",
    )
    run_parser.add_argument(
        "--overlay-out",
        type=Path,
        default=Path("out/hil-overlay.toml"),
        help="where to write the daemon's config overlay (ports, CAN bus)",
    )
    run_parser.add_argument("--truth-log", help="CSV of the true state (default: none)")
    run_parser.add_argument(
        "--fault",
        action="append",
        default=[],
        help="KIND:TARGET@START[+DURATION], e.g. dropout:sharps@10+5 (repeatable; added to "
        "the config's)",
    )
    run_parser.add_argument(
        "--sched-fifo",
        type=int_range(1, 99),
        metavar="PRIO",
        help="run the bench under SCHED_FIFO (below the daemon's priority): it stands in for "
        "hardware, which CPU load on the vehicle computer does not slow down (default: normal "
        "scheduling)",
    )
    add_quiet(run_parser)
    faults_parser = sub.add_parser(
        "faults",
        help="the fault campaign: every fault case through the real daemon on the bench",
        description="The fault campaign: every fault case through the real daemon on the "
        "bench, in a private network and mount namespace.",
        epilog=exit_help(
            e0="done (the verdicts are in the table)",
            e2="bad command line or config, or cannot run here (needs root, unshare, ip)",
        ),
        formatter_class=HelpFormatter,
    )
    from .faults.campaign import add_arguments

    add_arguments(faults_parser)
    experiment_parser = sub.add_parser(
        "experiment",
        help="re-run an experiment of the paper's section V (lock-step, or --realtime)",
        description="Re-run an experiment of the paper's section V on the bench: lock-step "
        "(deterministic for a seed) or --realtime (bench and daemon as two processes).",
        epilog=exit_help(e0="done", e2="bad config or option"),
        formatter_class=HelpFormatter,
    )
    from .experiments.cli import add_arguments as add_experiment_arguments

    add_experiment_arguments(experiment_parser)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:2] == ["experiment", "identify"]:  # the identification bench, with its own options
        from .identify_bench import main as identify_main

        return identify_main(argv[2:])
    args = build_parser().parse_args(argv)
    if args.command == "faults":
        from .faults import campaign

        return campaign.main(argv[argv.index("faults") + 1 :])
    if args.command == "experiment":
        from .experiments import cli as experiment_cli

        return experiment_cli.main(argv[argv.index("experiment") + 1 :])
    try:
        extra: dict[str, Any] = {}
        if args.fault:
            extra["faults"] = [parse_fault(f) for f in args.fault]
        if args.truth_log:
            extra["truth_log"] = args.truth_log
        cfg, vehicle_path = load_hil_config(args.config, extra)
        if args.fault:  # command-line faults add to the file's, not replace them
            base, _ = load_hil_config(args.config)
            cfg = cfg.model_copy(update={"faults": [*base.faults, *cfg.faults]})
        vehicle = load_config(vehicle_path)
        bench = Bench(cfg, vehicle)
    except (ConfigError, ValueError) as e:  # one line per problem
        return config_error("rov-hil run", e)
    if args.overlay_out is not None:
        args.overlay_out.parent.mkdir(parents=True, exist_ok=True)
    if args.sched_fifo is not None:
        from rovd.config import RealtimeConfig
        from rovd.runtime.realtime import apply_realtime

        for k, v in apply_realtime(RealtimeConfig(sched_fifo_priority=args.sched_fifo)).items():
            print(f"rov-hil: realtime {k}: {v}", file=sys.stderr)
    try:
        prog = Progress("rov-hil run", args.duration, "s of bench time", quiet=args.quiet)
        with prog.follow(
            lambda: bench.ticks / bench.cfg.rate_hz, lambda: f"{bench.missed} ticks missed"
        ):
            return asyncio.run(run_bench(bench, args.duration, args.overlay_out))
    except (RuntimeError, OSError) as e:  # e.g. udp_multicast outside a private namespace
        print(f"rov-hil: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
