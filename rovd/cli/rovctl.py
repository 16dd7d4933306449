"""``rovctl``: drive and watch a running ``rovd``.

    rovctl status                         mode, enables, laws, gains, Ψ̂, sensors
    rovctl enable [x1,x3|all]             bumpless, from the current state
    rovctl disable [DOFS]                 zero force
    rovctl estop [REASON]                 zero current, latched until reset
    rovctl reset
    rovctl controller DOFS LAW            PD EL NL AEL ANL EANL
    rovctl gains DOF [--kp] [--kd] [--gamma g1,g2,g3,g4] [--eps]
    rovctl traj DOF sinusoid AMP OMEGA [--offset] [--phase] | hold [SETPOINT] | move TARGET
                --v-max --a-max   (no --offset: centred where the DOF is)
    rovctl params [get|reset|set|save|load] [--dof DOF] [--psi m,d_q,d_l,b]
    rovctl config                         the running configuration (JSON)
    rovctl heartbeat [--every S]          operator link keep-alive (until Ctrl-C)
    rovctl watch [--count N]              live view of errors, τ, currents, health

Tables by default, ``--json`` (before or after the command) for scripts. Exit status: 0 done,
1 refused by the daemon (the reason on one line), 2 bad command line, 3 no daemon answering.

The endpoints come from the command line, else from the ``[ops]`` of the configuration found as
every rovd command finds it (``--config``, ``$ROVD_CONFIG``, ``/etc/rovd/rovd.toml``, the packaged
example: :mod:`rovd.config.locate`). ``estop``, ``reset`` and ``status`` (:data:`LIGHT`) read
only those two fields, with ``tomllib`` (:mod:`rovd.config.endpoints`), and import neither
pydantic, numpy nor the models: an e-stop typed as a new process is sent in a fraction of the
time, and a bad value elsewhere in the file never keeps it from being sent. Every other command
validates the whole configuration it reads.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from rovd import DOFS
from rovd.cli.argtypes import int_range, positive
from rovd.cli.client import Client, NoDaemon, curve_keys
from rovd.cli.common import ArgumentParser, HelpFormatter, VersionAction, config_error
from rovd.config.endpoints import read_endpoints, resolve_endpoint
from rovd.config.locate import VEHICLE, find_config
from rovd.runtime.stages import format_summary

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_DAEMON = 0, 1, 2, 3

LIGHT = frozenset({"estop", "reset", "status"})
"""Commands that take from the configuration only its endpoints (see the module docstring)."""


# ---- building requests from the command line ------------------------------------------------


def _float_list(text: str, n: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: numbers separated by commas") from None
    if len(vals) != n:
        raise argparse.ArgumentTypeError(f"{what}: needs {n} values, got {len(vals)}")
    return vals


def build_request(a: argparse.Namespace) -> dict[str, Any]:
    c = a.command
    if c in ("status", "reset", "config", "heartbeat"):
        return {"cmd": c}
    if c in ("enable", "disable"):
        return {"cmd": c, "dofs": a.dofs}
    if c == "estop":
        return {"cmd": "estop", **({"reason": " ".join(a.reason)} if a.reason else {})}
    if c == "controller":
        return {"cmd": "controller", "dofs": a.dofs, "law": a.law}
    if c == "gains":
        body: dict[str, Any] = {"cmd": "gains", "dof": a.dof}
        for k in ("kp", "kd", "eps"):
            if getattr(a, k) is not None:
                body[k] = getattr(a, k)
        if a.gamma is not None:
            body["gamma"] = _float_list(a.gamma, 4, "--gamma")
        return body
    if c == "traj":
        spec: dict[str, Any] = {"kind": a.kind}
        if a.kind == "sinusoid":
            spec.update(amplitude=a.amplitude, omega=a.omega, phase=a.phase)
            if a.offset is not None:  # none: centred where the DOF is
                spec["offset"] = a.offset
        elif a.kind == "hold":
            if a.setpoint is not None:
                spec["setpoint"] = a.setpoint
        else:
            spec.update(target=a.target, v_max=a.v_max, a_max=a.a_max)
        return {"cmd": "trajectory", "dof": a.dof, "spec": spec}
    if c == "params":
        body = {"cmd": "params", "action": a.action}
        if a.dof:
            body["dof"] = a.dof
        if a.psi is not None:
            body["psi"] = _float_list(a.psi, 4, "--psi")
        return body
    if c == "identify":
        if a.stop:
            return {"cmd": "identify", "dof": a.dof, "stop": True}
        return {"cmd": "identify", "dof": a.dof, "profile": a.profile}
    if c == "identify-mode":
        return {"cmd": "identify_mode", "on": a.state == "on"}
    raise AssertionError(c)


# ---- output ------------------------------------------------------------------------------


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def table(rows: list[list[str]], head: list[str]) -> str:
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(line.rstrip() for line in lines)


def _traj(spec: dict[str, Any] | None) -> str:
    if spec is None:
        return "hold (here)"
    kind = spec["kind"]
    if kind == "sinusoid":
        return f"sin A={_fmt(spec['amplitude'])} ω={_fmt(spec['omega'])}"
    if kind == "hold":
        return "hold " + ("(here)" if spec.get("setpoint") is None else _fmt(spec["setpoint"]))
    return f"move → {_fmt(spec['target'])}"


def render(reply: dict[str, Any]) -> str:
    st = reply["state"]
    if reply["cmd"] == "config":
        return json.dumps(st["config"], indent=2, ensure_ascii=False)
    head = f"mode {st['mode']} ({st['reason']}); enabled: {','.join(st['enabled']) or 'none'}"
    safe = st.get("safe") or {}
    if safe:  # what the supervisor flies after a soft fault, until reset
        head += "; safe state: " + ", ".join(f"{d} {a}" for d, a in safe.items())
    rows = []
    for d in DOFS:
        x = st["dof"][d]
        rows.append(
            [
                d,
                "on" if d in st["enabled"] else "off",
                x["law"] + (" (ramping)" if x["ramping"] else ""),
                _fmt(x["kp"]),
                _fmt(x["kd"]),
                _fmt(x["gamma"]),
                _fmt(x["eps"]),
                _fmt(x["psi"]),
                _traj(x["trajectory"]),
            ]
        )
    out = [
        head,
        table(rows, ["DOF", "en", "law", "kp", "kd", "Γ", "ε", "Ψ̂ [m d_q d_l b]", "trajectory"]),
    ]
    ident = st.get("identify")
    if ident and (ident.get("mode") or ident.get("trial")):
        t = ident.get("trial")
        what = "no trial"
        if t is not None:
            what = f"trial {t['profile']!r} ({t['kind']}) on {t['dof']} until t={_fmt(t['ends_t'])}"
        out.append(f"identification mode {'on' if ident.get('mode') else 'off'}; {what}")
    daemon = st.get("daemon")
    if daemon:
        out.append(
            f"ticks {daemon.get('ticks')}, late {daemon.get('late_ticks', 0)}, "
            f"missed {daemon.get('missed_ticks', 0)}"
        )
        stages = (daemon.get("tick_stages") or {}).get("window") or {}
        if stages.get("tick", {}).get("n"):
            out.append("tick stages p50/p99/max [µs], last window: " + format_summary(stages))
        sensors = daemon.get("sensors") or {}
        if sensors:
            srows = [
                [
                    n,
                    _fmt(s.get("age_s")),
                    str(s.get("accepted")),
                    _fmt(s.get("rejected")),
                    f"SUSPECT: {s['suspect']}" if s.get("suspect") else "",
                ]
                for n, s in sensors.items()
            ]
            out.append(table(srows, ["sensor", "age [s]", "accepted", "rejected", "belief"]))
        est = daemon.get("estimation")
        if est:
            out.append(
                f"heading offset {math.degrees(est['heading_offset']):+.2f} deg (last correction "
                f"{math.degrees(est['heading_correction']):+.2f} deg; resets "
                f"{est['gyro_resets']}, refused {est['gyro_resets_refused']}); gate refused "
                f"{_fmt(list(est['gate_refused'].values()))}, filter restarts "
                f"{_fmt(list(est['filter_restarts'].values()))}"
            )
            if est.get("sigma"):
                out.append(f"position σ {_fmt(list(est['sigma'].values()))}")
            for dof, why in {**est.get("degraded", {}), **est.get("why_invalid", {})}.items():
                bad = "INVALID" if dof in est.get("why_invalid", {}) else "degraded"
                out.append(f"{dof} {bad}: {why}")
    if "params_file" in st:
        out.append(f"params file: {st['params_file']}")
    return "\n".join(out)


def render_tick(r: dict[str, Any]) -> str:
    rows = []
    for i, d in enumerate(DOFS):
        rows.append(
            [
                d,
                "on" if r["enabled"][i] else "off",
                _fmt(r["x_d"][i]),
                _fmt(r["x"][i]),
                _fmt(r["dx"][i]),
                _fmt(r["dv"][i]),
                _fmt(r["tau"][i]),
                "SAT" if r["saturated"][i] else "",
                "ok" if r["valid"][i] else "INVALID",
            ]
        )
    cur = " ".join(f"{c:+.2f}" if c is not None else "-" for c in r["currents"])
    return "\n".join(
        [
            f"t {r['t']:.2f} s  mode {r['mode']} ({r['reason']})  late {r['lateness_us']:.0f} µs"
            f"  compute {r['compute_us']:.0f} µs  missed {r['missed']}",
            table(rows, ["DOF", "en", "x_d", "x", "Δx", "Δv", "τ", "sat", "state"]),
            f"currents [A]: {cur}",
            f"stale sensors: {', '.join(r['stale']) or 'none'}",
            "suspect sensors: "
            + ("; ".join(f"{n} ({why})" for n, why in (r.get("suspect") or {}).items()) or "none"),
        ]
    )


# ---- commands ----------------------------------------------------------------------------


def _watch(client: Client, endpoint: str, a: argparse.Namespace) -> int:
    from rovd.ops.telemetry import decode

    sub = client.subscribe(endpoint)
    tty = sys.stdout.isatty() and not a.json
    shown, last_draw = 0, -math.inf
    deadline = time.monotonic() + a.timeout
    try:
        while a.count is None or shown < a.count:
            if not sub.poll(200):
                if shown == 0 and time.monotonic() > deadline:
                    raise NoDaemon(f"no telemetry from {endpoint} within {a.timeout:g} s")
                continue
            rec = decode(sub.recv())
            if a.json:
                print(json.dumps(rec), flush=True)
            elif time.monotonic() - last_draw >= 0.1 or not tty:  # ≤ 10 screens per second
                print(("\033[H\033[2J" if tty else "") + render_tick(rec), flush=True)
                last_draw = time.monotonic()
            shown += 1
    except KeyboardInterrupt:
        pass
    finally:
        sub.close(linger=0)
    return EXIT_OK


def _heartbeat(client: Client, a: argparse.Namespace) -> int:
    try:
        while True:
            r = client.request({"cmd": "heartbeat"})
            if not r["ok"]:
                print(f"rovctl: refused: {r['error']['message']}", file=sys.stderr)
                return EXIT_REFUSED
            if a.once:
                return EXIT_OK
            time.sleep(a.every)
    except KeyboardInterrupt:
        return EXIT_OK


EXIT_HELP = (
    "exit status: 0 done, 1 refused by the daemon, 2 bad command line, 3 no daemon answering"
)


def _global_options(p: argparse.ArgumentParser, suppress: bool) -> None:
    """The options every command takes, before or after its name (``rovctl status --json``).
    On the subcommands they default to SUPPRESS, so that leaving them out there keeps what was
    given before the command name."""

    def d(value: object) -> object:
        return argparse.SUPPRESS if suppress else value

    p.add_argument(
        "--config",
        default=d(None),
        help=f"rovd config whose [ops] endpoints to use ({VEHICLE.help})",
    )
    p.add_argument("--endpoint", default=d(None), help="command endpoint (default: the config's)")
    p.add_argument(
        "--telemetry", default=d(None), help="telemetry endpoint for watch (default: the config's)"
    )
    p.add_argument(
        "--timeout",
        type=positive("seconds"),
        default=d(2.0),
        help="seconds to wait for the daemon",
    )
    p.add_argument("--json", action="store_true", default=d(False), help="print replies as JSON")
    p.add_argument(
        "--server-key",
        default=d(None),
        help="CURVE: the daemon's public key, Z85 or cert file (default: none, no CURVE)",
    )
    p.add_argument(
        "--client-cert",
        default=d(None),
        help="CURVE: this client's secret certificate file (default: none, no CURVE)",
    )


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog="rovctl",
        description="Drive and watch a running rovd.",
        epilog=EXIT_HELP,
        formatter_class=HelpFormatter,
    )
    p.add_argument("--version", action=VersionAction, prog="rovctl")
    _global_options(p, suppress=False)
    common = argparse.ArgumentParser(add_help=False)
    _global_options(common, suppress=True)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def cmd(parent: Any, name: str, text: str) -> argparse.ArgumentParser:
        return parent.add_parser(
            name,
            help=text,
            description=text,
            epilog=EXIT_HELP,
            parents=[common],
            formatter_class=HelpFormatter,
        )

    cmd(sub, "status", "mode, enables, laws, gains, Ψ̂, sensors, amplifiers, log")
    cmd(sub, "reset", "clear a latched fault or e-stop (thrusters stay off until enabled)")
    cmd(sub, "config", "the running configuration (JSON)")
    sp = cmd(sub, "enable", "enable DOFs, bumpless from the current state")
    sp.add_argument("dofs", nargs="?", default="all", help="x1,x3 or all (default: all)")
    sp = cmd(sub, "disable", "disable DOFs: zero force on them")
    sp.add_argument("dofs", nargs="?", default="all", help="x1,x3 or all (default: all)")
    sp = cmd(sub, "estop", "emergency stop: zero current, latched until reset")
    sp.add_argument("reason", nargs="*", help="why, for the log (default: none given)")
    sp = cmd(sub, "controller", "switch the control law of DOFs")
    sp.add_argument("dofs", help="x1,x3 or all")
    sp.add_argument("law", help="PD, EL, NL, AEL, ANL or EANL")
    sp = cmd(sub, "gains", "set the gains of one DOF (those given; the others stay)")
    sp.add_argument("dof", help="x1..x4")
    sp.add_argument("--kp", type=float, help="position gain (default: unchanged)")
    sp.add_argument("--kd", type=float, help="velocity gain (default: unchanged)")
    sp.add_argument(
        "--gamma",
        help="adaptation gains g1,g2,g3,g4 for [m, d_q, d_l, b] (default: unchanged)",
    )
    sp.add_argument("--eps", type=float, help="εANL's ε (default: unchanged)")
    sp = cmd(sub, "traj", "give a DOF a trajectory: sinusoid, hold or move")
    sp.add_argument("dof", help="x1..x4")
    kinds = sp.add_subparsers(dest="kind", required=True, metavar="KIND")
    k = cmd(kinds, "sinusoid", "x_d = offset + A sin(ω t + φ)")
    k.add_argument("amplitude", type=float, help="A [m | rad]")
    k.add_argument("omega", type=float, help="ω [rad/s]")
    k.add_argument(
        "--offset", type=float, help="centre [m | rad] (default: where the DOF is when it starts)"
    )
    k.add_argument("--phase", type=float, default=0.0, help="φ [rad] (default: 0)")
    k = cmd(kinds, "hold", "hold a setpoint")
    k.add_argument("setpoint", type=float, nargs="?", help="[m | rad] (default: where it is)")
    k = cmd(kinds, "move", "move to a target with bounded velocity and acceleration")
    k.add_argument("target", type=float, help="[m | rad]")
    k.add_argument("--v-max", type=float, required=True, help="[m/s | rad/s]")
    k.add_argument("--a-max", type=float, required=True, help="[m/s² | rad/s²]")
    sp = cmd(sub, "params", "the adaptive estimates Ψ̂: get, reset, set, save, load")
    sp.add_argument(
        "action",
        nargs="?",
        default="get",
        choices=["get", "reset", "set", "save", "load"],
        help="(default: get)",
    )
    sp.add_argument("--dof", help="x1..x4 (default: all, where it applies)")
    sp.add_argument("--psi", help="m,d_q,d_l,b: the values for set (default: none)")
    sp = cmd(sub, "identify", "run an identification trial on one DOF (identify-mode on first)")
    sp.add_argument("dof", help="x1..x4")
    what = sp.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--profile", help="a profile of the config's [identify.profiles] (default: none)"
    )
    what.add_argument(
        "--stop", action="store_true", help="end the trial; the DOF holds (default: off)"
    )
    sp = cmd(sub, "identify-mode", "allow identification trials (on) or not (off)")
    sp.add_argument("state", choices=["on", "off"], help="on: trials allowed; off: refused")
    sp = cmd(sub, "heartbeat", "operator link keep-alive (until Ctrl-C)")
    sp.add_argument(
        "--every", type=positive("seconds"), default=1.0, help="seconds between heartbeats"
    )
    sp.add_argument("--once", action="store_true", help="send one and exit")
    sp = cmd(sub, "watch", "live view of errors, τ, currents, health")
    sp.add_argument(
        "--count", type=int_range(1), help="stop after this many records (default: never)"
    )
    return p


def endpoints(a: argparse.Namespace) -> tuple[str, str]:
    """The command and telemetry endpoints, ``{runtime}`` resolved: the command line's, else
    the configuration's ``[ops]``. :data:`LIGHT` commands read no configuration when
    ``--endpoint`` is given, and only the endpoints when it is not; the others validate the
    whole configuration whenever one is named or an endpoint must come from it.

    Raises:
        ValueError: the configuration is refused (a ``ConfigError`` names file and field), or
            it names no command endpoint.
        OSError: it cannot be read.
    """
    need_tel = a.command == "watch" and not a.telemetry
    cmd, tel = a.endpoint, a.telemetry
    if a.command in LIGHT:
        if not cmd:
            found = read_endpoints(find_config(a.config, VEHICLE))
            if found.note:
                print(f"rovctl: warning: {found.note}", file=sys.stderr)
            cmd = found.command
    elif a.config or not cmd or need_tel:
        from rovd.config import load_config

        ops = load_config(a.config).ops
        cmd, tel = cmd or ops.command_endpoint, tel or ops.telemetry_endpoint
    if not cmd:
        raise ValueError("no command endpoint: the configuration has none; give --endpoint")
    return resolve_endpoint(cmd), resolve_endpoint(tel or "")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    try:
        endpoint, tel = endpoints(a)
        curve = curve_keys(a.server_key, a.client_cert)
        body = None if a.command == "watch" else build_request(a)
    except (ValueError, OSError) as e:  # a ConfigError is a ValueError
        return config_error("rovctl", e)
    except argparse.ArgumentTypeError as e:
        parser.error(str(e))
    client = Client(endpoint, a.timeout, curve)
    try:
        if a.command == "watch":
            return _watch(client, tel, a)
        if a.command == "heartbeat":
            return _heartbeat(client, a)
        assert body is not None
        reply = client.request(body)
    except NoDaemon as e:
        print(f"rovctl: {e}", file=sys.stderr)
        return EXIT_NO_DAEMON
    finally:
        client.close()
    if a.json:
        print(json.dumps(reply, indent=2, ensure_ascii=False))
    if not reply.get("ok"):
        err = reply.get("error") or {}
        print(f"rovctl: refused ({err.get('code')}): {err.get('message')}", file=sys.stderr)
        return EXIT_REFUSED
    if not a.json:
        print(render(reply))
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
