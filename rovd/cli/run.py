"""``rovd run``: start the daemon from a config file (plus overlays)."""

from __future__ import annotations

import argparse
import asyncio
import logging
from typing import Any

from pydantic import ValidationError

from rovd import DOFS
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.config import CONTROLLERS, ConfigError, load_config
from rovd.config.control import _controller_name
from rovd.config.locate import VEHICLE
from rovd.control.gain_region import require_inside
from rovd.runtime.logfmt import configure_logging


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run the control daemon",
        description="Run the control daemon: sensors, estimator, controllers, amplifiers, the "
        "command and telemetry sockets and the run log, as the config says.",
        epilog=exit_help(
            e0="stopped on request (SIGTERM, SIGINT, --run-for)",
            e1="stopped on an error (zero current; the reason is logged)",
            e2="bad config or option, or a serial port in use by another process",
            e128="+ N: stopped on signal N other than a requested stop (zero current)",
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--config", help=f"vehicle config (TOML; {VEHICLE.help})")
    p.add_argument("--overlay", action="append", default=[], help="TOML merged on top (repeatable)")
    p.add_argument(
        "--log",
        help="run log path, .csv or .mcap (default: daemon.log.path of the config)",
    )
    p.add_argument(
        "--run-for",
        type=float,
        help="stop after this many seconds, at zero current (default: daemon.run_for_s, "
        "else until stopped)",
    )
    p.add_argument(
        "--enable",
        help="DOFs to enable once their sensors are fresh, e.g. x1,x2 or all "
        "(default: daemon.enable_on_start)",
    )
    p.add_argument(
        "--controller",
        help="one law for every DOF: PD, EL, NL, AEL, ANL or EANL (default: the config's)",
    )
    p.set_defaults(func=run)


def _cli_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The command line as a config overlay.

    Raises:
        ValueError: a bad option value, in one line naming the option.
    """
    over: dict[str, Any] = {}
    daemon: dict[str, Any] = {}
    if args.log:
        daemon["log"] = {"path": args.log}
    if args.run_for is not None:
        if not args.run_for > 0:
            raise ValueError(
                f"--run-for: must be a positive number of seconds (got {args.run_for})"
            )
        daemon["run_for_s"] = args.run_for
    if args.enable:
        dofs = [d.strip() for d in args.enable.split(",") if d.strip()]
        dofs = list(DOFS) if dofs == ["all"] else dofs
        bad = [d for d in dofs if d not in DOFS]
        if bad or not dofs:
            shown = ", ".join(bad) or repr(args.enable)
            raise ValueError(f"--enable: unknown DOF {shown}; use {','.join(DOFS)} or all")
        daemon["enable_on_start"] = dofs
    if daemon:
        over["daemon"] = daemon
    if args.controller:
        law = _controller_name(args.controller)
        if law not in CONTROLLERS:
            raise ValueError(
                f"--controller: unknown controller {args.controller!r}; use "
                f"{', '.join(CONTROLLERS)}"
            )
        over["control"] = {"dof": {d: {"controller": law} for d in DOFS}}
    return over


def run(args: argparse.Namespace) -> int:
    try:
        base = load_config(args.config, args.overlay)
        over = _cli_overrides(args)
        cfg = base if not over else base.merged(over, "command line")
        require_inside(cfg)  # what the config means for the loop, before anything starts
    except (ConfigError, ValidationError, ValueError) as e:  # one line per problem
        return config_error("rovd run", e)
    # After the arguments are known good: a bad one is one line on stderr, nothing else.
    configure_logging(logging.INFO)  # journald priorities under systemd (rovd.runtime.logfmt)
    logging.getLogger("canopen").setLevel(logging.WARNING)  # per-PDO chatter at start-up
    from rovd.runtime.daemon import Daemon  # the drivers and CAN stack load only for `run`

    return asyncio.run(Daemon(cfg).run())
