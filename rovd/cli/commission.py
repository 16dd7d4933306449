"""``rovd commission``: the thruster test against a running daemon, and its report.

Sends ``{"cmd": "commission", "action": "start"}`` over the command socket (authenticated as
every command: CURVE when the daemon's endpoint needs it, a session and sequence numbers),
polls ``status`` until the daemon says the test is over, and prints one row per thruster:
what its configuration-matrix column says its pulse should do to each DOF, what the vehicle
did, ĝ (measured / expected) and the verdict (``rovd.control.commission``). Ctrl-C aborts
the test (the pulse under way stops at once).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from rovd.cli.argtypes import positive
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.config import ConfigError, load_config, resolve_endpoint
from rovd.config.locate import VEHICLE

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_DAEMON = 0, 1, 2, 3


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "commission",
        help="pulse each thruster with the vehicle held and check its effect",
        description=__doc__.splitlines()[0].split(": ", 1)[1],
        epilog=exit_help(
            e0="every thruster passed",
            e1="a thruster did not pass, the test was refused or aborted",
            e2="bad option or config",
            e3="no daemon answered",
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--config",
        help=f"rovd config whose [ops] endpoint to use ({VEHICLE.help})",
    )
    p.add_argument("--endpoint", help="command endpoint (default: the config's)")
    p.add_argument(
        "--timeout",
        type=positive("seconds"),
        default=2.0,
        help="seconds to wait per request (default: 2.0)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--server-key",
        help="CURVE: the daemon's public key, Z85 or cert file (default: none, no CURVE)",
    )
    p.add_argument(
        "--client-cert",
        help="CURVE: this client's secret certificate file (default: none, no CURVE)",
    )
    p.add_argument(
        "--poll",
        type=positive("seconds"),
        default=0.5,
        help="seconds between status requests (default: 0.5)",
    )
    p.set_defaults(func=run)


def _fmt(v: list[float]) -> str:
    return " ".join(f"{x:+7.1f}" for x in v)


def render(report: dict[str, Any]) -> str:
    """The report as a table: thruster, expected DOF effect, measured, ĝ, verdict."""
    dofs = " ".join(f"{d:>7s}" for d in report["dofs"])
    lines = [
        f"{'thruster':20s} {'current':>7s}  expected [N s | N m s] {dofs}   measured {dofs}"
        f"   {'gain':>12s}  verdict",
    ]
    for r in report["results"]:
        g = "n/a" if r["gain"] is None else f"{r['gain']:+.2f} ±{r['se']:.2f}"
        lines.append(
            f"{r['thruster']:20s} {r['current_a']:6.1f}A  {'':23s}{_fmt(r['expected'])}   "
            f"{'':9s}{_fmt(r['measured'])}   {g:>12s}  {r['verdict']}"
            + (f"  ({r['note']})" if r["note"] else "")
        )
    for n in report["not_tested"]:
        lines.append(f"{n:20s} not tested")
    tail = f"{report['state']}" + (f": {report['why']}" if report["why"] else "")
    lines.append(f"test {tail}; {'PASS' if report['passed'] else 'NOT PASSED'}")
    return "\n".join(lines)


def run(a: argparse.Namespace) -> int:
    # The command client; imported here so `rovd --help` stays light.
    from rovd.cli.client import Client, NoDaemon, curve_keys

    try:
        # The one lookup of every command (rovd.config.locate); none needed with --endpoint.
        given = a.endpoint or load_config(a.config).ops.command_endpoint
        endpoint = resolve_endpoint(given or "")
        curve = curve_keys(a.server_key, a.client_cert)
    except (ConfigError, ValueError, OSError) as e:
        return config_error("rovd commission", e)
    client = Client(endpoint, a.timeout, curve)
    try:
        reply = client.request({"cmd": "commission", "action": "start"})
        while reply.get("ok") and reply["state"]["commission"]["state"] == "running":
            try:
                time.sleep(a.poll)
            except KeyboardInterrupt:
                reply = client.request({"cmd": "commission", "action": "abort"})
                break
            reply = client.request({"cmd": "commission", "action": "status"})
    except NoDaemon as e:
        print(f"rovd commission: {e}", file=sys.stderr)
        return EXIT_NO_DAEMON
    finally:
        client.close()
    if not reply.get("ok"):
        err = reply.get("error") or {}
        print(
            f"rovd commission: refused ({err.get('code')}): {err.get('message')}", file=sys.stderr
        )
        return EXIT_FAILED
    report = reply["state"]["commission"]
    print(json.dumps(report, indent=2) if a.json else render(report))
    return EXIT_OK if report["passed"] else EXIT_FAILED
