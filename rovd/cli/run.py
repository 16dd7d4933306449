"""``rovd run``: start the daemon from a config file (plus overlays)."""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from typing import Any

from pydantic import ValidationError

from rovd import DOFS
from rovd.config import CONTROLLERS, ConfigError, load_config
from rovd.config.base import deep_merge, validation_problems
from rovd.config.control import _controller_name
from rovd.config.locate import VEHICLE
from rovd.runtime.logfmt import configure_logging


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the control daemon")
    p.add_argument("--config", help=f"vehicle config (TOML; {VEHICLE.help})")
    p.add_argument("--overlay", action="append", default=[], help="TOML merged on top (repeatable)")
    p.add_argument("--log", help="per-tick CSV run log (overrides daemon.log.path)")
    p.add_argument("--run-for", type=float, help="stop after this many seconds (zero current)")
    p.add_argument("--enable", help="DOFs to enable once their sensors are fresh, e.g. x1,x2")
    p.add_argument("--controller", help="one law for every DOF (PD, EL, NL, AEL, ANL, EANL)")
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
        cfg = base if not over else type(base).model_validate(deep_merge(base.model_dump(), over))
    except ConfigError as e:
        print(f"rovd run: {e}", file=sys.stderr)
        return 2
    except ValidationError as e:  # a command-line value the config refuses: one line
        loc, msg = validation_problems(e)[0]
        print(f"rovd run: command line: {loc}: {msg}", file=sys.stderr)
        return 2
    except ValueError as e:  # a bad command-line value, already one line
        print(f"rovd run: {e}", file=sys.stderr)
        return 2
    # After the arguments are known good: a bad one is one line on stderr, nothing else.
    configure_logging(logging.INFO)  # journald priorities under systemd (rovd.runtime.logfmt)
    logging.getLogger("canopen").setLevel(logging.WARNING)  # per-PDO chatter at start-up
    from rovd.runtime.daemon import Daemon  # the drivers and CAN stack load only for `run`

    return asyncio.run(Daemon(cfg).run())
