"""``rovd run``: start the daemon from a config file (plus overlays)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from typing import Any

from . import DOFS
from .config import ConfigError, load_config
from .config._base import deep_merge


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the control daemon")
    p.add_argument("--config", default="config/jhurov.toml", help="vehicle config (TOML)")
    p.add_argument("--overlay", action="append", default=[], help="TOML merged on top (repeatable)")
    p.add_argument("--log", help="per-tick CSV run log (overrides daemon.log.path)")
    p.add_argument("--run-for", type=float, help="stop after this many seconds (zero current)")
    p.add_argument("--enable", help="DOFs to enable once their sensors are fresh, e.g. x1,x2")
    p.add_argument("--controller", help="one law for every DOF (PD, EL, NL, AEL, ANL, EANL)")
    p.set_defaults(func=run)


def _cli_overrides(args: argparse.Namespace) -> dict[str, Any]:
    over: dict[str, Any] = {}
    daemon: dict[str, Any] = {}
    if args.log:
        daemon["log"] = {"path": args.log}
    if args.run_for is not None:
        daemon["run_for_s"] = args.run_for
    if args.enable:
        daemon["enable_on_start"] = [d.strip() for d in args.enable.split(",") if d.strip()]
    if daemon:
        over["daemon"] = daemon
    if args.controller:
        over["control"] = {"dof": {d: {"controller": args.controller} for d in DOFS}}
    return over


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(
        stream=sys.stderr, level=logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    logging.getLogger("canopen").setLevel(logging.WARNING)  # per-PDO chatter at start-up
    try:
        base = load_config(args.config, args.overlay)
        over = _cli_overrides(args)
        cfg = base if not over else type(base).model_validate(deep_merge(base.model_dump(), over))
    except ConfigError as e:
        print(f"rovd run: {e}", file=sys.stderr)
        return 2
    except ValueError as e:  # a bad command-line value (pydantic names the field)
        print(f"rovd run: command line: {e}", file=sys.stderr)
        return 2
    from .daemon import Daemon  # the drivers and CAN stack load only for `run`

    return asyncio.run(Daemon(cfg).run())
