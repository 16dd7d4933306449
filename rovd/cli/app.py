"""The ``rovd`` command line: one subcommand per job."""

from __future__ import annotations

import argparse
import sys

from rovd.cli import commission as commission_cli
from rovd.cli import live_view as live_view_cli
from rovd.cli import logs as logs_cli
from rovd.cli import run as run_cli
from rovd.cli import sim as sim_cli
from rovd.cli.common import ArgumentParser, HelpFormatter, VersionAction, exit_help
from rovd.cli.probe import add_probe_parser


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="rovd",
        description="Model-based dynamic positioning for underwater vehicles.",
        epilog=exit_help(
            e0="done",
            e1="failed at run time (see the command's --help)",
            e2="bad command line or configuration",
        ),
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action=VersionAction, prog="rovd")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim_cli.add_parser(sub)
    run_cli.add_parser(sub)
    logs_cli.add_report_parser(sub)
    logs_cli.add_identify_parser(sub)
    logs_cli.add_log_parser(sub)
    add_probe_parser(sub)
    live_view_cli.add_parser(sub)
    commission_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
