"""``rovd foxglove``: the live view for Foxglove, a process of its own beside the daemon.

Subscribes to the daemon's telemetry socket and serves Foxglove's WebSocket protocol
(:mod:`rovd.ops.foxglove`); open ``ws://HOST:PORT`` in Foxglove ("Open connection", Foxglove
WebSocket) with the layout ``docs/foxglove_layout.json``. It waits for a daemon that is not
running yet, tells the viewers when telemetry stops (a status message) and never sends
anything to the daemon.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from types import FrameType

from rovd.cli.common import EXIT_FAILED, EXIT_OK, config_error, exit_help, parser_kwargs
from rovd.config import ConfigError, load_config, resolve_endpoint
from rovd.config.locate import VEHICLE

QUIET_S = 2.0  # telemetry silent this long: the viewers are told
EXIT_HELP = exit_help(
    e0="stopped (SIGINT, SIGTERM or --run-for)",
    e1="could not serve (foxglove-sdk missing, port taken)",
    e2="bad config or option",
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "foxglove",
        **parser_kwargs("serve the daemon's telemetry live to Foxglove (WebSocket)", EXIT_HELP),
    )
    p.add_argument(
        "--config", help=f"vehicle config: thruster names, telemetry endpoint ({VEHICLE.help})"
    )
    p.add_argument("--telemetry", help="telemetry endpoint (default: the config's ops endpoint)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on; 0.0.0.0 serves every network the computer is on",
    )
    p.add_argument("--port", type=int, default=8765, help="TCP port (0: any free one)")
    p.add_argument(
        "--server-key", help="CURVE: the daemon's public key, Z85 or cert file (default: none)"
    )
    p.add_argument(
        "--client-cert", help="CURVE: this client's secret certificate file (default: none)"
    )
    p.add_argument(
        "--run-for", type=float, help="stop after this many seconds (default: until stopped)"
    )
    p.add_argument(
        "--layout",
        metavar="FILE",
        help="write the Foxglove layout for the config's thrusters to FILE and exit "
        "(docs/foxglove_layout.json is the JHUROV's; default: serve)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import zmq

    from rovd.cli.client import curve_keys
    from rovd.ops.foxglove import INSTALL_HINT, Bridge, SdkMissing
    from rovd.ops.telemetry import TOPIC, decode

    prog = "rovd foxglove"
    try:
        cfg = load_config(args.config)
        if not 0 <= args.port <= 65535:
            raise ValueError(f"--port: {args.port} is not a TCP port")
        if args.run_for is not None and not args.run_for > 0:
            raise ValueError(
                f"--run-for: must be a positive number of seconds (got {args.run_for})"
            )
        curve = curve_keys(args.server_key, args.client_cert)
        endpoint = resolve_endpoint(args.telemetry or cfg.ops.telemetry_endpoint or "")
        if not endpoint:
            raise ValueError("no telemetry endpoint: the config has none; give --telemetry")
    except (ConfigError, ValueError, OSError) as e:
        return config_error(prog, e)
    names = [u.name for u in cfg.thrusters.unit]
    if args.layout:
        from rovd.ops.foxglove import layout

        try:
            text = layout(names)
        except ImportError:
            print(f"{prog}: {INSTALL_HINT}", file=sys.stderr)
            return EXIT_FAILED
        with open(args.layout, "w") as f:
            f.write(text)
        print(f"{prog}: layout written to {args.layout}", file=sys.stderr)
        return EXIT_OK
    try:
        bridge = Bridge(names)
        server = bridge.serve(args.host, args.port)
    except SdkMissing as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return EXIT_FAILED
    except (RuntimeError, OSError) as e:  # the port is taken, the address is not ours
        print(f"{prog}: cannot serve on {args.host}:{args.port}: {e}", file=sys.stderr)
        return EXIT_FAILED

    stop = False

    def on_signal(_sig: int, _frame: FrameType | None) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.LINGER, 0)
    sub.setsockopt(zmq.RCVHWM, 1000)  # a stalled bridge drops records, never holds them
    if curve is not None:
        sub.curve_serverkey, sub.curve_publickey, sub.curve_secretkey = curve
    sub.subscribe(TOPIC)
    sub.connect(endpoint)
    print(
        f"{prog}: serving ws://{args.host}:{server.port} (Foxglove WebSocket) from {endpoint}",
        file=sys.stderr,
        flush=True,
    )
    start = last = time.monotonic()
    quiet_shown = False
    try:
        while not stop:
            now = time.monotonic()
            if args.run_for is not None and now - start >= args.run_for:
                break
            if sub.poll(200):
                try:
                    rec = decode(sub.recv())
                except ValueError:
                    bridge.refused += 1
                    continue
                if not bridge.publish(rec) and bridge.refused == 1:
                    fit = f"{len(names)} thrusters ({', '.join(names)})"
                    print(f"{prog}: a record that does not fit {fit}: is --config the daemon's?",
                          file=sys.stderr)  # fmt: skip
                last = now
                if quiet_shown:
                    server.remove_status(["telemetry"])
                    quiet_shown = False
            elif now - last > QUIET_S and not quiet_shown:
                from foxglove import StatusLevel

                server.publish_status(
                    f"no telemetry from {endpoint} for {QUIET_S:g} s (is rovd running?)",
                    StatusLevel.Warning,
                    "telemetry",
                )
                quiet_shown = True
    finally:
        server.stop()
        sub.close(linger=0)
        ctx.term()
    print(
        f"{prog}: stopped; {bridge.published} records served, {bridge.refused} refused",
        file=sys.stderr,
    )
    return EXIT_OK
